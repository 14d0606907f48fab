"""A prior over the basis weights whose mean follows the cadence.

Walking faster changes every curve of the cycle, and it changes the cadence with it. The
tracker measures the cadence (its phase rate, re-anchored by heel strikes), so the prior's mean
need not sit at the middle of all speeds: it moves along the training cycles' linear regression
of the weights on the log stride duration. The covariance that goes with it is chosen in
training (``[model] cadence_covariance``: pooled, about the line, or a cross-validated blend;
:mod:`pip_model.cadence_covariance`), and before a person's first stride the estimator widens
it by the cadences' spread it leaves out (:mod:`pip_model.unknown_cadence`). Measured in README
"Choices made by measurement".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pip_model.errors import PIPValueError

MIN_LOG_DURATION_SD = 0.01
"""Below this spread of the training cycles' log stride durations (1 %) there is no cadence to
regress on (one speed, one person): the model then has no cadence prior."""


@dataclass(frozen=True)
class CadencePrior:
    """The weights' prior mean as a linear function of the log stride duration.

    Attributes
    ----------
    slope : ndarray, shape (n_weights,)
        Change of the mean weights per unit of log stride duration (log s).
    log_duration_ref : float
        Mean log stride duration of the training cycles (log s): there the prior mean is the
        pooled mean.
    log_duration_range : tuple of float
        Lowest and highest training log stride duration: the prior does not extrapolate past
        them.
    """

    slope: np.ndarray
    log_duration_ref: float
    log_duration_range: tuple[float, float]

    def clip(self, log_duration: float) -> float:
        """``log_duration`` limited to the training range."""
        lo, hi = self.log_duration_range
        return min(max(log_duration, lo), hi)

    def mean_at(self, pooled_mean: np.ndarray, log_duration: float) -> np.ndarray:
        """Prior mean at one log stride duration, shape (n_weights,) (a new array)."""
        return pooled_mean + self.slope * (self.clip(log_duration) - self.log_duration_ref)

    def as_array(self) -> np.ndarray:
        """``[log_duration_ref, lo, hi]``, shape (3,), as the model file stores it."""
        return np.array([self.log_duration_ref, *self.log_duration_range])


def log_stride_duration(rate_pct_per_s: float) -> float:
    """Log stride duration (log s) of a phase rate in % of the cycle per second."""
    return math.log(100.0 / rate_pct_per_s)


def fit_cadence_regression(weights: np.ndarray, durations_s: np.ndarray) -> CadencePrior | None:
    """Least-squares regression of each weight on the cycle's log stride duration.

    Parameters
    ----------
    weights : ndarray, shape (n_cycles, n_weights)
    durations_s : ndarray, shape (n_cycles,)
        Each cycle's duration (s), all > 0.

    Returns
    -------
    CadencePrior or None
        None when the log durations spread less than :data:`MIN_LOG_DURATION_SD`.
    """
    w = np.asarray(weights, dtype=float)
    d = np.asarray(durations_s, dtype=float)
    if w.ndim != 2 or d.shape != (w.shape[0],):
        raise PIPValueError(
            f"weights and durations: expected shapes (n, n_weights) and (n,), got {w.shape} "
            f"and {d.shape}"
        )
    if not np.all(np.isfinite(d) & (d > 0)):
        raise PIPValueError("durations_s: expected finite durations > 0")
    x = np.log(d)
    if x.size < 3 or float(np.std(x)) < MIN_LOG_DURATION_SD:
        return None
    _, slope, ref = cadence_line(w, x)
    return CadencePrior(slope, ref, (float(x.min()), float(x.max())))


def cadence_line(weights: np.ndarray, log_durations: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares line of each weight on the log stride duration.

    Parameters
    ----------
    weights : ndarray, shape (n_cycles, n_weights)
    log_durations : ndarray, shape (n_cycles,)

    Returns
    -------
    mean : ndarray, shape (n_weights,)
        The weights' mean (the line's value at the mean log duration).
    slope : ndarray, shape (n_weights,)
        Change of each weight per unit of log duration (0 if the durations do not spread).
    log_duration_mean : float
    """
    w = np.asarray(weights, dtype=float)
    x = np.asarray(log_durations, dtype=float)
    mean = w.mean(axis=0)
    xm = float(x.mean())
    xc = x - xm
    ss = float(xc @ xc)
    slope = (xc @ (w - mean)) / ss if ss > 0 else np.zeros(w.shape[1])
    return mean, slope, xm
