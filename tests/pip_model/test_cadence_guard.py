"""The cadence guard on synthetic swing peaks: fires on a rate far off, only then, state."""

import math

import numpy as np
import pytest

from pip_model.cadence_guard import GUARD_FRACTION, CadenceGuard
from pip_model.errors import PIPValueError

DT = 0.01
PEAK = 300.0


def _velocity(n: int, stride_s: float, spike_every: int = 0,
              second_hump: bool = False) -> np.ndarray:
    """A shank-like angular velocity: one mid-swing peak of PEAK per stride, a dip after
    (with ``second_hump``, the swing has two humps 0.15 s apart, as slow walks can have)."""
    t = np.arange(n) * DT
    phase = (t / stride_s) % 1.0
    v = PEAK * np.exp(-0.5 * ((phase - 0.85) / 0.05) ** 2) - 120.0 * np.exp(
        -0.5 * ((phase - 0.03) / 0.03) ** 2)
    if second_hump:
        v = np.where((phase > 0.85) & (phase < 0.85 + 0.15 / stride_s), 0.1 * PEAK, v)
        hump = 0.85 + 0.15 / stride_s
        v += 0.8 * PEAK * np.exp(-0.5 * ((phase - hump) / 0.012) ** 2)
    if spike_every:
        v[spike_every::spike_every] = 5 * PEAK  # one-sample spikes
    return v


def _run(guard: CadenceGuard, v: np.ndarray, rate: float,
         k0: int = 0) -> tuple[float, list[int]]:
    fired_at = []
    for k, value in enumerate(v, start=k0):
        new = guard.observe(float(value), k, rate)
        if new is not None:
            rate = new
            fired_at.append(k)
    return rate, fired_at


def test_a_rate_locked_at_twice_the_cadence_is_reset_after_two_strides():
    guard = CadenceGuard(PEAK, DT, (20.0, 240.0))
    stride_s = 2.4  # 41.7 %/s, a very slow walk
    rate, fired_at = _run(guard, _velocity(3000, stride_s), rate=83.0)
    assert rate == pytest.approx(100.0 / stride_s, rel=0.01)
    assert len(fired_at) == 1  # once set, the rate is within the margin: no second firing
    # The third peak completes the second stride (peaks at 0.85 of each stride; the first
    # one counts: the walk starts below the re-arm level).
    assert fired_at[0] * DT == pytest.approx(2.85 * stride_s, abs=0.3)
    assert guard.fired == 1


def test_a_second_hump_in_the_same_swing_is_not_a_stride():
    """A dip below the re-arm level between two humps of one swing makes a second peak 0.15 s
    after the first: far too soon for a stride, so the stride runs on from the first."""
    v = _velocity(3000, 2.4, second_hump=True)
    humps = np.flatnonzero((v[1:] > 0.4 * PEAK) & (v[:-1] <= 0.4 * PEAK))
    assert len(humps) >= 2 * 10  # the signal really has two crossings per swing
    guard = CadenceGuard(PEAK, DT, (20.0, 240.0))
    rate, fired_at = _run(guard, v, rate=83.0)
    assert rate == pytest.approx(100.0 / 2.4, rel=0.02) and len(fired_at) == 1
    assert fired_at[0] * DT < 3.0 * 2.4  # after the third swing, as with one hump


def test_a_rate_within_the_margin_is_never_touched():
    true_rate = 100.0 / 1.1
    margin = 0.8 * GUARD_FRACTION
    for off in (-margin, 0.0, margin):
        guard = CadenceGuard(PEAK, DT, (20.0, 240.0))
        rate, fired_at = _run(guard, _velocity(3000, 1.1), rate=true_rate * (1 + off))
        assert not fired_at and rate == true_rate * (1 + off)


def test_spikes_and_missing_values_do_not_make_strides():
    guard = CadenceGuard(PEAK, DT, (20.0, 240.0))
    v = _velocity(3000, 2.4, spike_every=37)  # one-sample spikes far above the threshold
    v[500:700] = np.nan  # missing for 2 s (no peak is lost: NaN changes nothing)
    rate, fired_at = _run(guard, v, rate=83.0)
    assert rate == pytest.approx(100.0 / 2.4, rel=0.05) and len(fired_at) == 1
    # Spikes alone, on a flat signal: no peak at all.
    quiet = CadenceGuard(PEAK, DT, (20.0, 240.0))
    flat = np.zeros(3000)
    flat[::37] = 5 * PEAK
    assert _run(quiet, flat, rate=83.0)[1] == []


def test_strides_that_disagree_or_leave_the_plausible_range_do_not_fire():
    guard = CadenceGuard(PEAK, DT, (50.0, 240.0))  # 2.4 s strides (41.7 %/s) are implausible
    assert _run(guard, _velocity(3000, 2.4), rate=83.0)[1] == []
    # Alternating stride times (1.0 s, 1.4 s): consecutive strides never agree within 10 %.
    v = np.concatenate([_velocity(100, 1.0), _velocity(140, 1.4)] * 10)
    assert _run(CadenceGuard(PEAK, DT, (20.0, 240.0)), v, rate=200.0)[1] == []


def test_state_round_trip_and_validation():
    guard = CadenceGuard(PEAK, DT, (20.0, 240.0))
    v = _velocity(3000, 2.4)
    _run(guard, v[:400], rate=83.0)
    twin = CadenceGuard(PEAK, DT, (20.0, 240.0))
    twin.set_state(guard.get_state())
    assert _run(guard, v[400:], 83.0, 400) == _run(twin, v[400:], 83.0, 400)
    assert guard.fired == 1
    with pytest.raises(PIPValueError, match="expected shape"):
        twin.set_state(np.zeros(4))
    for bad in (dict(peak_velocity=0.0), dict(peak_velocity=math.nan),
                dict(sample_period_s=0.0), dict(rate_range_pct_per_s=(50.0, 20.0))):
        args = dict(peak_velocity=PEAK, sample_period_s=DT, rate_range_pct_per_s=(20.0, 240.0))
        args.update(bad)
        with pytest.raises(PIPValueError):
            CadenceGuard(**args)
