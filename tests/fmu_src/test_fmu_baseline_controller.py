"""BaselineController.fmu: heel-strike-triggered playback of the mean ankle trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_harness import FmuInstance, assert_refused, run_controller

pytestmark = pytest.mark.fmu

DT = 0.001


def _pulses(n_steps: int, starts_s, width_s: float = 0.3, level_mbar: float = 500.0):
    heel = np.zeros((n_steps, 1))
    for s in starts_s:
        heel[int(round(s / DT)): int(round((s + width_s) / DT)), 0] = level_mbar
    return heel


def test_phase_restarts_at_each_heel_strike_and_adapts(built_fmus):
    starts = [0.2, 1.2, 2.2, 3.2]
    heel = _pulses(4000, starts)
    names, out = run_controller(built_fmus.fmus["BaselineController"], heel)
    phase = out[:, names.index("phase_pct")]
    # before the first heel strike: waiting at phase 0
    assert np.all(phase[:199] == 0.0)
    # row k holds t = (k+1) dt; heel strike detected on the input at t = 0.2 s
    k = int(round(0.2 / DT))
    nominal = built_fmus.pip.mean_stride_duration_s
    np.testing.assert_allclose(phase[k], 100.0 * DT / nominal, rtol=1e-9)
    # after two strides the measured duration (1.0 s) is used
    k3 = int(round(2.2 / DT))
    np.testing.assert_allclose(phase[k3 + 500], 100.0 * 0.501 / 1.0, rtol=1e-9)


def test_command_plays_back_the_mean_trajectory_within_limits(built_fmus):
    heel = _pulses(3000, [0.2, 1.2, 2.2])
    names, out = run_controller(built_fmus.fmus["BaselineController"], heel,
                                start={"cmd_max_rate_dps": 1e4})
    cmd = out[:, names.index("ankle_angle_cmd_deg")]
    phase = out[:, names.index("phase_pct")]
    pip = built_fmus.pip
    traj = pip.predict_mean_trajectory(pip.control_names[0], 200)
    grid = np.linspace(0.0, 100.0, 200, endpoint=False)
    expected = np.interp(phase, np.append(grid, 100.0), np.append(traj, traj[0]))
    np.testing.assert_allclose(cmd[300:], expected[300:], atol=1e-9)
    assert np.all(np.abs(cmd) <= 30.0)


def test_limits_and_missing_heel_pressure(built_fmus):
    heel = _pulses(2500, [0.2, 1.2])
    heel[1500:1700] = np.nan
    start = {"cmd_min_deg": -1.0, "cmd_max_deg": 1.0, "cmd_max_rate_dps": 20.0}
    names, out = run_controller(built_fmus.fmus["BaselineController"], heel, start=start)
    cmd = out[:, names.index("ankle_angle_cmd_deg")]
    assert np.all(np.isfinite(cmd)) and cmd.min() >= -1.0 and cmd.max() <= 1.0
    assert np.max(np.abs(np.diff(cmd))) <= 20.0 * DT + 1e-12
    status = out[:, names.index("status")].astype(np.int64)
    assert np.all(status[1500:1700] & (1 << 19))


def test_baseline_state_round_trip(built_fmus):
    heel = _pulses(2000, [0.2, 1.2])
    inst = FmuInstance(built_fmus.fmus["BaselineController"])
    inst.instantiate()
    inst.initialize()
    vr_in = inst.vr("heel_pressure_mbar")
    vr_out = [inst.vr("ankle_angle_cmd_deg"), inst.vr("phase_pct")]

    def run(k0, k1):
        rows = []
        for k in range(k0, k1):
            inst.fmu.setReal([vr_in], [float(heel[k, 0])])
            inst.fmu.doStep(k * DT, DT)
            rows.append(inst.fmu.getReal(vr_out))
        return np.array(rows)

    run(0, 900)
    state = inst.fmu.getFMUstate()
    a = run(900, 1600)
    inst.fmu.setFMUstate(state)
    b = run(900, 1600)
    inst.fmu.freeFMUstate(state)
    inst.close()
    np.testing.assert_array_equal(a, b)
    assert np.ptp(a[:, 1]) > 50.0  # the window spans a heel strike


@pytest.mark.parametrize(
    ("name", "value", "expected"),
    [
        ("stride_duration_s", -1.0, "finite and in [0.2, 10] s, got -1.0"),
        ("stride_duration_s", 1e6, "finite and in [0.2, 10] s, got 1000000.0"),
        ("min_stride_s", 0.0, "finite and in (0, 10] s, got 0.0"),
        ("min_stride_s", 100.0, "finite and in (0, 10] s, got 100.0"),
        ("heel_strike_threshold_mbar", 1e300,
         "finite and in [-100000, 100000] mbar, got 1e+300"),
        ("heel_strike_hysteresis_mbar", math.inf, "finite and in [0, 100000] mbar, got inf"),
        ("cmd_max_deg", math.nan, "finite and in [-90, 90] deg, got nan"),
    ],
)
def test_invalid_parameter_is_named(built_fmus, name, value, expected):
    inst = FmuInstance(built_fmus.fmus["BaselineController"])
    inst.instantiate()
    inst.initialize({name: value})
    assert_refused(inst, f"BaselineController: parameter {name} must be {expected}")
