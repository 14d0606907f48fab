"""Von Mises basis functions over gait phase (0..100 %), periodic by construction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import i0e

from pip_model.errors import PIPValueError

PHASE_PERIOD_PCT = 100.0
ALPHA_RAD_PER_PCT = 2.0 * np.pi / PHASE_PERIOD_PCT


def default_kappa(n_basis: int) -> float:
    """Concentration giving neighbouring functions a healthy overlap.

    A von Mises function is close to a Gaussian with SD ``1 / sqrt(kappa)`` rad; we make that SD
    equal to the spacing of the centres (``2 pi / n_basis`` rad), so each function overlaps its
    two neighbours substantially and the sum over functions is nearly flat.
    """
    return float((n_basis / (2.0 * np.pi)) ** 2)


@dataclass(frozen=True)
class VonMisesBasis:
    """Normalised von Mises basis over phase.

    ``psi_i(phi) = exp(kappa * cos(alpha * (phi - mu_i))) / (2 pi I0(kappa))`` with
    ``alpha = 2 pi / 100``, centres ``mu_i = linspace(0, 100, n_basis, endpoint=False)``.
    Evaluated as ``exp(kappa * (cos - 1)) / (2 pi i0e(kappa))`` so large kappa does not overflow.

    Parameters
    ----------
    n_basis : int
        Number of functions (>= 2).
    kappa : float, optional
        Concentration (> 0). Default :func:`default_kappa`.
    """

    n_basis: int
    kappa: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.n_basis, (int, np.integer)) or self.n_basis < 2:
            raise PIPValueError(f"n_basis: expected an integer >= 2, got {self.n_basis!r}")
        kappa = default_kappa(int(self.n_basis)) if self.kappa is None else float(self.kappa)
        if not np.isfinite(kappa) or kappa <= 0:
            raise PIPValueError(f"kappa: expected a finite value > 0, got {self.kappa!r}")
        object.__setattr__(self, "n_basis", int(self.n_basis))
        object.__setattr__(self, "kappa", kappa)
        object.__setattr__(
            self, "_centers_pct", np.linspace(0.0, PHASE_PERIOD_PCT, self.n_basis, endpoint=False)
        )
        object.__setattr__(self, "_norm", 1.0 / (2.0 * np.pi * i0e(kappa)))

    @property
    def normalisation(self) -> float:
        """The factor ``1 / (2 pi i0e(kappa))`` in front of every basis value."""
        return float(self._norm)

    @property
    def centers_pct(self) -> np.ndarray:
        """Centres of the functions in % of the cycle, shape (n_basis,)."""
        return self._centers_pct.copy()

    def values(self, phase_pct: np.ndarray | float) -> np.ndarray:
        """Basis values.

        Parameters
        ----------
        phase_pct : array_like, shape (n_points,) or scalar
            Phase in %, any real value (periodic).

        Returns
        -------
        ndarray, shape (n_points, n_basis), or (n_basis,) for a scalar phase.
        """
        phase = np.asarray(phase_pct, dtype=float)
        arg = ALPHA_RAD_PER_PCT * (phase[..., None] - self._centers_pct)
        return self._norm * np.exp(self.kappa * (np.cos(arg) - 1.0))

    def derivative(self, phase_pct: np.ndarray | float) -> np.ndarray:
        """Analytic derivative d psi / d phase (per % of the cycle).

        ``d psi_i / d phi = -kappa * alpha * sin(alpha * (phi - mu_i)) * psi_i(phi)``.

        Returns
        -------
        ndarray, shape (n_points, n_basis), or (n_basis,) for a scalar phase.
        """
        phase = np.asarray(phase_pct, dtype=float)
        arg = ALPHA_RAD_PER_PCT * (phase[..., None] - self._centers_pct)
        psi = self._norm * np.exp(self.kappa * (np.cos(arg) - 1.0))
        return -self.kappa * ALPHA_RAD_PER_PCT * np.sin(arg) * psi

    def scalar_values(self, phase_pct: float, out: np.ndarray) -> np.ndarray:
        """Fast path for one phase into a preallocated ``out`` of shape (n_basis,)."""
        np.subtract(phase_pct, self._centers_pct, out=out)
        out *= ALPHA_RAD_PER_PCT
        np.cos(out, out=out)
        out -= 1.0
        out *= self.kappa
        np.exp(out, out=out)
        out *= self._norm
        return out
