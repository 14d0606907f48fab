"""Phase estimators: the paper's lookup table over (angle, angular velocity), and a tracker."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pip_model.basis import PHASE_PERIOD_PCT
from pip_model.checks import check_bool, check_name, check_number
from pip_model.errors import NotFittedError, PIPValueError

SPREAD_NEIGHBOURS = 128
"""Neighbours whose phase spread measures a lookup cell's ambiguity."""


def wrap_phase(phase_pct: np.ndarray | float) -> np.ndarray | float:
    """Wrap phase into [0, 100) with modulo (never clip)."""
    return np.mod(phase_pct, PHASE_PERIOD_PCT)


def phase_difference(a_pct: np.ndarray | float, b_pct: np.ndarray | float) -> np.ndarray | float:
    """Signed circular difference ``a - b`` in [-50, 50)."""
    half = PHASE_PERIOD_PCT / 2
    return np.mod(np.asarray(a_pct) - b_pct + half, PHASE_PERIOD_PCT) - half


class PhaseLookupTable:
    """The paper's E x F table: phase of the nearest aligned training sample for each cell.

    Parameters
    ----------
    n_angle, n_velocity : int
        Grid size E x F over the angle and velocity ranges seen in training.
    margin_fraction : float
        The grid extends this fraction of each range beyond the training data.
    """

    def __init__(self, n_angle: int = 100, n_velocity: int = 100, margin_fraction: float = 0.05):
        if n_angle < 2 or n_velocity < 2:
            raise PIPValueError(
                f"n_angle/n_velocity: expected >= 2, got {n_angle!r}, {n_velocity!r}"
            )
        self.n_angle = int(n_angle)
        self.n_velocity = int(n_velocity)
        self.margin_fraction = float(margin_fraction)

    def fit(self, angle: np.ndarray, velocity: np.ndarray, phase_pct: np.ndarray):
        """Build the table from aligned training samples.

        Parameters
        ----------
        angle, velocity, phase_pct : ndarray, shape (n_samples,)
            Finite samples only are used.
        """
        a = np.asarray(angle, dtype=float)
        v = np.asarray(velocity, dtype=float)
        p = np.asarray(phase_pct, dtype=float)
        m = np.isfinite(a) & np.isfinite(v) & np.isfinite(p)
        if m.sum() < 10:
            raise PIPValueError(f"phase lookup: need >= 10 finite samples, got {int(m.sum())}")
        a, v, p = a[m], v[m], p[m]
        scale = np.array([a.std(), v.std()])
        if np.any(scale <= 0):
            raise PIPValueError("phase lookup: angle or velocity is constant in the training data")
        lo = np.array([a.min(), v.min()])
        hi = np.array([a.max(), v.max()])
        span = hi - lo
        lo = lo - self.margin_fraction * span
        hi = hi + self.margin_fraction * span
        ca = lo[0] + (np.arange(self.n_angle) + 0.5) * (hi[0] - lo[0]) / self.n_angle
        cv = lo[1] + (np.arange(self.n_velocity) + 0.5) * (hi[1] - lo[1]) / self.n_velocity
        grid = np.stack(np.meshgrid(ca, cv, indexing="ij"), axis=-1).reshape(-1, 2)
        tree = cKDTree(np.column_stack([a, v]) / scale)
        dist, idx = tree.query(grid / scale, k=SPREAD_NEIGHBOURS)
        # Cell phase from the nearest sample (the paper); the circular spread of the phases of
        # the nearest neighbours says how ambiguous the cell is (stance and late swing overlap).
        near = p[idx]  # (n_cells, k)
        angle_rad = near * (2 * np.pi / PHASE_PERIOD_PCT)
        resultant = np.hypot(np.cos(angle_rad).mean(axis=1), np.sin(angle_rad).mean(axis=1))
        spread = np.sqrt(-2.0 * np.log(np.clip(resultant, 1e-12, 1.0))) * (
            PHASE_PERIOD_PCT / (2 * np.pi)
        )
        shape = (self.n_angle, self.n_velocity)
        self.set_table(
            lo,
            hi,
            scale,
            near[:, 0].reshape(shape),
            dist[:, 0].reshape(shape),
            spread.reshape(shape),
        )
        return self

    def set_table(self, lo, hi, scale, table_pct, distance, spread_pct=None) -> None:
        """Install a table (used by ``fit`` and by model loading)."""
        self.lower_ = np.asarray(lo, dtype=float)
        self.upper_ = np.asarray(hi, dtype=float)
        self.scale_ = np.asarray(scale, dtype=float)
        self.table_pct_ = np.asarray(table_pct, dtype=float)
        self.distance_ = np.asarray(distance, dtype=float)
        self.n_angle, self.n_velocity = self.table_pct_.shape
        self._inv_cell = np.array([self.n_angle, self.n_velocity]) / (self.upper_ - self.lower_)
        self._lo_a, self._lo_v = float(self.lower_[0]), float(self.lower_[1])
        self._hi_a, self._hi_v = float(self.upper_[0]), float(self.upper_[1])
        self._k_a, self._k_v = float(self._inv_cell[0]), float(self._inv_cell[1])
        self._sa, self._sv = float(self.scale_[0]), float(self.scale_[1])
        self.spread_pct_ = (
            np.zeros_like(self.table_pct_) if spread_pct is None else np.asarray(spread_pct, float)
        )
        self._table_list = self.table_pct_.tolist()
        self._dist_list = self.distance_.tolist()
        self._spread_list = self.spread_pct_.tolist()

    def _check(self) -> None:
        if not hasattr(self, "table_pct_"):
            raise NotFittedError("PhaseLookupTable: call fit() first")

    def lookup(self, angle: float, velocity: float) -> tuple[float, float, float]:
        """Phase (%), distance (training SDs) and ambiguity spread (%) of one sample; O(1).

        Outside the grid the edge cell is used and the distance grows by how far out it is.
        """
        ia = int((angle - self._lo_a) * self._k_a)
        iv = int((velocity - self._lo_v) * self._k_v)
        extra = 0.0
        if ia < 0 or ia >= self.n_angle:
            out = (self._lo_a - angle) if ia < 0 else (angle - self._hi_a)
            extra += (max(out, 0.0) / self._sa) ** 2
            ia = 0 if ia < 0 else self.n_angle - 1
        if iv < 0 or iv >= self.n_velocity:
            out = (self._lo_v - velocity) if iv < 0 else (velocity - self._hi_v)
            extra += (max(out, 0.0) / self._sv) ** 2
            iv = 0 if iv < 0 else self.n_velocity - 1
        dist = self._dist_list[ia][iv]
        if extra:
            dist = float(np.sqrt(dist * dist + extra))
        return self._table_list[ia][iv], dist, self._spread_list[ia][iv]

    def lookup_many(self, angle: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Vectorised lookup of phases, shape (n,) -> (n,)."""
        self._check()
        ia = np.clip(((angle - self._lo_a) * self._k_a).astype(int), 0, self.n_angle - 1)
        iv = np.clip(((velocity - self._lo_v) * self._k_v).astype(int), 0, self.n_velocity - 1)
        return self.table_pct_[ia, iv]


def cell_trust(spread_pct: float, spread_scale_pct: float) -> float:
    """How much a lookup in a cell of phase spread ``spread_pct`` counts, in (0, 1]:
    ``1 / (1 + (spread / scale)**2)`` (``spread_scale_pct`` 0: always 1)."""
    if not spread_scale_pct:
        return 1.0
    return 1.0 / (1.0 + (spread_pct / spread_scale_pct) ** 2)


@dataclass(frozen=True)
class PhaseTrackerConfig:
    """Alpha-beta tracking of phase and phase rate on top of the lookup.

    Parameters
    ----------
    phase_gain : float
        Fraction of the lookup innovation taken into the phase each sample, in (0, 1].
        1 reproduces the paper's raw lookup.
    rate_gain : float
        Gain of the innovation into the phase rate, per second of sample period.
    max_distance : float
        Lookups farther than this (training SDs) from any training sample are ignored.
    spread_scale_pct : float
        The gain is divided by ``1 + (spread / spread_scale_pct)**2``: in ambiguous cells the
        phase follows its rate rather than the table (0 disables this).
    heel_strike_gain : float
        When the cycles' event channel (``[cycles] event_channel``, e.g. heel pressure) is
        observed, a heel strike (rising threshold crossing) pulls the phase toward the phase of
        that crossing in the prior by this fraction of the innovation, and the time between two
        strikes updates the phase rate (0 disables; the paper's estimator uses none).
    cadence_gain : float
        Fraction by which the phase rate moves toward ``100 / stride time`` at each heel strike.
    anchored_phase_gain : float, optional
        ``phase_gain`` while heel strikes anchor the phase (one accepted within the last 1.5
        mean strides), in (0, 1]; default: ``phase_gain``. With a precise event such as heel
        pressure, the strikes can carry the phase and the lookup, biased by each person's own
        segment angles, be trusted less; when the event sensor fails, the tracker falls back
        to ``phase_gain``. ``configs/pip.toml`` sets it for the insoles (measured, README).
    acquisition_phase_gain : float
        Lower bound of the lookup gain in the first 1.5 strides after a (re)start, until a heel
        strike anchors the phase, in [0, 1]: a start in an ambiguous cell (stance and late
        swing overlap) is pulled out by the next trusted lookups within a fraction of a stride
        instead of drifting until the strike (0: no bound; the trust in each cell still scales
        it).
    unload_cadence : bool
        Between the first two heel strikes (no stride measured yet), set the cadence and phase
        from the event channel's fall below its re-arm level (the heel unload) after the
        first strike, at the phase the prior puts it.
    start_match : bool
        At a cold start (no heel strike seen yet), take the first phase from all observed
        channels matched against the prior's curves (mean and SD every 0.5 % of phase)
        instead of the shank lookup alone: the insoles tell stance from late swing, which the
        lookup confuses.
    toe_off_channel : str
        Observed channel whose fall at the end of stance marks toe-off (the toe insole
        bladder); unused when it is not observed (the default only: set to anything else, it
        must be an observed channel of the config).
    acquisition_rate_gain : float
        ``rate_gain`` at the start, decaying to ``rate_gain`` with the time constant
        ``acquisition_rate_tau_s``, while no stride between two heel strikes has measured the
        cadence (>= 0; 0 = off). Without heel strikes (no insole) the rate starts at the
        prior's mean cadence, up to 25 % off a slow or fast walker, and the steady gain takes
        seconds to find it; a gain that stays high would keep the rate noisy afterwards.
    acquisition_rate_tau_s : float
        Time constant of that decay, s (> 0).
    toe_off_cadence : bool
        Between the first two heel strikes, set the cadence and phase again at the toe-off
        after the first strike (the ``toe_off_channel``'s fall through half its rise since the
        strike, at the phase the prior puts it): it spans about 2/3 of the stride, so it
        measures the cadence more precisely than the heel unload, a third of a stride before
        the second strike.
    """

    phase_gain: float = 0.05
    rate_gain: float = 0.2
    max_distance: float = 1.0
    spread_scale_pct: float = 1.5
    heel_strike_gain: float = 0.5
    cadence_gain: float = 0.5
    anchored_phase_gain: float | None = None
    acquisition_phase_gain: float = 0.2
    unload_cadence: bool = True
    start_match: bool = True
    toe_off_channel: str = "toe_pressure_mbar"
    toe_off_cadence: bool = True
    acquisition_rate_gain: float = 0.0
    acquisition_rate_tau_s: float = 3.0

    def __post_init__(self) -> None:
        check_number("phase_gain", self.phase_gain, 0.0, 1.0, low_open=True)
        if self.anchored_phase_gain is not None:
            check_number("anchored_phase_gain", self.anchored_phase_gain, 0.0, 1.0,
                         low_open=True, note="or unset for phase_gain")
        check_number("rate_gain", self.rate_gain, 0.0)
        check_number("acquisition_rate_gain", self.acquisition_rate_gain, 0.0, note="0 = off")
        check_number("acquisition_rate_tau_s", self.acquisition_rate_tau_s, 0.0, low_open=True,
                     unit="s")
        for name in ("heel_strike_gain", "cadence_gain", "acquisition_phase_gain"):
            check_number(name, getattr(self, name), 0.0, 1.0)
        check_number("max_distance", self.max_distance, 0.0, low_open=True, note="training SDs")
        check_number("spread_scale_pct", self.spread_scale_pct, 0.0, unit="%", note="0 = off")
        check_name("toe_off_channel", self.toe_off_channel)
        for name in ("unload_cadence", "start_match", "toe_off_cadence"):
            check_bool(name, getattr(self, name))
