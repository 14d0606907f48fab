"""Delayed-input check: a channel that starts to lag the others is a fault, not a person.

A wireless insole or IMU whose link congests delivers its data late, by tens of milliseconds.
A consistently late channel looks like a person whose events are late; the posterior adapts to
it as it should for such a person, and the ankle follows the wrong timing. A delayed toe
sensor (100 ms) costs 4 deg RMSE and a delayed heel sensor (which also drags the phase,
anchored on its strikes) 2 deg, where losing either sensor costs under 0.5 deg (README, "The
sensor-fault campaign"). So a delayed channel is better treated as missing.

The statistic is each channel's timing relative to the others:

1. Every :data:`CHECK_PERIOD_S`, each observed channel is compared with the prior's mean
   curve at the running phase shifted by each lag of a grid (-150..150 ms, rate-scaled to
   phase): a squared error per lag, exponentially weighted (time constant
   :data:`FAST_TAU_S`) within each of :data:`PHASE_BINS` parts of the cycle and summed over
   them, so that every part of the stride counts alike whichever part was walked last. The
   lag of least error is the channel's lag against the population curve.
2. The median over the channels is removed: a common lag is the phase's (a delayed heel
   sensor delays the phase it anchors), not one channel's.
3. A person's own timing differs from the population's by a lag of their own, up to
   40 ms on the pressures and 130 ms on the thigh (measured over 12 unseen subjects x 3 walks).
   So what counts is the change: each channel's relative lag minus its slow baseline
   (time constant :data:`BASELINE_TAU_S`, the plain mean of its first
   :data:`BASELINE_START_S`; frozen while the channel is flagged).
4. A change of at least the threshold (``[filter] delayed_input_s``) held for
   :data:`HOLD_S` flags the channel, if the new lag also fits clearly better than the
   baseline's (:data:`EVIDENCE_RATIO`: a live channel whose error curve is flat has a best
   lag that wanders without meaning it); it is treated as missing until the change has
   stayed below half the threshold for as long.
5. A channel whose relative lag varies little between people may also have a bound
   (``[filter] delayed_input_bound_s``): a relative lag beyond it for :data:`HOLD_S` flags the
   channel too, and it clears below half the bound. That sees a delay present from the start,
   which the change-point test cannot (the channel sets its own baseline). A person's timing
   differences are fractions of the cycle, a link's delay is not: on strides longer than the
   model's mean the bound grows with the stride duration. The same evidence is asked for,
   against the lag of the other channels' median. On strides longer than any in training
   (where the population's curves are extrapolated) the change threshold grows too.

A flagged channel's delay is measured as long as it stays flagged (:meth:`DelayCheck.delay_s`):
a late heel sensor's strikes still anchor the phase, each taken that much earlier
(``OnlineEstimator(use_late_heel_strikes=...)``), where dropping them left the phase to the
lookup alone.

A channel must lag the median: several channels delayed together by one device (a whole
insole) shift the median with them. Measured (README, "The sensor-fault campaign"): at the
default 30 ms, in the closed loop, a toe sensor 100 ms late costs 7.68 deg RMSE instead of
10.81 (fault-free 6.33); offline no live channel was flagged in 1440 s of fault-free walking at
the demo's speeds nor in 12 walks each at 0.4, 0.5 and 0.7 m/s (at 0.3 m/s, below the training
speeds, in 2 of 12); 100 ms late from the start, 7.34 deg with the bound (12.09 without, first
version).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_LAG_S = 0.15
"""Largest lag tried, s: also the largest threshold that can be met."""

LAGS_S = np.arange(-MAX_LAG_S, MAX_LAG_S + 1e-4, 0.01)
"""Lags tried for each channel, s (positive = the channel lags the phase)."""

FAST_TAU_S = 3.0
"""Time constant of each lag's squared error, s: about three strides."""

PHASE_BINS = 10
"""Parts of the cycle with an error of their own. With one error over the whole cycle, the last
part of the stride weighed most and the best lag swung with the phase (by 50-60 ms within each
stride at 0.5 m/s, where a 3 s time constant spans 1.5 strides)."""

BASELINE_TAU_S = 20.0
"""Time constant of each channel's baseline relative lag, s (a person's own timing, which
drifts as the speed changes)."""

BASELINE_START_S = 4.0
"""The baseline is the plain mean of the relative lags of its first this many seconds (a
person's timing settles after the warm-up; started at the first lag it held the unsettled
value and flagged the settling), then the exponential average. Longer, it would follow a
delay that starts soon after (a plain mean over t seconds adapts with a time constant t)."""

HOLD_S = 0.5
"""A change must hold this long to flag a channel, and its end as long to clear it, s."""

CHECK_PERIOD_S = 0.04
"""The check runs every this long (s): its statistics span seconds, and a call costs about
6 us on this project's 2-core host, too much for every 1 ms sample of a real-time step."""

WARM_UP_S = 2.0 * FAST_TAU_S
"""Data a channel must have seen before its lag counts, s."""

EVIDENCE_RATIO = 1.1
"""A lag counts as late only if it fits clearly better: the error at the lag the channel should
have (its baseline for the change test, the other channels' median for the bound) at least this
many times the error at its best lag. On fault-free walks a live channel's lag wandered with a
ratio of 1.0-1.2 (thigh, shank; a flat error curve with several minima), a channel 100 ms late
gave 2.5-5.5 (medians)."""

N_PARAMS = 9
"""Scalars at the start of the parameter array (see :func:`mark_delayed`)."""

N_SCALARS = 6
"""Per-channel scalars after the lags' errors in the state array (see :func:`mark_delayed`)."""


@njit(cache=True)
def _update_lags(x, phase_pct, rate_pct_per_s, table, state, params) -> int:
    """Update each finite channel's squared error per lag in the current part of the cycle,
    and put its lag of least summed error (s) in its scratch column once it is warm (NaN
    otherwise). Returns how many have one."""
    n = x.size
    n_lags = (params.size - N_PARAMS - n) // 3
    n_grid = table.shape[1] - 1
    a_fast, warm = params[0], params[4]
    seen, now = n_lags + 2, n_lags + 4
    n_bins = (state.shape[1] - n_lags - N_SCALARS) // n_lags
    phase = phase_pct % 100.0
    bin0 = n_lags + N_SCALARS + min(int(phase * n_bins / 100.0), n_bins - 1) * n_lags
    scale = n_grid / 100.0
    g0 = phase * scale
    dg = rate_pct_per_s * scale
    lag0, cell, frac = N_PARAMS, N_PARAMS + n_lags, N_PARAMS + 2 * n_lags
    for j in range(n_lags):  # each lag's phase, as a grid cell and a fraction of it
        g = g0 - params[lag0 + j] * dg
        g -= n_grid * math.floor(g / n_grid)
        i0 = min(int(g), n_grid - 1)  # g can round to n_grid itself
        params[cell + j] = i0
        params[frac + j] = g - i0
    n_lag_now = 0
    for c in range(n):
        v = x[c]
        state[c, now] = np.nan
        if not math.isfinite(v):
            continue
        best = math.inf
        best_j = 0
        for j in range(n_lags):
            i0 = int(params[cell + j])
            e = v - (table[c, i0] + params[frac + j] * (table[c, i0 + 1] - table[c, i0]))
            part = state[c, bin0 + j]
            step = a_fast * (e * e - part)
            state[c, bin0 + j] = part + step
            total = state[c, j] + step  # the sum over the parts, kept up to date
            state[c, j] = total
            if total < best:
                best = total
                best_j = j
        state[c, seen] += 1.0
        if state[c, seen] >= warm:
            state[c, now] = params[lag0 + best_j]
            n_lag_now += 1
    return n_lag_now


@njit(cache=True)
def _median_of_finite(values, n_finite) -> float:
    """Median of the finite entries of ``values`` (``n_finite`` of them) without allocating:
    the value with as many below as above (the mean of the two middle ones for an even
    count)."""
    med_lo = med_hi = np.nan
    k_lo, k_hi = (n_finite - 1) // 2, n_finite // 2
    for v in values:
        if not math.isfinite(v):
            continue
        below = equal = 0
        for w in values:
            if math.isfinite(w):
                if w < v:
                    below += 1
                elif w == v:
                    equal += 1
        if below <= k_lo < below + equal:
            med_lo = v
        if below <= k_hi < below + equal:
            med_hi = v
    return 0.5 * (med_lo + med_hi)


@njit(cache=True)
def _lag_index(lag_s, params, n_lags) -> int:
    """Index of the lag tried nearest to ``lag_s`` (clipped to the grid)."""
    lo, hi = params[N_PARAMS], params[N_PARAMS + n_lags - 1]
    j = int(round((lag_s - lo) / (hi - lo) * (n_lags - 1)))
    return min(max(j, 0), n_lags - 1)


@njit(cache=True)
def mark_delayed(
    x: np.ndarray,
    phase_pct: float,
    rate_pct_per_s: float,
    table: np.ndarray,
    state: np.ndarray,
    params: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Update the lag statistics with one update sample; copy ``x`` to ``out`` with the
    flagged channels replaced by NaN. True if any channel is flagged.

    Parameters
    ----------
    x : ndarray, shape (n,)
        This update sample (NaN = missing; not modified).
    phase_pct, rate_pct_per_s : float
        The running phase at this sample and its rate.
    table : ndarray, shape (n, n_grid + 1)
        The prior's mean curve of each channel at ``100 * j / n_grid`` % phase, the first
        column repeated at the end (so interpolation needs no wrap).
    state : ndarray, shape (n, n_lags + 6 + n_bins * n_lags)
        Per channel, updated in place: the squared error of each lag summed over the parts of
        the cycle, then the baseline relative lag (s; NaN = none yet), the hold counter and
        the updates seen, the flag (0; 1 = flagged by the change, 2 = by the bound alone),
        scratch (the channel's lag now, s), the baseline's updates; then each part's
        exponentially weighted squared error of each lag (part by part, ``n_lags`` each).
    params : ndarray, shape (9 + 3 * n_lags + n,)
        Error weight ``1 - exp(-dt * n_bins / FAST_TAU_S)`` (a part is updated on one call in
        ``n_bins``), baseline weight ``1 - exp(-dt / BASELINE_TAU_S)``, threshold (s), hold
        (calls), warm-up (calls), the reference rate (%/s; the bounds grow by this over the
        rate when the rate is below it; 0 = never), the evidence ratio (see
        :data:`EVIDENCE_RATIO`), the baseline's plain-mean start (calls), the slowest trained
        rate (%/s; below it the threshold grows by this over the rate; 0 = never), then the
        lags tried
        (s, ascending, equally spaced), then
        scratch for each lag's grid cell and fraction (shared by all channels), then each
        channel's bound on its relative lag (s; inf = none). One array each for state and
        parameters, so that a call unboxes few (each array argument costs about 0.3 us here).
    out : ndarray, shape (n,)
        Receives the checked sample.
    """
    n = x.size
    n_lags = (params.size - N_PARAMS - n) // 3
    a_base, thr, hold, rate_ref, evidence = params[1], params[2], params[3], params[5], params[6]
    n_start, rate_slowest = params[7], params[8]
    bound0 = N_PARAMS + 3 * n_lags
    base, count, flag, now, n_base = n_lags, n_lags + 1, n_lags + 3, n_lags + 4, n_lags + 5
    for c in range(n):
        out[c] = x[c]
    med = np.nan
    # Without a finite phase the statistics wait and the flags stand (a non-finite index
    # would read outside the table: compiled code does not check bounds).
    if math.isfinite(phase_pct) and math.isfinite(rate_pct_per_s):
        n_lag_now = _update_lags(x, phase_pct, rate_pct_per_s, table, state, params)
        if n_lag_now >= 3:  # fewer cannot tell one channel's lag from the phase's
            med = _median_of_finite(state[:, now], n_lag_now)
    # A person's timing differences are phase-like: on longer strides than the reference
    # they are longer in seconds, and so is the bound.
    stretch = 1.0
    if rate_pct_per_s > 0.0 and rate_pct_per_s < rate_ref:
        stretch = rate_ref / rate_pct_per_s
    # Beyond the slowest trained cadence the population's curves are extrapolated, and a
    # person's timing against them is unmeasured: the threshold grows with the stride too.
    if rate_pct_per_s > 0.0 and rate_pct_per_s < rate_slowest:
        thr *= rate_slowest / rate_pct_per_s
    flagged = False
    for c in range(n):
        lag = state[c, now]
        if math.isfinite(lag) and math.isfinite(med):
            rel = lag - med
            if not math.isfinite(state[c, base]):
                state[c, base] = rel
            change = rel - state[c, base]
            bound = params[bound0 + c] * stretch
            if state[c, flag] == 0.0:
                late = by_change = False
                if change >= thr or rel >= bound:  # and clearly so (EVIDENCE_RATIO)
                    best = state[c, _lag_index(lag, params, n_lags)] * evidence
                    by_change = change >= thr and state[c, _lag_index(
                        med + state[c, base], params, n_lags)] >= best
                    late = by_change or (
                        rel >= bound and state[c, _lag_index(med, params, n_lags)] >= best)
                state[c, count] = state[c, count] + 1.0 if late else 0.0
                if state[c, count] >= hold:
                    # 1 = by the change (the delay is the change), 2 = by the bound alone
                    # (late from the start: the delay is the relative lag itself).
                    state[c, flag], state[c, count] = (1.0 if by_change else 2.0), 0.0
                else:  # the baseline follows the person, never a flagged channel
                    state[c, n_base] += 1.0
                    w = a_base
                    if state[c, n_base] <= n_start:  # the plain mean at first
                        w = max(a_base, 1.0 / state[c, n_base])
                    state[c, base] += w * (rel - state[c, base])
            else:
                back = change < 0.5 * thr and rel < 0.5 * bound
                state[c, count] = state[c, count] + 1.0 if back else 0.0
                if state[c, count] >= hold:
                    state[c, flag], state[c, count] = 0.0, 0.0
        if state[c, flag] != 0.0:
            out[c] = np.nan
            flagged = True
    return flagged


def _finite_at_least(name: str, value, low: float) -> float:
    """``value`` as a float, or a ValueError naming ``name`` unless it is finite and >= low."""
    v = float(value)
    if not (math.isfinite(v) and v >= low):
        raise ValueError(f"{name}: expected a finite value >= {low:g}, got {value!r}")
    return v


class DelayCheck:
    """The check's parameters and state for one estimator.

    Parameters
    ----------
    prior_curves : ndarray, shape (n_grid, n)
        The prior's mean curve of each observed channel over one cycle (equally spaced).
    threshold_s : float
        Change of a channel's relative lag that flags it, s (> 0).
    call_period_s : float
        Time between the calls to :meth:`mark`, s.
    bounds_s : array_like, shape (n,), optional
        Each channel's bound on its relative lag, s (inf = none, the default).
    reference_rate_pct_per_s : float, optional
        Phase rate (%/s) below which the bounds grow with the stride duration (the model's
        mean cadence; 0 = they never do, the default).
    slowest_rate_pct_per_s : float, optional
        Phase rate (%/s) below which the change threshold grows with the stride duration (the
        slowest training cadence; 0 = it never does, the default).
    evidence_ratio : float, optional
        How many times the error at the lag a channel should have must exceed the error at
        its best lag for it to count as late (>= 1; default :data:`EVIDENCE_RATIO`).
    """

    def __init__(self, prior_curves: np.ndarray, threshold_s: float, call_period_s: float,
                 bounds_s: np.ndarray | None = None, reference_rate_pct_per_s: float = 0.0,
                 evidence_ratio: float = EVIDENCE_RATIO, slowest_rate_pct_per_s: float = 0.0):
        curves = np.asarray(prior_curves, dtype=float)
        self.table = np.ascontiguousarray(np.vstack([curves, curves[:1]]).T)
        n = self.table.shape[0]
        bounds = np.full(n, np.inf) if bounds_s is None else np.asarray(bounds_s, dtype=float)
        if bounds.shape != (n,) or np.any(~(bounds > 0)):
            raise ValueError(f"bounds_s: expected {n} values > 0 s (inf = none), got "
                             f"{bounds_s!r}")
        rate_ref = _finite_at_least("reference_rate_pct_per_s", reference_rate_pct_per_s, 0)
        rate_slowest = _finite_at_least("slowest_rate_pct_per_s", slowest_rate_pct_per_s, 0)
        evidence = _finite_at_least("evidence_ratio", evidence_ratio, 1)
        dt = float(call_period_s)
        self.params = np.concatenate([[
            1.0 - math.exp(-dt * PHASE_BINS / FAST_TAU_S),
            1.0 - math.exp(-dt / BASELINE_TAU_S),
            float(threshold_s),
            max(1.0, round(HOLD_S / dt)),
            max(1.0, round(WARM_UP_S / dt)),
            rate_ref,
            evidence,
            max(1.0, round(BASELINE_START_S / dt)),
            rate_slowest,
        ], LAGS_S, np.zeros(2 * LAGS_S.size), bounds])
        self.out = np.empty(self.table.shape[0])
        self.reset()

    def reset(self) -> None:
        """Forget every channel's lag (after a restart)."""
        k = LAGS_S.size
        self.state = np.zeros((self.table.shape[0], k + N_SCALARS + PHASE_BINS * k))
        self.state[:, k] = np.nan  # no baseline yet

    def mark(self, x: np.ndarray, phase_pct: float, rate_pct_per_s: float) -> bool:
        """Run :func:`mark_delayed` on one update sample; the checked sample is in ``out``."""
        return mark_delayed(x, phase_pct, rate_pct_per_s, self.table, self.state, self.params,
                            self.out)

    @property
    def flagged(self) -> np.ndarray:
        """Which channels are flagged now, shape (n,) of bool."""
        return self.state[:, LAGS_S.size + 3] != 0.0

    def delay_s(self, channel: int) -> float:
        """A flagged channel's delay now, s (NaN when not flagged or not measured now).

        Its relative lag minus its baseline when the change flagged it (the baseline is the
        person's own timing, frozen since), the relative lag itself when the bound did (a
        channel late from the start has no baseline of its own).
        """
        k = LAGS_S.size
        flag = self.state[channel, k + 3]
        lags = self.state[:, k + 4]
        lag = lags[channel]
        n_finite = int(np.isfinite(lags).sum())
        if flag == 0.0 or not math.isfinite(lag) or n_finite < 3:
            return math.nan
        rel = lag - _median_of_finite(lags, n_finite)  # the median the check removes
        return rel - self.state[channel, k] if flag == 1.0 else rel

    def get_state(self) -> np.ndarray:
        """The state as one array, shape (n, n_lags + 6 + n_bins * n_lags) (a copy)."""
        return self.state.copy()

    def set_state(self, state: np.ndarray) -> None:
        """Restore :meth:`get_state`'s array (shape checked by the caller)."""
        self.state[:] = state

    def accepts_state(self, state: np.ndarray) -> bool | None:
        """True if ``state`` has this check's shape, None if it is the shape of the check
        before the parts of the cycle (a state from then: the check restarts), False
        otherwise."""
        if state.shape == self.state.shape:
            return True
        if state.shape == (self.table.shape[0], LAGS_S.size + 5):
            return None
        return False


def warm_up() -> None:
    """Load (or compile) the kernel before the first real-time step."""
    check = DelayCheck(np.zeros((4, 3)), 0.04, 0.01)
    check.mark(np.zeros(3), 0.0, 100.0)
