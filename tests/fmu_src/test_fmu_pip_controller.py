"""PipController.fmu through fmpy: outputs, command safety, FMU state, failures."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from fmu_harness import FmuInstance, assert_refused, run_controller
from fmu_synthetic_gait import synthetic_recording

from fmu_src.runtime import (
    STATUS_CMD_CLIPPED,
    STATUS_CMD_RATE_LIMITED,
    STATUS_INPUT_MISSING,
)

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def walk():
    """3 s of an unseen synthetic walker at 1 kHz: (observed (n, 8), latent (n, 6))."""
    rec = synthetic_recording(seed=77, duration_s=3.0, sample_period_s=0.001)
    return rec.data[:, :8], rec.data[:, 8:]


def _col(names, out, name):
    return out[:, names.index(name)]


def test_variables_follow_the_model(built_fmus):
    inst = FmuInstance(built_fmus.fmus["PipController"])
    pip = built_fmus.pip
    assert inst.names("input") == list(pip.observed_names)
    outs = inst.names("output")
    assert outs[:2] == ["ankle_angle_cmd_deg", "phase_pct"]
    for name in pip.latent_names:
        assert f"{name}_est" in outs and f"{name}_sd" in outs
    assert outs[-1] == "status"
    assert inst.md.coSimulation.canGetAndSetFMUstate is True
    assert math.isnan(float(inst.vars["heel_pressure_mbar"].start))  # unconnected = missing
    assert float(inst.vars["forgetting_tau_s"].start) == pip.config.filter.forgetting_tau_s


def test_tracks_the_latent_ankle_angle_and_command_is_within_limits(built_fmus, walk):
    observed, latent = walk
    names, out = run_controller(built_fmus.fmus["PipController"], observed,
                                start={"lookahead_s": 0.0})
    est = _col(names, out, "ankle_angle_deg_est")
    truth = latent[:, 0]
    # outputs of row k belong to t = (k+1) dt; skip the first second (phase acquisition)
    mae = np.mean(np.abs(est[1000:-1] - truth[1001:]))
    assert mae < 2.0, f"ankle-angle MAE {mae:.2f} deg (tolerance 2 deg)"
    cmd = _col(names, out, "ankle_angle_cmd_deg")
    assert np.all(np.isfinite(cmd)) and np.all(np.abs(cmd) <= 30.0)
    sd = _col(names, out, "ankle_angle_deg_sd")
    assert np.all(sd > 0)
    phase = _col(names, out, "phase_pct")
    assert np.all((phase >= 0) & (phase < 100))


def test_nan_and_inf_inputs_are_missing_and_command_stays_safe(built_fmus, walk):
    observed = walk[0].copy()
    observed[500:800, 4:] = np.nan
    observed[900:950, :] = np.inf
    observed[1200:1300, :] = -np.inf
    names, out = run_controller(built_fmus.fmus["PipController"], observed)
    cmd = _col(names, out, "ankle_angle_cmd_deg")
    status = _col(names, out, "status").astype(np.int64)
    assert np.all(np.isfinite(cmd)) and np.all(np.abs(cmd) <= 30.0)
    assert np.all(status[500:800] & STATUS_INPUT_MISSING)
    assert np.all(status[900:950] & STATUS_INPUT_MISSING)
    assert not np.any(status[2000:] & STATUS_INPUT_MISSING)


def test_clipping_and_rate_limit(built_fmus, walk):
    observed = walk[0]
    start = {"cmd_min_deg": -2.0, "cmd_max_deg": 3.0, "cmd_max_rate_dps": 50.0}
    names, out = run_controller(built_fmus.fmus["PipController"], observed, start=start)
    cmd = _col(names, out, "ankle_angle_cmd_deg")
    status = _col(names, out, "status").astype(np.int64)
    assert cmd.min() >= -2.0 and cmd.max() <= 3.0
    assert np.max(np.abs(np.diff(cmd))) <= 50.0 * 0.001 + 1e-12
    assert np.any(status & STATUS_CMD_CLIPPED)
    assert np.any(status & STATUS_CMD_RATE_LIMITED)


@pytest.mark.parametrize("smoothing_s", [0.0, 0.02])
def test_fmu_state_restores_numpy_filter_state(built_fmus, walk, smoothing_s):
    observed = walk[0]
    inst = FmuInstance(built_fmus.fmus["PipController"])
    inst.instantiate()
    inst.initialize({"lookahead_s": 0.03, "cmd_smoothing_s": smoothing_s})
    fmu = inst.fmu
    in_vr = [inst.vr(n) for n in inst.names("input")]
    out_vr = [inst.vr(n) for n in inst.names("output") if inst.vars[n].type == "Real"]

    def run(k0, k1):
        rows = []
        for k in range(k0, k1):
            fmu.setReal(in_vr, list(observed[k]))
            fmu.doStep(k * 0.001, 0.001)
            rows.append(fmu.getReal(out_vr))
        return np.array(rows)

    run(0, 1200)
    state = fmu.getFMUstate()
    first = run(1200, 1700)
    fmu.setFMUstate(state)
    again = run(1200, 1700)
    fmu.setFMUstate(state)  # a state can be restored more than once
    third = run(1200, 1700)
    fmu.freeFMUstate(state)
    inst.close()
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, third)


@pytest.mark.parametrize(
    ("name", "value", "expected"),
    [
        ("lookahead_s", -0.01, "lookahead_s must be finite and in [0, 1] s, got -0.01"),
        ("lookahead_s", 5.0, "lookahead_s must be finite and in [0, 1] s, got 5.0"),
        ("cmd_min_deg", 40.0, "cmd_min_deg must be < cmd_max_deg=30.0 deg, got 40.0"),
        ("cmd_min_deg", -1e6, "cmd_min_deg must be finite and in [-90, 90] deg, got -1000000.0"),
        ("cmd_max_deg", math.nan, "cmd_max_deg must be finite and in [-90, 90] deg, got nan"),
        ("cmd_max_deg", 1e300, "cmd_max_deg must be finite and in [-90, 90] deg, got 1e+300"),
        ("cmd_max_rate_dps", 0.0,
         "cmd_max_rate_dps must be finite, > 0 and <= 10000 deg/s, got 0.0"),
        ("cmd_max_rate_dps", 1e9,
         "cmd_max_rate_dps must be finite, > 0 and <= 10000 deg/s, got 1000000000.0"),
        ("noise_scale", math.nan, "noise_scale must be finite and in [0.001, 1000], got nan"),
        ("noise_scale", 1e-9, "noise_scale must be finite and in [0.001, 1000], got 1e-09"),
        ("sample_period_s", 1e-300,
         "sample_period_s must be finite and in [1e-05, 0.05] s, got 1e-300"),
        ("sample_period_s", 1e-8,
         "sample_period_s must be finite and in [1e-05, 0.05] s, got 1e-08"),
        ("gate_sigma", -1.0,
         "gate_sigma must be finite and in [0, 1000] (0 = no gating), got -1.0"),
        ("fallback_sd_deg", math.inf,
         "fallback_sd_deg must be finite and in [0, 180] deg (0 = no fallback), got inf"),
        ("cmd_smoothing_s", -0.1,
         "cmd_smoothing_s must be finite and in [0, 1] s (0 = off), got -0.1"),
        ("forgetting_tau_s", -1.0,
         "forgetting_tau_s must be finite and in [0, 1e+06] s (0 = no forgetting), got -1.0"),
        ("frozen_input_s", -0.1,
         "frozen_input_s must be finite and in [0, 10] s (0 = off), got -0.1"),
        ("frozen_input_s", 1e300,
         "frozen_input_s must be finite and in [0, 10] s (0 = off), got 1e+300"),
        ("delayed_input_s", 0.2,
         "delayed_input_s must be finite and in [0, 0.15] s (0 = off), got 0.2"),
    ],
)
def test_invalid_parameter_fails_initialization_with_message(built_fmus, name, value,
                                                             expected):
    inst = FmuInstance(built_fmus.fmus["PipController"])
    inst.instantiate()
    inst.initialize({name: value})
    assert_refused(inst, f"PipController: parameter {expected}")


@pytest.mark.parametrize("damage", ["corrupt", "missing"])
def test_bad_model_resource_fails_instantiation_with_message(built_fmus, tmp_path, damage):
    inst = FmuInstance(built_fmus.fmus["PipController"], unzip_dir=tmp_path / "x")
    resource = tmp_path / "x" / "resources" / "pip_controller_model.npz"
    if damage == "corrupt":
        resource.write_bytes(b"PK\x03\x04 this is not a model file")
        expected = "model resource pip_controller_model.npz is not a valid PIP model file"
    else:
        resource.unlink()
        expected = "model resource missing"
    with pytest.raises(Exception, match="Failed to instantiate"):
        inst.instantiate()
    text = "\n".join(m for _, m in inst.messages)
    assert f"PipController: {expected}" in text, text
    shutil.rmtree(tmp_path / "x", ignore_errors=True)


def test_two_instances_are_independent(built_fmus, walk):
    observed = walk[0][:600]
    _, a = run_controller(built_fmus.fmus["PipController"], observed)
    _, b = run_controller(built_fmus.fmus["PipController"], observed)
    np.testing.assert_array_equal(a, b)


def test_command_smoothing_removes_the_update_steps_without_lag(built_fmus, walk):
    observed, latent = walk
    fmu = built_fmus.fmus["PipController"]
    commands = {}
    for tau in (0.0, 0.02):
        names, out = run_controller(fmu, observed, start={"lookahead_s": 0.02,
                                                          "cmd_smoothing_s": tau})
        commands[tau] = _col(names, out, "ankle_angle_cmd_deg")[1000:]
    # Steps of the command show as its second difference (the walk itself is smooth at 1 kHz).
    rough = {tau: float(np.sqrt(np.mean(np.diff(c, 2) ** 2))) for tau, c in commands.items()}
    print("RMS second difference of the command (deg):", rough)
    assert rough[0.02] < 0.5 * rough[0.0], rough
    # The low-pass delay is compensated by the longer prediction: the smoothed command stays
    # as close to the natural ankle 20 ms ahead as the raw one.
    ahead = latent[1000 + 20 :, 0]
    err = {tau: float(np.sqrt(np.mean((c[: ahead.size] - ahead) ** 2)))
           for tau, c in commands.items()}
    print("command RMSE vs the ankle 20 ms ahead (deg):", err)
    # (An uncompensated 20 ms lag would add about 0.9 deg here: the raw command against the
    # ankle 40 ms ahead.)
    assert err[0.02] < err[0.0] + 0.1, err


def test_forgetting_time_constant_sets_the_posterior_memory(built_fmus, walk):
    observed = walk[0]
    sd = {}
    for tau in (0.05, 3.0):
        names, out = run_controller(built_fmus.fmus["PipController"], observed,
                                    start={"forgetting_tau_s": tau})
        sd[tau] = float(np.mean(_col(names, out, "ankle_angle_deg_sd")[1000:]))
    # A longer memory accumulates more evidence: a narrower posterior.
    assert sd[3.0] < 0.9 * sd[0.05], sd


def test_frozen_inputs_are_judged_per_communication_step(built_fmus, walk):
    """A stuck sensor is caught after frozen_input_s at a 1 ms step; at a 0.2 s step every
    input repeats over 200 estimator samples, and a live sensor must still not look stuck."""
    observed, _ = walk
    stuck = observed.copy()
    stuck[1500:, 0] = stuck[1499, 0]
    names, out = run_controller(built_fmus.fmus["PipController"], stuck, outputs=["status"])
    frozen = (out[:, 0].astype(int) & 64) > 0
    assert not frozen[:1599].any() and frozen[1599:].all()  # 100 repeats = 0.1 s
    names, out = run_controller(built_fmus.fmus["PipController"], observed[::200], step_s=0.2,
                                outputs=["status"])
    assert not ((out[:, 0].astype(int) & 64) > 0).any()


def test_a_sensor_that_starts_to_lag_is_flagged(built_fmus):
    """A toe sensor 100 ms late from 10 s raises DELAYED_INPUT (128), never before; inputs
    held over a 20 ms communication step lag together, which is not a fault."""
    rec = synthetic_recording(seed=78, duration_s=20.0, sample_period_s=0.001)
    observed = rec.data[:, :8]
    late = observed.copy()
    late[10000:, 7] = observed[9900:-100, 7]
    fmu = built_fmus.fmus["PipController"]
    _, out = run_controller(fmu, late, start={"delayed_input_s": 0.03}, outputs=["status"])
    delayed = (out[:, 0].astype(int) & 128) > 0
    assert not delayed[:10000].any() and delayed[10000:].mean() > 0.3, delayed[10000:].mean()
    _, out = run_controller(fmu, observed[::20], step_s=0.02,
                            start={"delayed_input_s": 0.03}, outputs=["status"])
    assert not ((out[:, 0].astype(int) & 128) > 0).any()
