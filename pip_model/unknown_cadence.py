"""The prior while a person's cadence is still unknown, and the conditioning on it once measured.

With the cadence prior (:mod:`pip_model.cadence_prior`) the weights are ``mean_at(x) + e``, with
``x`` the person's log stride duration and ``e ~ N(0, C)``; with the covariance about the cadence
line (:mod:`pip_model.cadence_covariance`), ``C`` leaves the spread of cadences out. That is
right once heel strikes have measured a stride, and too narrow before: at a cold start the
estimator knows no ``x`` and sits at the mean cadence's curves (the demo's first 3 s: 8.90 deg
RMSE with it against 8.10 with the pooled covariance). So until the first stride the prior is
the marginal one, with ``u = x - x0`` spread by the variance the covariance leaves out:

    P0 = C + var s s^T,    cov(w, u) = var s,

``s`` the cadence slope, both with the command's cross-covariance shrunk as the fit shrinks it
(a command that follows the cadence by ``1 - intensity`` of the slope in its cross terms; left
unshrunk the command leant on the sensors through the cadence and the IMU-only walk lost 0.26
deg). The sensors reach the cadence only through the weights, so the measured ``u`` is then a
scalar observation of them: ``u | w ~ N(k^T (w - m0), r)``, ``k = P0^-1 cov(w, u)``, ``r = var -
cov(w, u)^T k``. Conditioning on it moves the mean along the slope only as far as the sensors
had not already moved it, and brings the covariance back to about ``C``; with no sensor data it
gives exactly ``mean_at(x)`` and ``C``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pip_model.cadence_covariance import cross_shrunk
from pip_model.errors import PIPValueError
from pip_model.kalman_kernel import mirror_upper_to_lower


@dataclass(frozen=True)
class UnknownCadence:
    """The prior over the weights and the cadence before a stride is measured.

    Attributes
    ----------
    cov : ndarray, shape (n_weights, n_weights)
        Prior covariance of the weights with the cadence unknown (``P0``).
    cross : ndarray, shape (n_weights,)
        Covariance of the weights with the log stride duration's deviation ``u``.
    var : float
        Variance of ``u`` ((log s)^2): the spread of cadences the model's covariance leaves out.
    """

    cov: np.ndarray
    cross: np.ndarray
    var: float

    def observation(self) -> tuple[np.ndarray, float]:
        """``k`` and ``r`` of ``u | w ~ N(k^T (w - m0), r)``: shapes (n_weights,) and ().

        Raises
        ------
        PIPValueError
            If ``cov`` is not positive definite or the joint covariance of weights and cadence
            is not (``r <= 0``).
        """
        try:
            factor = np.linalg.cholesky(self.cov)
        except np.linalg.LinAlgError:
            raise PIPValueError("unknown-cadence covariance is not positive definite") from None
        half = np.linalg.solve(factor, self.cross)
        k = np.linalg.solve(factor.T, half)
        r = self.var - float(half @ half)
        if not (self.var > 0 and r > 1e-9 * self.var):
            raise PIPValueError(
                f"unknown-cadence prior: the cadence's variance {self.var!r} does not exceed "
                f"what the weights explain of it ({self.var - r!r})"
            )
        return k, r


def unknown_cadence_prior(cov: np.ndarray, slope: np.ndarray, uncovered_var: float,
                          blocks, intensities) -> UnknownCadence:
    """The marginal prior of the weights with the cadence spread by ``uncovered_var``.

    Parameters
    ----------
    cov : ndarray, shape (n_weights, n_weights)
        The model's prior covariance (for a known cadence).
    slope : ndarray, shape (n_weights,)
        Change of the weights per unit of log stride duration.
    uncovered_var : float
        Variance of the log stride duration that ``cov`` does not cover, > 0.
    blocks : sequence of slice
        The weights of each channel whose cross-covariance the fit shrank (the control
        channels, and the other latent ones with ``latent_cross_shrinkage``).
    intensities : sequence of float
        Each block's cross-covariance shrinkage, as the fit applied it to ``cov``.
    """
    if not (np.isfinite(uncovered_var) and uncovered_var > 0):
        raise PIPValueError(f"uncovered_var: expected a finite value > 0, got {uncovered_var!r}")
    s = np.asarray(slope, dtype=float)
    added = cross_shrunk(uncovered_var * np.outer(s, s), blocks, intensities)
    cross = uncovered_var * s
    for block, intensity in zip(blocks, intensities, strict=True):
        cross[block] *= 1.0 - intensity
    return UnknownCadence(np.asarray(cov, dtype=float) + added, cross, float(uncovered_var))


def condition_on_cadence(mean: np.ndarray, cov: np.ndarray, prior_mean: np.ndarray,
                         k: np.ndarray, r: float, deviation: float) -> None:
    """Condition the weights on a measured log stride duration deviation ``u``, in place.

    Parameters
    ----------
    mean : ndarray, shape (n_weights,)
        Posterior mean, updated in place.
    cov : ndarray, shape (n_weights, n_weights)
        Posterior covariance (full, C-ordered), updated in place; exactly symmetric after.
    prior_mean : ndarray, shape (n_weights,)
        The prior mean ``m0`` the cadence's spread is about.
    k, r : ndarray, shape (n_weights,), and float
        From :meth:`UnknownCadence.observation`.
    deviation : float
        ``u``: the measured log stride duration minus the one ``m0`` belongs to.
    """
    pk = cov @ k
    s = float(k @ pk) + r
    innovation = deviation - float(k @ (mean - prior_mean))
    mean += pk * (innovation / s)
    cov -= np.outer(pk, pk / s)
    mirror_upper_to_lower(cov)
