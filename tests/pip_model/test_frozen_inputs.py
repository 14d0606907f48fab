"""A value that stops changing is treated as missing (pip_model.frozen_inputs, OnlineEstimator)."""

import copy

import numpy as np
import pytest

from pip_model.config import FilterConfig
from pip_model.errors import PIPFileError, PIPValueError
from pip_model.frozen_inputs import mark_frozen, new_state
from pip_model.online import Status
from pip_model.phase import phase_difference
from pip_model.primitive import PeriodicInteractionPrimitive


def test_kernel_flags_a_value_repeated_limit_times_and_exempts_clip_levels():
    state, out = new_state(np.array([0.0, 0.0]), np.array([10.0, 10.0])), np.empty(2)
    flags = []
    # channel 0 sticks at 5 (inside the range), channel 1 at 0 (its clip level)
    for _ in range(6):
        flags.append(mark_frozen(np.array([5.0, 0.0]), state, 3, out))
    assert flags == [False, False, False, True, True, True]  # 3 repeats after the first
    assert np.isnan(out[0]) and out[1] == 0.0
    # a change ends it at once; NaN never counts as a repeat
    assert not mark_frozen(np.array([5.5, 0.0]), state, 3, out)
    assert out[0] == 5.5 and state[1, 0] == 0
    for _ in range(5):
        assert not mark_frozen(np.array([np.nan, 0.0]), state, 3, out)
    assert state[1, 0] == 0


def test_stuck_sensor_is_dropped_exactly_like_a_missing_one(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)[:400]
    k0, j = 200, 0
    limit = round(0.1 / 0.01)
    stuck = x.copy()
    stuck[k0:, j] = x[k0 - 1, j]  # frozen at the last live value
    missing = x.copy()
    missing[k0 - 1 + limit:, j] = np.nan  # what the check should turn it into
    kept = stuck.copy()
    a = small_model.start_estimator(sample_period_s=0.01, frozen_input_s=0.1)
    b = small_model.start_estimator(sample_period_s=0.01, frozen_input_s=0.0)
    ra = [a.step(row) for row in stuck]
    rb = [b.step(row) for row in missing]
    assert np.array_equal(stuck, kept)  # the caller's samples are not modified
    flagged = np.array([bool(r.status & Status.FROZEN_INPUT) for r in ra])
    assert not flagged[: k0 - 1 + limit].any() and flagged[k0 - 1 + limit:].all()
    for r, s in zip(ra, rb, strict=True):
        assert np.array_equal(r.mean, s.mean) and np.array_equal(r.lookahead_mean,
                                                                  s.lookahead_mean)


def test_a_stuck_phase_sensor_is_caught_without_the_gate(small_model, small_test_recording):
    """The gate's own test case (test_online): the angle stuck far off its curve for a stride.
    With the gate off, the frozen-input check alone keeps the phase."""
    rec = small_test_recording
    x = rec.select(small_model.observed_names)
    faulty = x.copy()
    window = slice(600, 700)
    faulty[window, small_model.observed_names.index("angle")] = 10.0
    errs = {}
    for frozen_s in (0.0, 0.1):
        est = small_model.start_estimator(sample_period_s=0.01, gate_sigma=0.0,
                                          frozen_input_s=frozen_s)
        phase = np.array([est.step(row).phase_pct for row in faulty])
        d = phase_difference(phase[window], rec.phase_pct[window])
        errs[frozen_s] = np.sqrt(np.mean(d**2))
    assert errs[0.1] < 3.0 < errs[0.0], errs


def test_live_signals_and_clip_levels_are_never_frozen(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)
    clipped = x.copy()
    low = small_model.observed_limits_[0, 1]
    clipped[100:300, 1] = low  # at the training minimum: a clip level, not a fault
    clipped[400:600, 1] = low - 5.0  # beyond it
    est = small_model.start_estimator(sample_period_s=0.01)
    assert est.frozen_input_s == small_model.config.filter.frozen_input_s > 0
    assert not any(est.step(row).status & Status.FROZEN_INPUT for row in clipped)


def test_state_round_trip_keeps_the_repeat_count(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)[:300].copy()
    x[150:, 2] = x[149, 2]
    est = small_model.start_estimator(sample_period_s=0.01)
    for row in x[:155]:  # 5 repeats so far: not yet frozen
        est.step(row)
    state = est.get_state()
    first = [est.step(row) for row in x[155:]]
    est.set_state(state)
    again = [est.step(row) for row in x[155:]]
    assert [r.status for r in first] == [r.status for r in again]
    assert any(r.status & Status.FROZEN_INPUT for r in first)
    assert all(np.array_equal(r.mean, s.mean) for r, s in zip(first, again, strict=True))
    bad = dict(state, frozen=np.zeros(3))
    with pytest.raises(PIPValueError, match="frozen-input state"):
        est.set_state(bad)


def test_model_without_training_range_runs_with_the_check_off(small_model,
                                                               small_test_recording):
    old = copy.copy(small_model)
    old.observed_limits_ = None  # as a model file from before the check loads
    x = small_test_recording.select(small_model.observed_names)[:200].copy()
    x[50:, 0] = x[49, 0]
    est = old.start_estimator(sample_period_s=0.01)
    assert est.frozen_input_s == 0.0
    assert not any(est.step(row).status & Status.FROZEN_INPUT for row in x)


def test_model_file_keeps_the_range_and_loads_files_without_it(small_model, tmp_path):
    path = small_model.save(tmp_path / "m.npz")
    loaded = PeriodicInteractionPrimitive.load(path)
    assert np.array_equal(loaded.observed_limits_, small_model.observed_limits_)
    assert loaded.observed_limits_.shape == (2, len(small_model.observed_names))
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    older = {k: v for k, v in arrays.items() if k != "observed_limits"}
    np.savez(tmp_path / "old.npz", **older)
    assert PeriodicInteractionPrimitive.load(tmp_path / "old.npz").observed_limits_ is None
    swapped = dict(arrays, observed_limits=arrays["observed_limits"][::-1].copy())
    np.savez(tmp_path / "bad.npz", **swapped)
    with pytest.raises(PIPFileError, match="lowest value exceeds its highest"):
        PeriodicInteractionPrimitive.load(tmp_path / "bad.npz")
    wrong = dict(arrays, observed_limits=arrays["observed_limits"][:, :-1].copy())
    np.savez(tmp_path / "wrong.npz", **wrong)
    with pytest.raises(PIPFileError, match="observed_limits has shape"):
        PeriodicInteractionPrimitive.load(tmp_path / "wrong.npz")


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf")])
def test_bad_frozen_time_is_refused(small_model, value):
    with pytest.raises(PIPValueError, match="frozen_input_s"):
        FilterConfig(frozen_input_s=value)
    with pytest.raises(PIPValueError, match="frozen_input_s"):
        small_model.start_estimator(sample_period_s=0.01, frozen_input_s=value)
