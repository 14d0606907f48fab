"""DTW alignment of gait cycles to a common reference: a phase value for every training sample.

Features are the phase angle, its angular velocity and its angular acceleration; the acceleration
comes from the analytic basis derivative of the cycle's velocity fit (as in the PIP paper).
DTW itself is dtaidistance's C implementation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from dtaidistance import dtw_ndim

from pip_model.basis import PHASE_PERIOD_PCT, VonMisesBasis
from pip_model.checks import check_bool, check_integer, check_number, is_number
from pip_model.errors import PIPValueError
from pip_model.weights import fit_weights

MAX_N_REFERENCE = 10_000
"""Largest ``n_reference`` (and ``smoothing_samples``): DTW's cost grows with it."""
MAX_N_ITERATIONS = 100
"""Largest ``n_iterations``: each aligns every cycle again."""


@dataclass(frozen=True)
class AlignmentConfig:
    """DTW alignment settings.

    Parameters
    ----------
    method : {"linear", "dtw"}
        ``"dtw"`` is the paper's alignment; ``"linear"`` uses time within the cycle. Measured on
        the synthetic walker (README, "Choices made by measurement"), linear gave lower fit
        residuals and lower unseen-subject errors, so it is the default.
    n_reference : int
        Points of the reference cycle over 0..100 %.
    window_fraction : float
        Sakoe-Chiba band as a fraction of the longer sequence (0 < w <= 1).
    n_iterations : int
        Reference refinements: after aligning, the reference is re-estimated as the mean of the
        aligned cycles and everything is aligned again (a DBA-style iteration).
    feature_weights : tuple of float
        Relative weight of angle, velocity and acceleration in the DTW distance.
    penalty : float
        DTW's penalty for a step off the diagonal (>= 0).
    normalise_per_cycle : bool
        Standardise each cycle's features before aligning.
    smoothing_samples : int
        Half-width of the moving average applied to each warp (0 or 1: none).
    """

    method: str = "linear"
    n_reference: int = 100
    window_fraction: float = 0.2
    n_iterations: int = 1
    feature_weights: tuple[float, float, float] = (1.0, 1.0, 0.5)
    penalty: float = 2.0
    normalise_per_cycle: bool = True
    smoothing_samples: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.method, str) or self.method not in ("dtw", "linear"):
            raise PIPValueError(f"method: expected 'dtw' or 'linear', got {self.method!r}")
        check_integer("n_reference", self.n_reference, 10, MAX_N_REFERENCE)
        check_number("window_fraction", self.window_fraction, 0.0, 1.0, low_open=True)
        check_integer("n_iterations", self.n_iterations, 0, MAX_N_ITERATIONS)
        weights = self.feature_weights
        if not (isinstance(weights, (list, tuple)) and len(weights) == 3
                and all(is_number(w) and math.isfinite(w) and w >= 0 for w in weights)):
            raise PIPValueError(
                f"feature_weights: expected 3 finite non-negative values, got {weights!r}"
            )
        object.__setattr__(self, "feature_weights", tuple(weights))
        check_number("penalty", self.penalty, 0.0)
        check_bool("normalise_per_cycle", self.normalise_per_cycle)
        check_integer("smoothing_samples", self.smoothing_samples, 0, MAX_N_REFERENCE,
                      note="0 = off")


def cycle_features(
    angle: np.ndarray, velocity: np.ndarray, duration_s: float, basis: VonMisesBasis
) -> np.ndarray:
    """Angle, velocity and acceleration of one cycle.

    The acceleration is ``d(velocity)/d(phase) * d(phase)/dt`` from the analytic derivative of
    the velocity's basis fit over the cycle's linear time phase.

    Parameters
    ----------
    angle, velocity : ndarray, shape (n_samples,)
    duration_s : float

    Returns
    -------
    ndarray, shape (n_samples, 3)
    """
    n = angle.shape[0]
    linear_phase = np.arange(n) * (PHASE_PERIOD_PCT / n)
    w, _ = fit_weights(basis, linear_phase, velocity[:, None])
    phase_rate_pct_per_s = PHASE_PERIOD_PCT / duration_s
    accel = basis.derivative(linear_phase) @ w[0] * phase_rate_pct_per_s
    return np.column_stack([angle, velocity, accel])


def _interp_missing(x: np.ndarray) -> np.ndarray:
    """Fill NaN samples of a (n,) array by linear interpolation (edges held)."""
    m = np.isfinite(x)
    if m.all():
        return x
    idx = np.arange(x.shape[0])
    return np.interp(idx, idx[m], x[m])


def _resample_periodic(x: np.ndarray, n_out: int) -> np.ndarray:
    """Resample a (n, d) cycle, linear time phase, to (n_out, d)."""
    n = x.shape[0]
    src = np.arange(n + 1) / n
    dst = np.arange(n_out) / n_out
    closed = np.vstack([x, x[:1]])
    return np.column_stack([np.interp(dst, src, closed[:, j]) for j in range(x.shape[1])])


def _path_to_phase(path: list[tuple[int, int]], n: int, n_ref: int) -> np.ndarray:
    """Mean matched reference index per sample -> monotone phase in [0, 100)."""
    ii = np.fromiter((p[0] for p in path), dtype=int, count=len(path))
    jj = np.fromiter((p[1] for p in path), dtype=float, count=len(path))
    sums = np.bincount(ii, weights=jj, minlength=n)
    counts = np.bincount(ii, minlength=n)
    phase = sums / np.maximum(counts, 1) * (PHASE_PERIOD_PCT / n_ref)
    phase = np.maximum.accumulate(phase)
    return np.clip(phase, 0.0, np.nextafter(PHASE_PERIOD_PCT, 0.0))


def align_cycles(
    angles: list[np.ndarray],
    velocities: list[np.ndarray],
    durations_s: list[float],
    basis: VonMisesBasis,
    config: AlignmentConfig | None = None,
) -> tuple[list[np.ndarray], np.ndarray]:
    """Align every cycle to a common reference by multivariate DTW.

    Parameters
    ----------
    angles, velocities : list of ndarray, each shape (n_samples_i,)
        The phase channels of each cycle (NaN samples are interpolated for alignment only).
    durations_s : list of float
    basis : VonMisesBasis
        Used for the velocity fit that gives the acceleration feature.
    config : AlignmentConfig, optional

    Returns
    -------
    phases : list of ndarray, each shape (n_samples_i,)
        Aligned phase (%) of every sample, monotone, starting at 0.
    reference : ndarray, shape (n_reference, 3)
        The final reference features (un-normalised).
    """
    cfg = config or AlignmentConfig()
    if not angles:
        raise PIPValueError("align_cycles: no cycles to align")
    if cfg.method == "linear":
        phases = [np.arange(len(a)) * (PHASE_PERIOD_PCT / len(a)) for a in angles]
        return phases, np.zeros((cfg.n_reference, 3))
    feats = [
        cycle_features(_interp_missing(a), _interp_missing(v), d, basis)
        for a, v, d in zip(angles, velocities, durations_s, strict=True)
    ]
    stacked = np.vstack(feats)
    scale = np.asarray(cfg.feature_weights) / np.maximum(stacked.std(axis=0), 1e-12)
    if cfg.normalise_per_cycle:
        feats = [(f - f.mean(axis=0)) / np.maximum(f.std(axis=0), 1e-12) for f in feats]
        stacked = np.vstack(feats)
        scale = np.asarray(cfg.feature_weights) / np.maximum(stacked.std(axis=0), 1e-12)
    scaled = [np.ascontiguousarray(f * scale) for f in feats]
    reference = np.mean([_resample_periodic(f, cfg.n_reference) for f in scaled], axis=0)
    phases: list[np.ndarray] = []
    for iteration in range(cfg.n_iterations + 1):
        phases = []
        ref = np.ascontiguousarray(reference)
        for f in scaled:
            window = max(2, int(cfg.window_fraction * max(len(f), cfg.n_reference)))
            window += abs(len(f) - cfg.n_reference)
            path = dtw_ndim.warping_path(f, ref, window=window, penalty=cfg.penalty, use_c=True)
            ph = _path_to_phase(path, len(f), cfg.n_reference)
            if cfg.smoothing_samples > 1:
                ph = _smooth_monotone(ph, cfg.smoothing_samples)
            phases.append(ph)
        if iteration < cfg.n_iterations:
            reference = _mean_aligned(scaled, phases, cfg.n_reference)
    return phases, reference / np.where(scale > 0, scale, 1.0)


def _smooth_monotone(phase: np.ndarray, width: int) -> np.ndarray:
    """Moving-average a monotone warp (edges anchored at 0 and the last value), shape kept."""
    n = phase.shape[0]
    step = phase[-1] / max(n - 1, 1)
    pad_lo = -step * np.arange(width, 0, -1)
    pad_hi = phase[-1] + step * np.arange(1, width + 1)
    ext = np.concatenate([pad_lo, phase, pad_hi])
    kernel = np.ones(2 * width + 1) / (2 * width + 1)
    out = np.convolve(ext, kernel, mode="same")[width : width + n]
    out = np.maximum.accumulate(out - out[0])
    return np.clip(out, 0.0, np.nextafter(PHASE_PERIOD_PCT, 0.0))


def _mean_aligned(scaled: list[np.ndarray], phases: list[np.ndarray], n_ref: int) -> np.ndarray:
    """Average the cycles' features on the aligned phase grid, shape (n_ref, n_features)."""
    grid = np.arange(n_ref) * (PHASE_PERIOD_PCT / n_ref)
    acc = np.zeros((n_ref, scaled[0].shape[1]))
    for f, ph in zip(scaled, phases, strict=True):
        # Strictly increasing abscissa for interp: add a tiny ramp where phase is flat.
        ph_s = ph + np.arange(len(ph)) * 1e-9
        closed_ph = np.append(ph_s, PHASE_PERIOD_PCT)
        closed_f = np.vstack([f, f[:1]])
        acc += np.column_stack(
            [np.interp(grid, closed_ph, closed_f[:, j]) for j in range(f.shape[1])]
        )
    return acc / len(scaled)
