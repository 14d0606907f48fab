"""Basis-weight regression and regularised weight distributions."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from pip_model.basis import VonMisesBasis
from pip_model.errors import PIPValueError


def fit_weights(
    basis: VonMisesBasis, phase_pct: np.ndarray, values: np.ndarray, ridge: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Fit basis weights to one cycle of every channel by ridge regression.

    Parameters
    ----------
    basis : VonMisesBasis
    phase_pct : ndarray, shape (n_samples,)
        Phase of each sample (aligned).
    values : ndarray, shape (n_samples, n_channels)
        Channel values; NaN samples are left out of that channel's fit.
    ridge : float
        Ridge penalty, relative to the mean diagonal of the Gram matrix.

    Returns
    -------
    weights : ndarray, shape (n_channels, n_basis)
    residual_sq_sum : ndarray, shape (n_channels,)
        Sum of squared fit residuals, and (second column implied) the count is the number of
        finite samples of each channel.
    """
    phase = np.asarray(phase_pct, dtype=float)
    y = np.asarray(values, dtype=float)
    if y.ndim != 2 or y.shape[0] != phase.shape[0]:
        raise PIPValueError(f"values: expected shape ({phase.shape[0]}, n_channels), got {y.shape}")
    phi = basis.values(phase)  # (n, B)
    n_basis = basis.n_basis
    weights = np.empty((y.shape[1], n_basis))
    residual = np.empty(y.shape[1])
    finite = np.isfinite(y)
    if finite.all():
        gram = phi.T @ phi
        gram[np.diag_indices(n_basis)] += ridge * np.trace(gram) / n_basis
        factor = cho_factor(gram)
        weights[:] = cho_solve(factor, phi.T @ y).T
        residual[:] = np.sum((y - phi @ weights.T) ** 2, axis=0)
        return weights, residual
    for c in range(y.shape[1]):
        m = finite[:, c]
        if m.sum() < n_basis:
            raise PIPValueError(f"channel {c}: only {int(m.sum())} finite samples in the cycle")
        p = phi[m]
        gram = p.T @ p
        gram[np.diag_indices(n_basis)] += ridge * np.trace(gram) / n_basis
        weights[c] = cho_solve(cho_factor(gram), p.T @ y[m, c])
        residual[c] = np.sum((y[m, c] - p @ weights[c]) ** 2)
    return weights, residual


def shrunk_covariance(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Mean and covariance with Schaefer-Strimmer shrinkage of correlations toward zero.

    The target keeps every variance and shrinks the correlations by the analytic optimal
    intensity (Schaefer & Strimmer 2005, target "D"), which is needed when there are more weights
    than cycles and helps well beyond that. A tiny diagonal jitter keeps the result positive
    definite when some weight has (near) zero variance.

    Parameters
    ----------
    samples : ndarray, shape (n_samples, n_dims)

    Returns
    -------
    mean : ndarray, shape (n_dims,)
    cov : ndarray, shape (n_dims, n_dims)
    shrinkage : float
        The intensity used, in [0, 1].
    """
    x = np.asarray(samples, dtype=float)
    n, d = x.shape
    if n < 2:
        raise PIPValueError(f"samples: need at least 2 samples for a covariance, got {n}")
    mean = x.mean(axis=0)
    xc = x - mean
    sd = xc.std(axis=0, ddof=1)
    sd_safe = np.where(sd > 0, sd, 1.0)
    z = xc / sd_safe
    # r_ij and the variance of its estimate, via matrix products (no n x d x d tensor).
    w_mean = (z.T @ z) / n
    w_sq = ((z * z).T @ (z * z)) / n
    r = w_mean * n / (n - 1)
    var_r = (w_sq - w_mean**2) * n / (n - 1) ** 3 * n
    off = ~np.eye(d, dtype=bool)
    denom = np.sum(r[off] ** 2)
    lam = 1.0 if denom <= 0 else float(np.clip(np.sum(var_r[off]) / denom, 0.0, 1.0))
    corr = r * (1.0 - lam)
    corr[np.diag_indices(d)] = 1.0
    cov = corr * np.outer(sd, sd)
    cov = 0.5 * (cov + cov.T)
    jitter = 1e-9 * max(float(np.mean(np.diag(cov))), 1e-12)
    cov[np.diag_indices(d)] += jitter
    return mean, cov, lam


def _block_mask(n_dims: int, block: slice) -> np.ndarray:
    """Boolean mask, shape (n_dims,), of the block's dimensions."""
    inside = np.zeros(n_dims, dtype=bool)
    inside[block] = True
    return inside


def shrink_cross_block(cov: np.ndarray, block: slice, intensity: float) -> np.ndarray:
    """Shrink the covariance between one block of weights and all others toward zero.

    ``(1 - intensity) * cov + intensity * blockdiag(cov[block, block], cov[rest, rest])``: a
    convex combination of two positive (semi)definite matrices, so the result stays positive
    definite; the block's own covariance and the rest's are unchanged.

    Parameters
    ----------
    cov : ndarray, shape (n_dims, n_dims)
    block : slice
        The block's indices.
    intensity : float
        In [0, 1].

    Returns
    -------
    ndarray, shape (n_dims, n_dims)
        A new matrix, exactly symmetric when ``cov`` is.
    """
    if not 0.0 <= intensity <= 1.0:
        raise PIPValueError(f"intensity: expected a value in [0, 1], got {intensity!r}")
    inside = _block_mask(cov.shape[0], block)
    cross = np.logical_xor.outer(inside, inside)
    out = cov.copy()
    out[cross] *= 1.0 - intensity
    return out


def _cluster_codes(clusters, n_samples: int) -> tuple[np.ndarray, int]:
    """Cluster index of each sample, shape (n_samples,), and the number of clusters.

    Labels are numbered in sorted order (by ``repr``), so the numbering does not depend on the
    samples' order; a dict codes them (``hash`` would merge ``-1`` and ``-2``).
    """
    labels = list(clusters)
    if len(labels) != n_samples:
        raise PIPValueError(f"clusters: expected {n_samples} labels, got {len(labels)}")
    codes = {c: k for k, c in enumerate(sorted(set(labels), key=repr))}
    return np.array([codes[c] for c in labels], dtype=np.int64), len(codes)


def cluster_cross_intensity(samples: np.ndarray, clusters, block: slice) -> float:
    """Schaefer-Strimmer intensity for one block's cross-correlations, samples clustered.

    The analytic intensity ``sum var(r_ij) / sum r_ij**2`` over the correlations between the
    block's dimensions and all others, with each ``var(r_ij)`` the cluster-robust (sandwich)
    variance: samples of one cluster (the cycles of one person) are not independent, so the
    intensity reflects how many clusters there are, not how many samples.

    Parameters
    ----------
    samples : ndarray, shape (n_samples, n_dims)
    clusters : sequence, length n_samples
        A hashable label per sample; one label per sample gives the ordinary (iid) intensity.
    block : slice
        The block's dimensions.

    Returns
    -------
    float
        In [0, 1]; 1 with a single cluster (nothing is known between clusters).
    """
    x = np.asarray(samples, dtype=float)
    n, d = x.shape
    inverse, n_clusters = _cluster_codes(clusters, n)
    if n_clusters < 2:
        return 1.0
    sd = x.std(axis=0, ddof=1)
    z = (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)
    inside = _block_mask(d, block)
    zb, zr = z[:, inside], z[:, ~inside]
    r = zb.T @ zr / (n - 1)  # (block, rest)
    var = np.zeros_like(r)
    for c in range(n_clusters):
        m = inverse == c
        s = zb[m].T @ zr[m] - m.sum() * r
        var += s * s
    var /= float(n) * float(n)
    denom = float(np.sum(r * r))
    return 1.0 if denom <= 0 else float(np.clip(np.sum(var) / denom, 0.0, 1.0))


def cv_cross_intensity(
    samples: np.ndarray,
    clusters,
    block: slice,
    observed: slice,
    observed_noise_cov: np.ndarray,
    metric: np.ndarray,
    max_folds: int = 20,
    one_se: bool = False,
) -> float:
    """Cross-validated intensity for one block's cross-covariance (see
    :func:`cv_cross_intensities`, of which this is the one-block case)."""
    return cv_cross_intensities(
        samples, clusters, [block], observed, observed_noise_cov, metric, max_folds, one_se
    )[0]


def _one_se_step(num: np.ndarray, den: np.ndarray, t: float) -> float:
    """How much more shrinkage the paired one-standard-error rule adds to the minimum ``t``.

    Fold ``f``'s held-out error at ``t* - delta`` exceeds its error at ``t*`` by ``delta h_f +
    delta**2 den_f``, ``h_f = 2 (num_f - t* den_f)`` (the ``h_f`` sum to 0), so the summed
    excess is ``delta**2 D``. The rule takes the largest ``delta`` whose summed excess is
    within one standard error of itself over the folds: ``(delta D)**2 = K var(h + delta
    den)``, a quadratic in ``delta``. ``num`` and ``den``, shape (K,), are the folds' terms of
    :func:`cv_cross_intensities`. Returns ``delta`` (1 when no finite root exists).
    """
    k = num.size
    h = 2.0 * (num - t * den)
    d = float(den.sum())
    var_h, var_d = float(np.var(h, ddof=1)), float(np.var(den, ddof=1))
    cov = float(np.cov(h, den, ddof=1)[0, 1])
    a = d * d - k * var_d
    if a <= 0.0:
        return 1.0
    b, c = -2.0 * k * cov, -k * var_h
    return float((-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a))


def cv_cross_intensities(
    samples: np.ndarray,
    clusters,
    blocks,
    observed: slice,
    observed_noise_cov: np.ndarray,
    metric: np.ndarray,
    max_folds: int = 20,
    one_se: bool = False,
) -> list[float]:
    """Cross-validated intensity for each block's cross-covariance, folds by cluster.

    With a block's cross-covariance scaled by ``1 - s`` (:func:`shrink_cross_block`), the
    block's conditional mean given the observed dimensions is ``mu_b + (1 - s) * K (x_o -
    mu_o)``, ``K = S_bo (S_oo + R)^-1`` (the observed block is not touched by the shrinkage).
    The prediction is linear in ``1 - s``, so the held-out squared error in the ``metric`` has a
    closed-form minimiser: ``1 - s = sum <K d, r>_M / sum <K d, K d>_M`` over the held-out
    samples, ``d`` their observed deviation and ``r`` their block deviation from the fold's
    mean. Each fold leaves out whole clusters (the cycles of one person, or of several when there
    are more than ``max_folds`` clusters), and its mean and covariance are the same estimators
    as the fit's (:func:`shrunk_covariance`); every block is scored on the same folds. Unlike
    :func:`cluster_cross_intensity`, which targets the covariance, this targets what the
    shrinkage is for: the prediction of the block on an unseen person.

    Parameters
    ----------
    samples : ndarray, shape (n_samples, n_dims)
    clusters : sequence, length n_samples
        A hashable label per sample (the person).
    blocks : sequence of slice
        Each block's dimensions (one control channel's weights), all of one size ``n_block``.
    observed : slice
        The dimensions conditioned on (the observed channels' weights), disjoint from every
        block.
    observed_noise_cov : ndarray, shape (n_observed, n_observed)
        Observation noise of the observed dimensions, ``R`` (weights of one cycle observed with
        the channels' noise).
    metric : ndarray, shape (n_block, n_block)
        Positive semidefinite metric of a block's error (``Phi^T Phi`` / n: the mean squared
        error of the curve over the cycle).
    max_folds : int
        At most this many folds; the clusters, in sorted order, are dealt to them in turn.
    one_se : bool
        Move each intensity from the minimum toward more shrinkage by the paired
        one-standard-error rule (:func:`_one_se_step`): the most shrinkage whose excess
        held-out error is within one standard error, over the folds, of that excess. With few
        people the folds disagree and the step is large; erring toward the population's mean
        command is the safe side of the two errors.

    Returns
    -------
    list of float
        One intensity per block, in [0, 1]; 1 with a single cluster (nothing is known between
        clusters).
    """
    x = np.asarray(samples, dtype=float)
    inverse, n_clusters = _cluster_codes(clusters, x.shape[0])
    if max_folds < 2:
        raise PIPValueError(f"max_folds: expected >= 2, got {max_folds!r}")
    n_folds = min(n_clusters, max_folds)
    if n_folds < 2:
        return [1.0] * len(blocks)
    fold = inverse % n_folds
    num = np.zeros((n_folds, len(blocks)))
    den = np.zeros((n_folds, len(blocks)))
    used = np.zeros(n_folds, dtype=bool)
    for f in range(n_folds):
        held = fold == f
        if np.count_nonzero(~held) < 2:
            continue
        used[f] = True
        mean, cov, _ = shrunk_covariance(x[~held])
        factor = cho_factor(cov[observed, observed] + observed_noise_cov)
        # The held-out observed deviations through (S_oo + R)^-1, shared by every block.
        z = cho_solve(factor, (x[held, observed] - mean[observed]).T).T  # (n_held, n_observed)
        for i, block in enumerate(blocks):
            pred = z @ cov[block, observed].T  # (n_held, n_block)
            pm = pred @ metric
            num[f, i] = float(np.sum(pm * (x[held, block] - mean[block])))
            den[f, i] = float(np.sum(pm * pred))
    num, den = num[used], den[used]
    out = []
    for i in range(len(blocks)):
        n, d = num[:, i].sum(), den[:, i].sum()
        if d <= 0:
            out.append(1.0)
            continue
        t = n / d  # 1 - s at the minimum of the summed held-out error
        s = 1.0 - t
        if one_se and num.shape[0] > 1:
            s += _one_se_step(num[:, i], den[:, i], t)
        out.append(float(np.clip(s, 0.0, 1.0)))
    return out
