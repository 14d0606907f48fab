"""A channel that starts to lag the others is treated as missing (pip_model.delayed_inputs)."""

import numpy as np
import pytest

from pip_model import delayed_inputs
from pip_model.config import FilterConfig
from pip_model.delayed_inputs import CHECK_PERIOD_S, LAGS_S, DelayCheck
from pip_model.errors import PIPValueError
from pip_model.online import Status

RATE_PCT_PER_S = 90.0  # a 1.11 s stride
N_GRID = 200


def _curves(phase_pct: np.ndarray) -> np.ndarray:
    """Four smooth periodic channels of different shapes, shape (n, 4)."""
    th = 2 * np.pi * np.asarray(phase_pct)[..., None] / 100.0
    return np.concatenate([np.sin(th + k) + 0.3 * np.cos(2 * th + 2 * k) for k in range(4)],
                          axis=-1)


def _run(check: DelayCheck, lags_s: np.ndarray, seconds: float, t0: float = 0.0):
    """Feed channels that follow the table, each late by its lag; flags per call."""
    dt = CHECK_PERIOD_S
    flags = []
    for k in range(round(seconds / dt)):
        t = t0 + k * dt
        phase = (RATE_PCT_PER_S * t) % 100.0
        x = np.array([_curves(RATE_PCT_PER_S * (t - lag))[c] for c, lag in enumerate(lags_s)])
        check.mark(x, phase, RATE_PCT_PER_S)
        flags.append(check.flagged.copy())
    return np.array(flags)


@pytest.fixture()
def check():
    grid = np.arange(N_GRID) * 100.0 / N_GRID
    return DelayCheck(_curves(grid), threshold_s=0.04, call_period_s=CHECK_PERIOD_S)


def test_a_channel_that_starts_to_lag_is_flagged_and_cleared_when_it_recovers(check):
    on_time = np.zeros(4)
    assert not _run(check, on_time, 20.0).any()  # in time: never flagged
    late = np.array([0.0, 0.0, 0.08, 0.0])
    flags = _run(check, late, 10.0, t0=20.0)
    assert not flags[:, [0, 1, 3]].any()  # only the late one
    first = np.flatnonzero(flags[:, 2])[0] * CHECK_PERIOD_S
    assert 0.3 < first < 5.0, first  # held for HOLD_S, seen within a few strides
    assert flags[-1, 2]
    x = _curves(np.array([RATE_PCT_PER_S * 30.0]))[0]
    check.mark(x, (RATE_PCT_PER_S * 30.0) % 100.0, RATE_PCT_PER_S)
    assert np.isnan(check.out[2]) and np.array_equal(check.out[[0, 1, 3]], x[[0, 1, 3]])
    flags = _run(check, on_time, 10.0, t0=30.0)
    assert not flags[-1].any()  # back in time: cleared


def test_a_common_lag_is_the_phase_not_a_channel(check):
    """Every channel late together is a phase offset (a delayed phase anchor), not a fault."""
    _run(check, np.zeros(4), 20.0)
    assert not _run(check, np.full(4, 0.08), 10.0, t0=20.0).any()


def test_a_persons_own_timing_is_not_a_fault(check):
    """A channel late from the start (a person's own timing) sets its baseline."""
    assert not _run(check, np.array([0.0, 0.1, 0.0, 0.0]), 30.0).any()


def test_a_bound_sees_a_channel_late_from_the_start():
    """A channel late from the start sets its own baseline: only a bound on its relative lag
    sees it, and clears it once the channel is back in time."""
    grid = np.arange(N_GRID) * 100.0 / N_GRID
    late = np.array([0.0, 0.1, 0.0, 0.0])
    for bound, expected in ((0.07, True), (0.12, False)):
        check = DelayCheck(_curves(grid), threshold_s=0.04, call_period_s=CHECK_PERIOD_S,
                           bounds_s=np.array([np.inf, bound, np.inf, np.inf]))
        flags = _run(check, late, 20.0)
        assert flags[-1, 1] == expected and not flags[:, [0, 2, 3]].any()
        if expected:
            assert not _run(check, np.zeros(4), 10.0, t0=20.0)[-1].any()
    with pytest.raises(ValueError, match="bounds_s: expected 4 values > 0"):
        DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S, bounds_s=np.array([0.1, 0.0, 1, 1]))


def _run_lagged(check: DelayCheck, lag_of_phase, rate: float, seconds: float) -> np.ndarray:
    """Feed channels that follow the table, each late by ``lag_of_phase(phase_pct)`` (s, shape
    (4,)), at ``rate``; each channel's lag of least error (s, NaN before warm-up) per call."""
    lags = []
    for k in range(round(seconds / CHECK_PERIOD_S)):
        phase = (rate * k * CHECK_PERIOD_S) % 100.0
        lag_s = lag_of_phase(phase)
        x = np.array([_curves(np.array([phase - rate * lag_s[c]]))[0, c] for c in range(4)])
        check.mark(x, phase, rate)
        lags.append(check.state[:, LAGS_S.size + 4].copy())
    return np.array(lags)


def test_the_lag_does_not_swing_with_the_part_of_the_stride_walked_last(monkeypatch):
    """A channel late in one half of its cycle and early in the other (a person whose timing
    differs from the population's in shape, not by one lag): its best lag is the compromise
    over the whole cycle, whichever part was walked last. With one error over the whole cycle
    it swung within each stride (a 2 s stride, and a 3 s time constant that weighs the last
    stride most)."""
    grid = np.arange(N_GRID) * 100.0 / N_GRID
    rate = 50.0

    def lag_of_phase(phase):
        return np.array([0.0, 0.0, 0.1 if phase < 50.0 else -0.1, 0.0])

    def swing(check):
        lags = _run_lagged(check, lag_of_phase, rate, 40.0)[-500:, 2]  # the last 20 s
        return float(np.ptp(lags))

    assert swing(DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S)) <= 0.011
    monkeypatch.setattr(delayed_inputs, "PHASE_BINS", 1)
    assert swing(DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S)) >= 0.035


def test_a_timing_that_settles_after_the_warm_up_is_not_a_fault(monkeypatch):
    """A channel early for the first seconds (a person settling into a walk), then on time: its
    baseline is the plain mean of the lags of its first seconds, which follows the settling;
    an exponential average started at the first lag held it there and flagged the change."""
    grid = np.arange(N_GRID) * 100.0 / N_GRID

    def flags():
        check = DelayCheck(_curves(grid), threshold_s=0.04, call_period_s=CHECK_PERIOD_S)
        early = _run(check, np.array([0.0, -0.06, 0.0, 0.0]), 7.0)
        return np.vstack([early, _run(check, np.zeros(4), 30.0, t0=7.0)])

    assert not flags().any()
    monkeypatch.setattr(delayed_inputs, "BASELINE_START_S", CHECK_PERIOD_S)
    assert flags()[:, 1].any() and not flags()[:, [0, 2, 3]].any()


def test_the_bound_grows_with_the_stride_below_the_reference_cadence():
    """A person's timing differences are fractions of the cycle: a relative lag of 100 ms is
    beyond a 70 ms bound on a 1.1 s stride, within it on a 2.2 s stride (the bound 140 ms)
    when the model's mean cadence is the shorter stride; without a reference it is beyond
    on both."""
    grid = np.arange(N_GRID) * 100.0 / N_GRID
    bounds = np.array([np.inf, 0.07, np.inf, np.inf])

    def flagged(rate, reference):
        check = DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S, bounds_s=bounds,
                           reference_rate_pct_per_s=reference)
        _run_lagged(check, lambda phase: np.array([0.0, 0.1, 0.0, 0.0]), rate, 20.0)
        return bool(check.flagged[1])

    assert flagged(90.0, 90.0) and flagged(45.0, 0.0)
    assert not flagged(45.0, 90.0)
    with pytest.raises(ValueError, match="reference_rate_pct_per_s"):
        DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S, reference_rate_pct_per_s=-1.0)


def test_a_lag_the_data_cannot_tell_is_no_fault():
    """A channel buried in noise (sd twice its range) fits every lag about as badly: its best
    lag wanders by more than the threshold, but no lag fits clearly better than its baseline,
    so it is never flagged. Without the evidence ratio (1.0) it was, 12 % of the time."""
    grid = np.arange(N_GRID) * 100.0 / N_GRID

    def flagged_share(ratio):
        check = DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S, evidence_ratio=ratio)
        rng = np.random.default_rng(1)
        flags = []
        for k in range(round(60.0 / CHECK_PERIOD_S)):
            phase = (RATE_PCT_PER_S * k * CHECK_PERIOD_S) % 100.0
            x = _curves(np.array([phase]))[0]
            x[3] += 2.0 * rng.standard_normal()
            check.mark(x, phase, RATE_PCT_PER_S)
            flags.append(check.flagged.copy())
        flags = np.array(flags)
        assert not flags[:, :3].any()
        return float(flags[:, 3].mean())

    assert flagged_share(delayed_inputs.EVIDENCE_RATIO) == 0.0
    assert flagged_share(1.0) > 0.05
    with pytest.raises(ValueError, match="evidence_ratio"):
        DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S, evidence_ratio=0.9)


def test_beyond_the_slowest_trained_stride_the_threshold_grows():
    """A channel 60 ms late from 20 s on, on a 2.2 s stride: flagged at the 40 ms threshold;
    with the slowest trained stride at 1.1 s the threshold is 80 ms there, and it is not."""
    grid = np.arange(N_GRID) * 100.0 / N_GRID
    rate = 45.0

    def flagged(slowest):
        check = DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S,
                           slowest_rate_pct_per_s=slowest)
        for k in range(round(30.0 / CHECK_PERIOD_S)):
            t = k * CHECK_PERIOD_S
            lag = np.array([0.0, 0.06 if t >= 20.0 else 0.0, 0.0, 0.0])
            x = np.array([_curves(np.array([rate * (t - lag[c])]))[0, c] for c in range(4)])
            check.mark(x, (rate * t) % 100.0, rate)
        return bool(check.flagged[1])

    assert flagged(0.0) and flagged(40.0)  # no reference, or one slower than the walk
    assert not flagged(90.0)
    with pytest.raises(ValueError, match="slowest_rate_pct_per_s"):
        DelayCheck(_curves(grid), 0.04, CHECK_PERIOD_S, slowest_rate_pct_per_s=float("nan"))


def test_missing_values_neither_flag_nor_break_the_check(check):
    grid = np.arange(N_GRID) * 100.0 / N_GRID
    _run(check, np.zeros(4), 20.0)
    x = _curves(grid[:1])[0]
    x[1] = np.nan
    for _ in range(200):
        assert not check.mark(x, 0.0, RATE_PCT_PER_S)
    assert np.isnan(check.out[1])
    # too few channels left to tell a channel's lag from the phase's: nothing is flagged
    x[[0, 2]] = np.nan
    for _ in range(200):
        assert not check.mark(x, 50.0, RATE_PCT_PER_S)


def _delayed(x: np.ndarray, channel: int, k0: int, samples: int) -> np.ndarray:
    out = x.copy()
    out[k0:, channel] = x[k0 - samples:-samples, channel]
    return out


def test_estimator_drops_a_channel_that_starts_to_lag(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)
    j = small_model.observed_names.index("obs1")
    late = _delayed(x, j, 1500, 10)  # 100 ms late from 15 s on
    est = small_model.start_estimator(sample_period_s=0.01, delayed_input_s=0.04)
    flagged = np.array([bool(est.step(row).status & Status.DELAYED_INPUT) for row in late])
    assert not flagged[:1500].any()
    assert flagged[1500:].mean() > 0.5, flagged[1500:].mean()
    assert list(np.flatnonzero(est._delay.flagged)) == [j]
    # never on the live signals, and never with the check off
    for row, delayed_s in ((x, 0.04), (late, 0.0)):
        est = small_model.start_estimator(sample_period_s=0.01, delayed_input_s=delayed_s)
        assert not any(est.step(r).status & Status.DELAYED_INPUT for r in row)


def test_a_flagged_channel_is_dropped_exactly_like_a_missing_one(small_model,
                                                                 small_test_recording):
    x = small_test_recording.select(small_model.observed_names)
    j = small_model.observed_names.index("obs1")
    late = _delayed(x, j, 1500, 10)
    est = small_model.start_estimator(sample_period_s=0.01, delayed_input_s=0.04)
    res = [est.step(row) for row in late]
    flagged = np.array([bool(r.status & Status.DELAYED_INPUT) for r in res])
    k1 = int(np.flatnonzero(flagged)[0])
    assert flagged[k1:].all()
    # the same run with the channel missing from the flag on, and the check's state carried
    ref = small_model.start_estimator(sample_period_s=0.01, delayed_input_s=0.04)
    for row in late[:k1]:
        ref.step(row)
    state = ref.get_state()
    off = small_model.start_estimator(sample_period_s=0.01, delayed_input_s=0.0)
    off.set_state({k: v for k, v in state.items() if k != "delayed"})
    missing = late[k1:].copy()
    missing[:, j] = np.nan
    for r, row in zip(res[k1:], missing, strict=True):
        s = off.step(row)
        assert np.array_equal(r.mean, s.mean) and r.phase_pct == s.phase_pct


def test_state_round_trip_carries_the_check(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)
    late = _delayed(x, small_model.observed_names.index("obs1"), 1500, 10)
    a = small_model.start_estimator(sample_period_s=0.01, delayed_input_s=0.04)
    for row in late[:1800]:
        a.step(row)
    b = small_model.start_estimator(sample_period_s=0.01, delayed_input_s=0.04)
    b.set_state(a.get_state())
    for row in late[1800:2100]:
        ra, rb = a.step(row), b.step(row)
        assert ra.status == rb.status and np.array_equal(ra.mean, rb.mean)
    bad = a.get_state()
    bad["delayed"] = bad["delayed"][:, :3]
    with pytest.raises(PIPValueError, match="delayed-input state"):
        b.set_state(bad)
    # A state from before the check kept an error per part of the cycle: the check restarts.
    old = a.get_state()
    assert a._delay.flagged.any()
    old["delayed"] = old["delayed"][:, : LAGS_S.size + 5]
    b.set_state(old)
    assert not b._delay.flagged.any() and not b._delay.state[:, : LAGS_S.size].any()
    assert np.array_equal(b.mean, a.mean)


@pytest.mark.parametrize("value", [-0.01, 0.2, float("nan"), float("inf")])
def test_bad_threshold_is_rejected(small_model, value):
    with pytest.raises(PIPValueError, match="delayed_input_s"):
        FilterConfig(delayed_input_s=value)
    with pytest.raises(PIPValueError, match="delayed_input_s"):
        small_model.start_estimator(sample_period_s=0.01, delayed_input_s=value)


@pytest.mark.parametrize("phase, rate", [(np.nan, 90.0), (50.0, np.inf), (1e12, 90.0),
                                         (-1e-300, 90.0), (99.99999999999999, 1e6)])
def test_any_phase_and_rate_stay_inside_the_table(check, phase, rate):
    """Compiled code does not check bounds: odd phases must neither read outside the table
    nor change the flags' meaning (non-finite ones leave the statistics alone)."""
    _run(check, np.zeros(4), 20.0)
    _run(check, np.array([0.0, 0.0, 0.08, 0.0]), 10.0, t0=20.0)
    assert list(np.flatnonzero(check.flagged)) == [2]
    before = check.state.copy()
    x = np.zeros(4)
    flagged = check.mark(x, phase, rate)
    assert flagged == bool(check.flagged.any())
    assert np.array_equal(np.isnan(check.out), check.flagged)
    if not (np.isfinite(phase) and np.isfinite(rate)):
        assert np.array_equal(check.state, before, equal_nan=True)
    else:
        assert np.isfinite(check.state[:, :-5]).all()


def test_the_delay_check_benchmark_runs_small_and_scores_every_part(tmp_path,
                                                                   small_walker_model_path):
    """``benchmarks/measure_delay_check.py`` with one subject per part: fault-free walks at the
    demo's and at slow speeds, and every channel delayed, each with the check off and on."""
    import json
    import runpy
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    model_path = small_walker_model_path
    out = tmp_path / "dc.json"
    bench = runpy.run_path(str(root / "benchmarks" / "measure_delay_check.py"), run_name="bench")
    bench["main"](["--model", str(model_path), "--thresholds", "0", "0.03", "--bounds", "0.06",
                   "--slow-speeds", "0.5", "--subjects-per-part", "1",
                   "--config", str(root / "configs" / "pip.toml"), "--out", str(out)])
    doc = json.loads(out.read_text())
    assert doc["settings"] == ["0.0/0.06", "0.03/0.06"]
    assert doc["subjects"] == {"fault_free": [2000], "fault_free_slow": [3000], "delayed": [1001]}
    assert doc["fault_free"]["walking_s"] == 120.0
    slow = doc["fault_free_slow"]["0.5"]
    assert slow["0.0/0.06"]["walks_flagged"] == 0 and slow["0.0/0.06"]["walks"] == 1
    for cell in slow.values():
        assert 0.0 < cell["ankle_rmse_deg"] < 30.0 and 0.0 < cell["knee_rmse_deg"] < 30.0
    rows = doc["delayed"]["1001"]
    assert len(rows) == 1 + 8 * 5  # fault-free, then 3 mid-walk and 2 from-start delays each
    toe = rows["toe_pressure_mbar 100 ms"]
    assert toe["0.0/0.06"]["flagged_s"] == 0.0  # the check off never flags
    assert toe["0.03/0.06"]["flagged_s"] > 0.0  # on, it sees a toe 100 ms late


def test_a_flagged_channel_has_its_delay_measured(check):
    _run(check, np.zeros(4), 20.0)
    assert np.isnan(check.delay_s(2))  # not flagged: no delay
    _run(check, np.array([0.0, 0.0, 0.08, 0.0]), 10.0, t0=20.0)
    assert list(np.flatnonzero(check.flagged)) == [2]
    assert check.delay_s(2) == pytest.approx(0.08, abs=0.015)  # the change from its baseline
    assert np.isnan(check.delay_s(1))


def test_a_channel_late_from_the_start_has_its_relative_lag_as_its_delay():
    grid = np.arange(N_GRID) * 100.0 / N_GRID
    check = DelayCheck(_curves(grid), threshold_s=0.04, call_period_s=CHECK_PERIOD_S,
                       bounds_s=np.array([np.inf, 0.07, np.inf, np.inf]))
    _run(check, np.array([0.0, 0.1, 0.0, 0.0]), 20.0)
    assert check.flagged[1]
    assert check.delay_s(1) == pytest.approx(0.1, abs=0.015)  # its baseline is the delay


@pytest.fixture(scope="module")
def walker_model():
    from pip_model.config import PIPConfig
    from pip_model.primitive import PeriodicInteractionPrimitive
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subjects

    recs = [simulate_walk(s, SpeedProfile.constant(v), 30.0, 100.0, seed=10 * i + j)
            for i, s in enumerate(draw_subjects(4, 11))
            for j, v in enumerate((0.6, 0.9, 1.3))]
    return PeriodicInteractionPrimitive(PIPConfig.from_toml("configs/pip.toml")).fit(recs)


def test_a_late_heel_sensor_keeps_anchoring_the_phase_with_its_strikes_shifted(walker_model):
    """A heel sensor 100 ms late from 15 s on: flagged, its strikes still anchor the phase,
    each taken as early as the check measures the sensor late; dropped with its samples, the
    phase runs on the lookup alone and follows the walk less closely."""
    from pip_model.phase import phase_difference
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subject

    rec = simulate_walk(draw_subject(5200), SpeedProfile.constant(1.0), 45.0, 100.0, seed=4)
    names = walker_model.observed_names
    x = _delayed(rec.select(names), names.index("heel_pressure_mbar"), 1500, 10)
    errors = {}
    for keep in (True, False):
        est = walker_model.start_estimator(sample_period_s=0.01, use_late_heel_strikes=keep)
        res = [est.step(row) for row in x]
        flagged = np.array([bool(r.status & Status.DELAYED_INPUT) for r in res])
        assert not flagged[:1500].any() and flagged[-1000:].all()
        assert est._delay.delay_s(names.index("heel_pressure_mbar")) == pytest.approx(
            0.1, abs=0.03)
        phase = np.array([r.phase_pct for r in res])
        errors[keep] = float(np.sqrt(np.mean(
            phase_difference(phase[-1000:], rec.phase_pct[-1000:]) ** 2)))
    assert errors[True] < 0.8 * errors[False], errors
