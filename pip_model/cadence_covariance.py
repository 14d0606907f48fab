"""The prior covariance that goes with a prior mean on the cadence line.

With the cadence prior (:mod:`pip_model.cadence_prior`) the prior mean moves along the training
cycles' regression of the weights on the log stride duration, so the spread it has to cover is
the spread about that line, not about the pooled mean. The covariance about the line (the
*residual* one) is narrower where the speed explains the weights, and wins when there are
enough people to tell the two apart; with few people the regression itself is uncertain and the
pooled covariance, which also covers the line's error, predicts better (README "Choices made by
measurement"). So the covariance is the blend ``(1 - g) * residual + g * pooled``, each cross-
shrunk as the fit shrinks the pooled one, with ``g`` chosen by leave-persons-out
cross-validation: each fold fits the line and both covariances on the other persons, conditions
the held-out cycles' control channels on their observed weights with each ``g`` of
:data:`BLEND_GRID`, and the ``g`` of least summed error (the curve's mean square over the
cycle) is taken.
"""

from __future__ import annotations

import numpy as np

from pip_model.cadence_prior import cadence_line
from pip_model.errors import PIPValueError
from pip_model.weights import _cluster_codes, shrink_cross_block, shrunk_covariance

BLEND_GRID = (0.0, 0.25, 0.5, 0.75, 1.0)
"""Blends tried, 0 = the residual covariance, 1 = the pooled one."""


def residual_covariance(weights: np.ndarray, log_durations: np.ndarray) -> np.ndarray:
    """Shrunk covariance of the weights about their cadence line, shape (n_weights, n_weights)
    (the estimator of :func:`pip_model.weights.shrunk_covariance`)."""
    mean, slope, xm = cadence_line(weights, log_durations)
    resid = weights - mean - np.outer(np.asarray(log_durations) - xm, slope)
    return shrunk_covariance(resid)[1]


def cross_shrunk(cov: np.ndarray, blocks, intensities) -> np.ndarray:
    """``cov`` with each block's cross-covariance shrunk by its intensity
    (:func:`pip_model.weights.shrink_cross_block`; a new array where any is > 0)."""
    for block, s in zip(blocks, intensities, strict=True):
        if s > 0:
            cov = shrink_cross_block(cov, block, s)
    return cov


def cv_blend(
    weights: np.ndarray,
    log_durations: np.ndarray,
    clusters,
    blocks,
    cross_intensities,
    observed: slice,
    observed_noise_cov: np.ndarray,
    metric: np.ndarray,
    max_folds: int = 20,
) -> tuple[float, dict[float, float]]:
    """The blend of :data:`BLEND_GRID` that predicts held-out persons' control curves best.

    Parameters
    ----------
    weights : ndarray, shape (n_cycles, n_weights)
    log_durations : ndarray, shape (n_cycles,)
        Each cycle's log stride duration.
    clusters : sequence, length n_cycles
        The person of each cycle (folds leave out whole persons; more than ``max_folds``
        persons are dealt to the folds in turn).
    blocks : sequence of slice
        Each control channel's weights.
    cross_intensities : sequence of float
        Each block's cross-covariance shrinkage (as the fit applies it), one per block.
    observed : slice
        The observed channels' weights, conditioned on.
    observed_noise_cov : ndarray, shape (n_observed, n_observed)
        Noise of one cycle's observed weights.
    metric : ndarray, shape (n_block, n_block)
        Metric of a block's error (mean square of the curve over the cycle).

    Returns
    -------
    blend : float
        The chosen ``g``; 1 (the pooled covariance) with fewer than 2 persons.
    rmse : dict of float to float
        Held-out RMS error of the control curves per ``g`` (in the channel's unit; empty with
        fewer than 2 persons).
    """
    w = np.asarray(weights, dtype=float)
    x = np.asarray(log_durations, dtype=float)
    if w.ndim != 2 or x.shape != (w.shape[0],):
        raise PIPValueError(f"cv_blend: weights {w.shape} and log durations {x.shape} disagree")
    codes, n_clusters = _cluster_codes(clusters, w.shape[0])
    n_folds = min(n_clusters, max_folds)
    if n_folds < 2:
        return 1.0, {}
    fold_of = codes % n_folds
    obs_idx = np.arange(w.shape[1])[observed]
    sq = {g: 0.0 for g in BLEND_GRID}
    count = 0
    for f in range(n_folds):
        train, test = fold_of != f, fold_of == f
        mean, slope, xm = cadence_line(w[train], x[train])
        pooled = cross_shrunk(shrunk_covariance(w[train])[1], blocks, cross_intensities)
        resid = cross_shrunk(residual_covariance(w[train], x[train]), blocks,
                              cross_intensities)
        dev = w[test] - mean - np.outer(x[test] - xm, slope)  # about the fold's line
        d_obs = dev[:, obs_idx]
        for g in BLEND_GRID:
            cov = (1.0 - g) * resid + g * pooled
            gain_rhs = np.linalg.solve(cov[np.ix_(obs_idx, obs_idx)] + observed_noise_cov,
                                       d_obs.T)  # (n_obs_w, n_test)
            for block in blocks:
                err = dev[:, block] - (cov[block][:, obs_idx] @ gain_rhs).T
                sq[g] += float(np.einsum("ni,ij,nj->", err, metric, err))
        count += int(test.sum()) * len(blocks)
    rmse = {g: float(np.sqrt(s / count)) for g, s in sq.items()}
    return min(BLEND_GRID, key=lambda g: (rmse[g], -g)), rmse
