"""Unit tests of the fault transforms on synthetic sequences, and of fault validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.errors import CosimValueError
from cosim.faults import (
    FAULT_KINDS,
    Bias,
    Delay,
    Drift,
    Dropout,
    Gain,
    Noise,
    Quantize,
    Spikes,
    Stuck,
    build_start_overrides,
    build_transforms,
    default_seed,
)
from cosim.system import parse_system

DT = 0.001


def run(f, x, dt=DT):
    """Apply a transform at steps k = 0..n-1 (t = k * dt) to the sequence x."""
    return np.array([f(k, k * dt, float(v)) for k, v in enumerate(x)])


X = np.arange(10, dtype=float) + 1.0  # 1..10, t = 0 .. 9 ms; window 3 ms <= t < 6 ms
W = {"start_s": 0.003, "end_s": 0.006}


@pytest.mark.parametrize("mode, expected", [
    ("nan", [1, 2, 3, np.nan, np.nan, np.nan, 7, 8, 9, 10]),
    ("zero", [1, 2, 3, 0, 0, 0, 7, 8, 9, 10]),
    ("hold", [1, 2, 3, 3, 3, 3, 7, 8, 9, 10]),
])
def test_dropout_modes(mode, expected):
    np.testing.assert_array_equal(run(Dropout(mode, **W), X), expected)


def test_dropout_hold_from_first_call_holds_first_value():
    np.testing.assert_array_equal(run(Dropout("hold"), X), [1.0] * 10)


def test_stuck_default_last_good_value_and_explicit_value():
    np.testing.assert_array_equal(run(Stuck(**W), X), [1, 2, 3, 3, 3, 3, 7, 8, 9, 10])
    np.testing.assert_array_equal(run(Stuck(-5.0, **W), X), [1, 2, 3, -5, -5, -5, 7, 8, 9, 10])


def test_bias_gain_quantize():
    np.testing.assert_array_equal(run(Bias(0.5, **W), X), [1, 2, 3, 4.5, 5.5, 6.5, 7, 8, 9, 10])
    np.testing.assert_array_equal(run(Gain(-2.0, **W), X), [1, 2, 3, -8, -10, -12, 7, 8, 9, 10])
    np.testing.assert_array_equal(run(Quantize(4.0), X), [0, 0, 4, 4, 4, 8, 8, 8, 8, 8])
    assert math.isnan(Quantize(1.0)(0, 0.0, math.nan))


def test_drift_grows_from_start():
    y = run(Drift(100.0, **W), np.zeros(10))
    np.testing.assert_allclose(y, [0, 0, 0, 0, 0.1, 0.2, 0, 0, 0, 0], atol=1e-12)


def test_open_ended_window():
    y = run(Bias(1.0, start_s=0.008), X)
    np.testing.assert_array_equal(y, [1, 2, 3, 4, 5, 6, 7, 8, 10, 11])


def test_noise_seeded_reset_and_statistics():
    x = np.zeros(20000)
    f = Noise(2.0, seed=7)
    y1 = run(f, x)
    f.reset()
    y2 = run(f, x)
    np.testing.assert_array_equal(y1, y2)
    expected = 2.0 * np.random.default_rng(7).standard_normal(20000)
    np.testing.assert_allclose(y1, expected, rtol=0, atol=1e-12)
    assert abs(y1.std() - 2.0) < 0.05  # 20000 draws: SE of the SD ~ 0.01
    assert not np.array_equal(y1, run(Noise(2.0, seed=8), x))
    # outside the window no draw is made and the value passes through
    np.testing.assert_array_equal(run(Noise(1.0, seed=1, start_s=1.0), X), X)


def test_spikes_rate_amplitude_and_seed():
    n = 200000
    f = Spikes(amplitude=3.0, rate_hz=50.0, seed=3)
    y = run(f, np.zeros(n))
    spikes = y[y != 0]
    assert set(np.unique(spikes)) == {-3.0, 3.0}
    # 200 s at 50 Hz: 10000 expected (first call has dt = 0), Poisson SD 100; 5 SD tolerance
    assert abs(spikes.size - 50.0 * (n - 1) * DT) < 500
    f.reset()
    np.testing.assert_array_equal(run(f, np.zeros(n)), y)
    assert np.all(run(Spikes(3.0, 0.0, seed=3), X) == X)


def test_delay_ring_buffer():
    d = Delay(2, **W)
    np.testing.assert_array_equal(run(d, X), [1, 2, 3, 2, 3, 4, 7, 8, 9, 10])
    np.testing.assert_array_equal(run(Delay(3), X), [1, 1, 1, 1, 2, 3, 4, 5, 6, 7])
    np.testing.assert_array_equal(run(Delay(0), X), X)


def test_delay_with_coarse_calls():
    # a target with step multiple 2 calls at even k only: delay 3 steps -> value at k-4 (the
    # newest call at or before k - 3)
    d = Delay(3)
    ks = range(0, 12, 2)
    y = [d(k, k * DT, float(k)) for k in ks]
    assert y == [0, 0, 0, 2, 4, 6]


def _sys(faults: str, extra_comp: str = ""):
    text = f"""
[simulation]
step_size_s = 0.001
stop_time_s = 0.01
[components.src]
fmu = "/nonexistent/S.fmu"
[components.dly]
fmu = "/nonexistent/D.fmu"
{extra_comp}
[[connections]]
from = "src.y"
to = "dly.u"
{faults}
"""
    import tomllib

    return parse_system(tomllib.loads(text))


def test_build_transforms_keys_and_default_seed():
    s = _sys('[[faults]]\nsignal = "src.y"\nkind = "noise"\nsd = 1.0\n'
             '[[faults]]\nsignal = "src.y->dly.u"\nkind = "bias"\noffset = 2.0\n'
             '[[faults]]\nsignal = "src.y"\nkind = "delay"\ndelay_s = 0.003\n')
    tr = build_transforms(s.faults, s)
    assert sorted(tr) == ["src.y", "src.y->dly.u"]
    assert [type(f).__name__ for f in tr["src.y"]] == ["Noise", "Delay"]
    assert tr["src.y"][0].seed == default_seed(0, s.faults[0])
    assert tr["src.y"][1].delay_steps == 3
    again = build_transforms(s.faults, s)
    assert again["src.y"][0].seed == tr["src.y"][0].seed


def test_unknown_kind_lists_valid_kinds():
    s = _sys('[[faults]]\nsignal = "src.y"\nkind = "melt"\n')
    with pytest.raises(CosimValueError, match=r"unknown fault kind 'melt'.*dropout.*can_loss"):
        build_transforms(s.faults, s)
    assert "quantize" in FAULT_KINDS


def test_unknown_signal_lists_valid_signals():
    s = _sys('[[faults]]\nsignal = "src.z"\nkind = "bias"\noffset = 1.0\n')
    with pytest.raises(CosimValueError, match=r"unknown signal 'src.z'.*'src.y'.*src.y->dly.u"):
        build_transforms(s.faults, s)


@pytest.mark.parametrize("fault, match", [
    ('kind = "bias"', r"setting 'offset' is missing"),
    ('kind = "noise"\nsd = -1.0', r"setting 'sd': expected >= 0, got -1.0"),
    ('kind = "noise"\nsd = "big"', r"setting 'sd': expected a finite number, got 'big'"),
    ('kind = "noise"\nsd = 1.0\nseed = -3', r"setting 'seed': expected an integer >= 0"),
    ('kind = "dropout"\nmode = "blank"', r"setting 'mode': expected one of .*got 'blank'"),
    ('kind = "quantize"\nstep = 0.0', r"setting 'step': expected > 0, got 0.0"),
    ('kind = "delay"\ndelay_s = 0.0005', r"whole number of base steps"),
    ('kind = "spikes"\namplitude = 1.0\nrate_hz = -2', r"'rate_hz': expected >= 0"),
    ('kind = "bias"\noffset = 1.0\nsd = 2.0', r"unknown settings \['sd'\]"),
])
def test_invalid_settings(fault, match):
    s = _sys(f'[[faults]]\nsignal = "src.y"\n{fault}\n')
    with pytest.raises(CosimValueError, match=match):
        build_transforms(s.faults, s)


def test_can_faults_become_start_overrides():
    s = _sys('[[faults]]\nsignal = "dly"\nkind = "can_latency"\nlatency_s = 0.01\n'
             '[[faults]]\nsignal = "dly"\nkind = "can_loss"\nprobability = 0.2\nburst_s = 0.05\n'
             '[[faults]]\nsignal = "dly"\nkind = "can_jitter"\njitter_s = 0.001\n')
    assert build_transforms(s.faults, s) == {}
    assert build_start_overrides(s.faults, s) == {"dly": {
        "can_latency_s": 0.01, "can_loss_probability": 0.2, "can_burst_s": 0.05,
        "can_jitter_s": 0.001}}


@pytest.mark.parametrize("fault, match", [
    ('signal = "nope"\nkind = "can_latency"\nlatency_s = 0.01', r"components are \['src', 'dly'"),
    ('signal = "dly"\nkind = "can_loss"\nprobability = 1.5',
     r"'probability': expected >= 0 and < 1, got 1.5"),
    ('signal = "dly"\nkind = "can_loss"', r"'probability'.*and/or 'burst_s'.*got neither"),
    ('signal = "dly"\nkind = "can_latency"\nlatency_s = 0.01\nstart_s = 2.0', r"whole run"),
])
def test_invalid_can_faults(fault, match):
    s = _sys(f'[[faults]]\n{fault}\n')
    with pytest.raises(CosimValueError, match=match):
        build_transforms(s.faults, s)
