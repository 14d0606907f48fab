"""AnkleActuator.fmu: the plant behind its CAN link, identical to plant_models.actuator."""

from __future__ import annotations

import numpy as np
import pytest
from fmu_harness import FmuInstance, assert_refused, upstream_missing

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(bool(upstream_missing("plant_models.actuator")),
                       reason="upstream module plant_models.actuator not available yet"),
]
DT = 0.001
OUT = ["ankle_angle_deg", "spring_torque_Nm", "motor_current_A", "motor_temperature_C"]


def _command(n):
    t = np.arange(n) * DT
    return 10.0 * np.sin(2 * np.pi * 0.9 * t), 40.0 * np.sin(2 * np.pi * 0.9 * t + 1.0)


def _drive(inst, cmd, load, k0=0):
    vin = [inst.vr("ankle_angle_cmd_deg"), inst.vr("load_torque_Nm")]
    vout = [inst.vr(n) for n in OUT]
    rows = []
    for k in range(len(cmd)):
        inst.fmu.setReal(vin, [float(cmd[k]), float(load[k])])
        inst.fmu.doStep((k0 + k) * DT, DT)
        rows.append(inst.fmu.getReal(vout))
    return np.array(rows)


def test_matches_plant_model_and_tracks(built_fmus):
    from plant_models.actuator import AnkleActuator
    from plant_models.actuator_params import ActuatorParameters

    cmd, load = _command(1500)
    inst = FmuInstance(built_fmus.fmus["AnkleActuator"])
    inst.instantiate()
    inst.initialize({"can_latency_s": 0.002, "spring_stiffness_Nm_per_rad": 500.0})
    out = _drive(inst, cmd, load)
    inst.close()
    plant = AnkleActuator(ActuatorParameters(spring_stiffness_Nm_per_rad=500.0),
                          can_latency_s=0.002, internal_step_s=2e-4)
    steps = [plant.step(DT, c, q) for c, q in zip(cmd, load, strict=True)]
    ref = np.array([[r[n] for n in OUT] for r in steps])
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)
    err = np.abs(out[500:, 0] - cmd[500 - 10: -10])  # tracks within a few degrees
    assert np.median(err) < 3.0
    assert np.all(np.isfinite(out))


def test_actuator_state_round_trip_with_jitter_and_loss(built_fmus):
    cmd, load = _command(1200)
    inst = FmuInstance(built_fmus.fmus["AnkleActuator"])
    inst.instantiate()
    inst.initialize({"can_jitter_s": 0.0005, "can_loss_probability": 0.1, "seed": 3})
    _drive(inst, cmd[:600], load[:600])
    state = inst.fmu.getFMUstate()
    a = _drive(inst, cmd[600:], load[600:], 600)
    inst.fmu.setFMUstate(state)
    b = _drive(inst, cmd[600:], load[600:], 600)
    inst.fmu.freeFMUstate(state)
    inst.close()
    np.testing.assert_array_equal(a, b)


def test_nan_command_and_load_keep_outputs_finite(built_fmus):
    cmd, load = _command(800)
    cmd[200:400] = np.nan
    load[300:350] = np.inf
    inst = FmuInstance(built_fmus.fmus["AnkleActuator"])
    inst.instantiate()
    inst.initialize()
    out = _drive(inst, cmd, load)
    inst.close()
    assert np.all(np.isfinite(out))


@pytest.mark.parametrize(
    ("name", "value", "expected"),
    [
        ("spring_stiffness_Nm_per_rad", -5.0, "finite and in (0, 100000] N.m/rad, got -5.0"),
        ("spring_stiffness_Nm_per_rad", 1e9,
         "finite and in (0, 100000] N.m/rad, got 1000000000.0"),
        ("can_latency_s", 1e300, "finite and in [0, 10] s, got 1e+300"),
        ("can_jitter_s", 50.0, "finite and in [0, 10] s, got 50.0"),
        ("can_burst_s", 1e300, "finite and in [0, 1e+06] s, got 1e+300"),
        ("internal_step_s", 1.0, "finite and in [1e-06, 0.01] s, got 1.0"),
        ("can_loss_probability", 1.0, "in [0, 1), got 1.0"),
        ("seed", -1, ">= 0, got -1"),
    ],
)
def test_invalid_parameter_is_named(built_fmus, name, value, expected):
    inst = FmuInstance(built_fmus.fmus["AnkleActuator"])
    inst.instantiate()
    inst.initialize({name: value})
    assert_refused(inst, f"AnkleActuator: parameter {name} must be {expected}")
