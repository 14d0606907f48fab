"""Compiled kernels of the online estimator's hot path (numba, compiled once and cached).

One online step makes a few dozen small array operations; as numpy calls each costs 1-3 us of
dispatch for well under a microsecond of arithmetic. These kernels do the same arithmetic in
loops over the block structure of ``H`` (channel ``c`` observes ``psi . w_c``), so a step is a
handful of calls. The covariance is kept as ``P = P_base - W W^T``: an update appends its
factor ``W`` (one column per kept observation) and :func:`fold_blocks` folds it into ``P_base``,
in chunks of block columns (or the caller folds several at once with BLAS syrk).

Array conventions (all float64, C-contiguous): ``pb`` (n_w, n_w) with ``n_w = C * B``
channel-major; ``wt`` (capacity, n_w), the deferred factors ``W^T`` with the first ``m`` rows
in use; ``psi2`` (2, B)
basis values at the current and the lookahead phase.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

GATED = 16
"""Status bit: at least one observation was rejected by the innovation gate."""
NO_UPDATE = 8
"""Status bit: no observation was usable, the posterior is unchanged."""

# Reassociation lets LLVM vectorise the dot-product loops; NaN/Inf semantics stay IEEE.
_FAST = {"reassoc", "contract"}


@njit(cache=True, fastmath=_FAST)
def basis_and_slope(
    phase_pct, lookahead_phase_pct, centers_pct, kappa, alpha_rad_per_pct, norm,
    mean, n_slope, slope_scale, psi2, slope_out,
):  # fmt: skip
    """Basis values at two phases and the phase slope of the first ``n_slope`` channels.

    Parameters
    ----------
    phase_pct, lookahead_phase_pct : float
    centers_pct : ndarray, shape (B,)
    kappa, alpha_rad_per_pct, norm : float
        Von Mises concentration, phase-to-angle factor and normalisation.
    mean : ndarray, shape (C * B,)
        Weight mean (for the slopes).
    n_slope : int
        Channels (the first ones) whose slope ``slope_scale * d(psi . w_c)/dphase`` is wanted.
    psi2 : ndarray, shape (2, B)
        Output: values at ``phase_pct`` (row 0) and ``lookahead_phase_pct`` (row 1).
    slope_out : ndarray, shape (>= n_slope,)
        Output: the slopes (deg per phase %, times ``slope_scale``).
    """
    b = centers_pct.shape[0]
    dpsi = np.empty(b)
    for j in range(b):
        a0 = alpha_rad_per_pct * (phase_pct - centers_pct[j])
        a1 = alpha_rad_per_pct * (lookahead_phase_pct - centers_pct[j])
        v0 = norm * math.exp(kappa * (math.cos(a0) - 1.0))
        psi2[0, j] = v0
        psi2[1, j] = norm * math.exp(kappa * (math.cos(a1) - 1.0))
        dpsi[j] = -kappa * alpha_rad_per_pct * math.sin(a0) * v0
    for c in range(n_slope):
        s = 0.0
        for j in range(b):
            s += mean[c * b + j] * dpsi[j]
        slope_out[c] = slope_scale * s


@njit(cache=True, fastmath=_FAST)
def condition(pb, wt, m, mean, psi, obs, y, r, slope, gate_sigma):
    """Kalman update of ``N(mean, pb - W W^T)`` on ``y_j = psi . w_{obs[j]} + e_j``.

    Innovation-gated at ``gate_sigma`` (0 = off) with the innovation SD widened by ``slope``;
    then the symmetric square-root downdate ``W_new = P H^T L^-T`` (``S = L L^T``) is appended
    to the deferred factors and ``mean += W_new L^-1 nu``. The caller keeps room for
    ``len(obs)`` more factors.

    Parameters
    ----------
    pb : ndarray, shape (n_w, n_w)
        Base covariance, symmetric (not modified).
    wt : ndarray, shape (capacity, n_w)
        Deferred factors ``W^T`` (one factor per row); rows ``m .. m + kept`` are written.
    m : int
        Rows of ``wt`` in use.
    mean : ndarray, shape (n_w,)
        Updated in place.
    psi : ndarray, shape (B,)
    obs : ndarray of int64, shape (o,)
        Channel of each observation.
    y, r, slope : ndarray, shape (o,)
        Values, noise variances (> 0) and gate widening (same units as ``y``).
    gate_sigma : float

    Returns
    -------
    status : int
        :data:`GATED` / :data:`NO_UPDATE` bits.
    m : int
        Factors in use after the update.
    """
    n_w = pb.shape[0]
    b = psi.shape[0]
    o = obs.shape[0]
    # U^T = H P = H P_base - (H W) W^T, (o, n_w); P_base is symmetric, so a row of H P_base is
    # a psi-weighted sum of contiguous rows of P_base.
    ut = np.zeros((o, n_w))
    for j in range(o):
        base = obs[j] * b
        for beta in range(b):
            p = psi[beta]
            for i in range(n_w):
                ut[j, i] += p * pb[base + beta, i]
        for k in range(m):
            hw = 0.0
            for beta in range(b):
                hw += psi[beta] * wt[k, base + beta]
            for i in range(n_w):
                ut[j, i] -= hw * wt[k, i]
    # Innovation, gated on its predictive SD (H P H^T + R + slope^2).
    nu = np.empty(o)
    keep = np.empty(o, dtype=np.int64)
    q = 0
    status = 0
    for j in range(o):
        base = obs[j] * b
        s = 0.0
        for beta in range(b):
            s += mean[base + beta] * psi[beta]
        nu[j] = y[j] - s
        if gate_sigma > 0.0:
            hph_jj = 0.0
            for beta in range(b):
                hph_jj += psi[beta] * ut[j, base + beta]
            z = abs(nu[j]) / math.sqrt(hph_jj + r[j] + slope[j] * slope[j])
            if not z <= gate_sigma:
                status |= GATED
                continue
        keep[q] = j
        q += 1
    if q == 0:
        return status | NO_UPDATE, m
    # S = H P H^T + R over the kept rows, and its Cholesky factor L (lower).
    chol = np.zeros((q, q))
    for a in range(q):
        ja = keep[a]
        base_a = obs[ja] * b
        for c in range(a + 1):
            jc = keep[c]
            s = 0.0
            for beta in range(b):
                s += psi[beta] * ut[jc, base_a + beta]
            if a == c:
                s += r[ja]
            for t in range(c):
                s -= chol[a, t] * chol[c, t]
            if a == c:
                if not s > 0.0:
                    return status | NO_UPDATE, m
                chol[a, a] = math.sqrt(s)
            else:
                chol[a, c] = s / chol[c, c]
    # e = L^-1 nu and W_new^T = L^-1 U^T (forward substitution on whole rows), then
    # mean += W_new e.
    for a in range(q):
        ja = keep[a]
        s = nu[ja]
        row = wt[m + a]
        for i in range(n_w):
            row[i] = ut[ja, i]
        for t in range(a):
            s -= chol[a, t] * nu[keep[t]]
            lat = chol[a, t]
            prev = wt[m + t]
            for i in range(n_w):
                row[i] -= lat * prev[i]
        inv = 1.0 / chol[a, a]
        for i in range(n_w):
            row[i] *= inv
        nu[ja] = s * inv
        e = nu[ja]
        for i in range(n_w):
            mean[i] += e * row[i]
    return status, m + q


@njit(cache=True, fastmath=_FAST)
def predict(pb, wt, m, mean, psi2, noise_var, out, folded_blocks, wanted):
    """Mean and SD of the wanted channels at both phases of ``psi2`` (SD includes the noise).

    Parameters
    ----------
    pb, wt, m, mean
        The weight distribution ``N(mean, pb - W W^T)`` (see :func:`condition`).
    psi2 : ndarray, shape (2, B)
    noise_var : ndarray, shape (C,)
    out : ndarray, shape (4, C)
        Output rows: mean and SD at ``psi2[0]``, mean and SD at ``psi2[1]``; NaN for the
        channels not wanted at that phase.
    folded_blocks : int
        Channels ``< folded_blocks`` have had the ``m`` factors folded into their blocks of
        ``pb`` already (a fold in progress, see :func:`fold_blocks`); 0 = none.
    wanted : ndarray of bool, shape (2, C)
        Channels to predict at ``psi2[0]`` (row 0) and ``psi2[1]`` (row 1).
    """
    b = psi2.shape[1]
    n_ch = noise_var.shape[0]
    for ch in range(n_ch):
        base = ch * b
        m_ch = m if ch >= folded_blocks else 0
        for k in range(2):
            if not wanted[k, ch]:
                out[2 * k, ch] = np.nan
                out[2 * k + 1, ch] = np.nan
                continue
            mu = 0.0
            v = 0.0
            for beta in range(b):
                mu += mean[base + beta] * psi2[k, beta]
                t = 0.0
                for gamma in range(b):
                    t += pb[base + beta, base + gamma] * psi2[k, gamma]
                v += psi2[k, beta] * t
            for mm in range(m_ch):
                hw = 0.0
                for beta in range(b):
                    hw += psi2[k, beta] * wt[mm, base + beta]
                v -= hw * hw
            v += noise_var[ch]
            out[2 * k, ch] = mu
            out[2 * k + 1, ch] = math.sqrt(v) if v > 0.0 else 0.0


@njit(cache=True, fastmath=_FAST)
def fold_blocks(pb, wt, m, b, block0, block1):
    """Fold the deferred factors into the block columns ``block0 .. block1 - 1`` of ``pb``.

    ``pb[i, j] -= sum_k wt[k, i] wt[k, j]`` for every ``i <= j`` with ``j`` in those block
    columns, each entry computed once and mirrored to ``pb[j, i]``, so ``pb`` stays exactly
    symmetric. Folding the block columns in increasing order, in any number of calls, folds the
    whole matrix: after block columns ``0 .. n - 1`` every entry with both indices below
    ``n * b`` is folded (what :func:`predict` needs to know), and nothing else is.

    Parameters
    ----------
    pb : ndarray, shape (n_w, n_w)
        Base covariance, modified in place.
    wt : ndarray, shape (capacity, n_w)
        Deferred factors ``W^T``; rows ``0 .. m - 1`` are folded (not modified).
    m : int
    b : int
        Block size (basis functions per channel).
    block0, block1 : int
        Block columns to fold, ``0 <= block0 <= block1 <= n_w / b``.
    """
    acc = np.empty(pb.shape[0])
    for j in range(block0 * b, block1 * b):
        for i in range(j + 1):
            acc[i] = 0.0
        for k in range(m):
            row = wt[k]
            wj = row[j]
            for i in range(j + 1):
                acc[i] += row[i] * wj
        # Row j's segment is contiguous; its mirror, column j, is written once per entry.
        for i in range(j + 1):
            v = pb[j, i] - acc[i]
            pb[j, i] = v
            pb[i, j] = v


def balanced_fold_chunks(n_blocks: int, n_chunks: int) -> tuple[tuple[int, int], ...]:
    """Split block columns ``0 .. n_blocks - 1`` into contiguous chunks of similar cost.

    Block column ``j`` of the upper triangle holds ``j + 1`` blocks, so equal numbers of block
    columns would not be equal work. The chunks are the greedy partition under the smallest
    cost cap that needs no more than ``n_chunks`` of them (the optimal contiguous partition).

    Returns
    -------
    chunks : tuple of (block0, block1)
        At most ``n_chunks`` non-empty chunks covering ``0 .. n_blocks`` in order.
    """
    if n_blocks < 1:
        return ()
    costs = [j + 1 for j in range(n_blocks)]

    def greedy(cap: int) -> list[tuple[int, int]]:
        chunks, start, load = [], 0, 0
        for j, cost in enumerate(costs):
            if load + cost > cap and j > start:
                chunks.append((start, j))
                start, load = j, 0
            load += cost
        chunks.append((start, n_blocks))
        return chunks

    n_chunks = max(1, int(n_chunks))
    cap = max(max(costs), -(-sum(costs) // n_chunks))
    while len(greedy(cap)) > n_chunks:
        cap += 1
    return tuple(greedy(cap))


@njit(cache=True, fastmath=_FAST)
def between_updates(
    x, phase_pct, lookahead_phase_pct, centers_pct, kappa, alpha_rad_per_pct, norm,
    mean, n_slope, slope_scale, psi2, slope_out,
    pb, wt, m, b, fold0, fold1, folded_blocks, noise_var, out, wanted,
):  # fmt: skip
    """A whole sample between updates in one call: basis, a fold chunk, predictions.

    :func:`basis_and_slope`, then :func:`fold_blocks` for block columns ``fold0 .. fold1 - 1``
    (none when equal), then :func:`predict` with ``folded_blocks`` (the fold's progress after
    the chunk). One call instead of three, because outside a tight loop each call into
    compiled code costs more than its arithmetic here.

    Parameters
    ----------
    x : ndarray, shape (n_observed,)
        The sample (only checked for finiteness).
    (the rest)
        As in the three kernels.

    Returns
    -------
    bool
        True when every value of ``x`` is finite.
    """
    basis_and_slope(
        phase_pct, lookahead_phase_pct, centers_pct, kappa, alpha_rad_per_pct, norm,
        mean, n_slope, slope_scale, psi2, slope_out,
    )  # fmt: skip
    if fold1 > fold0:
        fold_blocks(pb, wt, m, b, fold0, fold1)
    predict(pb, wt, m, mean, psi2, noise_var, out, folded_blocks, wanted)
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@njit(cache=True, fastmath=_FAST)
def update_sample(
    phase_pct, lookahead_phase_pct, centers_pct, kappa, alpha_rad_per_pct, norm,
    mean, slope_scale, psi2, slope_out,
    pb, wt, m, obs, y, obs_noise, inflation, gate_sigma, noise_var, out, wanted,
):  # fmt: skip
    """An update sample with every observed value present, in one call.

    :func:`basis_and_slope` (slopes of all ``len(obs)`` observed channels), :func:`condition` on
    all of them with noise ``obs_noise * inflation``, then :func:`predict` (the caller has
    folded every deferred factor into ``pb``, or keeps them all unfolded in ``wt``).

    Parameters
    ----------
    obs : ndarray of int64, shape (n_observed,)
        ``0 .. n_observed - 1``.
    y : ndarray, shape (n_observed,)
        The (finite) sample.
    obs_noise : ndarray, shape (n_observed,)
    inflation : float
        Factor on the observation noise (lookup distance), >= 1.
    (the rest)
        As in the three kernels.

    Returns
    -------
    status : int
    m : int
        Factors in use after the update.
    """
    n_obs = obs.shape[0]
    basis_and_slope(
        phase_pct, lookahead_phase_pct, centers_pct, kappa, alpha_rad_per_pct, norm,
        mean, n_obs, slope_scale, psi2, slope_out,
    )  # fmt: skip
    r = np.empty(n_obs)
    for j in range(n_obs):
        r[j] = obs_noise[j] * inflation
    status, m = condition(pb, wt, m, mean, psi2[0], obs, y, r, slope_out[:n_obs], gate_sigma)
    predict(pb, wt, m, mean, psi2, noise_var, out, 0, wanted)
    return status, m


@njit(cache=True)
def mirror_upper_to_lower(p):
    """Copy the strict upper triangle of a square C-ordered matrix onto the lower one.

    Parameters
    ----------
    p : ndarray, shape (n, n)
        Modified in place; exactly symmetric afterwards.
    """
    n = p.shape[0]
    for i in range(n):
        for j in range(i):
            p[i, j] = p[j, i]


@njit(cache=True, fastmath=_FAST)
def forget(mean, pb, wt, m, lam_mean, lam_cov, prior_mean_term, prior_cov_term):
    """Exact OU relaxation toward the prior, in place.

    ``mean = lam_mean * mean + prior_mean_term``, ``P = lam_cov * P + prior_cov_term`` with
    ``P = pb - W W^T`` (so ``W`` scales by ``lam_mean = sqrt(lam_cov)``).

    Parameters
    ----------
    mean : ndarray, shape (n_w,)
    pb, prior_cov_term : ndarray, shape (n_w, n_w)
    wt : ndarray, shape (capacity, n_w)
    m : int
    lam_mean, lam_cov : float
    prior_mean_term : ndarray, shape (n_w,)
    """
    n_w = pb.shape[0]
    for i in range(n_w):
        mean[i] = lam_mean * mean[i] + prior_mean_term[i]
        for j in range(n_w):
            pb[i, j] = lam_cov * pb[i, j] + prior_cov_term[i, j]
    for k in range(m):
        for i in range(n_w):
            wt[k, i] *= lam_mean


def warm_up() -> None:
    """Call every kernel once on tiny arrays of the production types.

    The first call of a kernel in a process loads its machine code (or compiles it, once per
    machine): tens of milliseconds that must not land in a real-time step. The estimator calls
    this at construction, which for the FMU is initialisation, not the first doStep.
    """
    n_b, n_w = 2, 4
    pb = np.eye(n_w)
    wt = np.zeros((4, n_w))
    mean = np.zeros(n_w)
    psi2 = np.empty((2, n_b))
    slope = np.zeros(1)
    basis_and_slope(0.0, 1.0, np.array([0.0, 50.0]), 1.0, 0.1, 1.0, mean, 1, 1.0, psi2, slope)
    obs = np.zeros(1, dtype=np.int64)
    _, m = condition(pb, wt, 0, mean, psi2[0], obs, np.zeros(1), np.ones(1), slope, 5.0)
    predict(pb, wt, m, mean, psi2, np.ones(2), np.empty((4, 2)), 0, np.ones((2, 2), np.bool_))
    fold_blocks(pb, wt, m, n_b, 0, 1)
    update_sample(
        0.0, 1.0, np.array([0.0, 50.0]), 1.0, 0.1, 1.0, mean, 1.0, psi2, slope,
        pb, wt, 0, obs, np.zeros(1), np.ones(1), 1.0, 5.0, np.ones(2), np.empty((4, 2)),
        np.ones((2, 2), np.bool_),
    )  # fmt: skip
    between_updates(
        np.zeros(1), 0.0, 1.0, np.array([0.0, 50.0]), 1.0, 0.1, 1.0, mean, 1, 1.0, psi2, slope,
        pb, wt, m, n_b, 0, 1, 1, np.ones(2), np.empty((4, 2)), np.ones((2, 2), np.bool_),
    )  # fmt: skip
    mirror_upper_to_lower(pb)
    forget(mean, pb, wt, m, 1.0, 1.0, mean, pb)
