"""Nonlinear ankle actuator: timing, small signal vs python-control, energy, saturation, state."""

import math
import time

import control
import numpy as np
import pytest

from plant_models.actuator import AnkleActuator
from plant_models.actuator_linear import PLANT_STATES, closed_loop
from plant_models.actuator_params import ActuatorParameters
from plant_models.errors import PlantValueError

H = 2e-4
IDEAL = ActuatorParameters(gearbox_efficiency=1.0, motor_coulomb_Nm=0.0,
                           motor_encoder_bits=32, joint_encoder_bits=32)


@pytest.mark.parametrize("latency_s", [0.0, 0.001, 0.0023])
def test_command_takes_effect_exactly_after_latency(latency_s):
    act = AnkleActuator(can_latency_s=latency_s, internal_step_s=H)
    k0 = 7
    expect = k0 + math.ceil(latency_s / H - 1e-9)
    seen = None
    for k in range(40):
        out = act.step(H, 3.0 if k >= k0 else 0.0, 0.0)
        # 'drive_command_deg' is the command used during the tick that just ran (tick k)
        if seen is None and out["drive_command_deg"] == 3.0:
            seen = k
        if k < expect:
            assert out["motor_voltage_V"] == pytest.approx(0.0, abs=1e-9)
    assert seen == expect
    # ... and the voltage reacts in that very tick (no hidden extra delay)
    act2 = AnkleActuator(can_latency_s=latency_s, internal_step_s=H)
    volts = [act2.step(H, 3.0 if k >= k0 else 0.0, 0.0)["motor_voltage_V"] for k in range(40)]
    assert abs(volts[expect]) > 0.1 and max(abs(v) for v in volts[:expect]) < 1e-9


def test_small_signal_matches_c2d_closed_loop():
    """Nonlinear sim (1 ms steps, 1 ms CAN) vs control.c2d closed loop, random small inputs.

    With the non-smooth effects off (gearbox loss, Coulomb friction, encoder quantisation) the
    two must agree to 1e-6 of the signal; with defaults to 10 % (friction and quantisation)."""
    rng = np.random.default_rng(1)
    n_ms = 400
    cmd_deg = np.r_[0.0, np.cumsum(rng.normal(0.0, 0.05, n_ms - 1))]  # first frame: no ff
    load = np.cumsum(rng.normal(0.0, 0.1, n_ms))
    t = np.arange(5 * n_ms) * H
    u = np.vstack([np.repeat(cmd_deg, 5) * math.pi / 180, np.repeat(load, 5)])
    for params, tol in ((IDEAL, 1e-6), (ActuatorParameters(), 0.10)):
        cl = closed_loop(params, H, latency_ticks=5)
        y_lin = control.forced_response(cl, t, u).outputs[PLANT_STATES.index("theta_j_rad")]
        y_lin = np.degrees(y_lin)[5::5]  # state after each 1 ms step
        act = AnkleActuator(params=params, can_latency_s=0.001, internal_step_s=H)
        y_nl = np.array([act.step(0.001, cmd_deg[k], load[k])["ankle_angle_deg"]
                         for k in range(n_ms)])[:-1]
        scale = np.abs(y_lin).max()
        assert scale > 0.5
        assert np.abs(y_nl - y_lin).max() < tol * scale


def test_energy_bookkeeping_closes_within_1_percent():
    """Walking-like drive with load: electrical in = mechanical out + losses + stored change."""
    act = AnkleActuator(can_latency_s=0.001)
    rows = []
    for k in range(3000):
        tt = k * 0.001
        out = act.step(0.001, 12 * math.sin(2 * math.pi * tt) + 4 * math.sin(6 * math.pi * tt),
                       60 * max(0.0, math.sin(2 * math.pi * tt)))
        rows.append(out)
    o = rows[-1]
    losses = (o["copper_loss_J"] + o["viscous_loss_J"] + o["coulomb_loss_J"]
              + o["gearbox_loss_J"])
    residual = (o["electrical_energy_J"] + o["hard_stop_work_J"] - o["mechanical_energy_out_J"]
                - losses - o["stored_energy_J"])
    gross = o["copper_loss_J"] + abs(o["mechanical_energy_out_J"]) + abs(o["electrical_energy_J"])
    assert o["gearbox_loss_J"] > 0 and o["coulomb_loss_J"] > 0 and o["copper_loss_J"] > 0
    assert abs(residual) < 0.01 * gross
    # independent check of the electrical energy: trapezoid of V.i at the internal rate
    act = AnkleActuator(can_latency_s=0.001)
    p_el, e_rep = [], None
    for k in range(5000):
        out = act.step(H, 10 * math.sin(2 * math.pi * k * H), 0.0)
        p_el.append(out["motor_voltage_V"] * out["motor_current_A"])
        e_rep = out["electrical_energy_J"]
    e_ind = np.sum(p_el) * H
    assert e_ind == pytest.approx(e_rep, rel=0.05)  # rectangle rule vs mid-step: 5 %


@pytest.mark.parametrize(
    ("cmd", "load"),
    [(1e6, 0.0), (-1e6, 0.0), (math.inf, 0.0), (math.nan, 0.0), (0.0, 1e7), (0.0, -1e7),
     (20.0, math.nan)],
)
def test_saturation_never_nan_or_runaway(cmd, load):
    act = AnkleActuator()
    for k in range(1500):
        c = cmd if k % 2 == 0 else (-cmd if cmd == cmd and abs(cmd) < math.inf else cmd)
        out = act.step(0.001, c, load)
        for key in ("ankle_angle_deg", "motor_current_A", "motor_voltage_V", "spring_torque_Nm"):
            assert math.isfinite(out[key]), key
    p = act.params
    assert abs(out["motor_voltage_V"]) <= p.bus_voltage_V + 1e-9
    assert abs(out["current_command_A"]) <= p.peak_current_A + 1e-9
    assert abs(out["ankle_angle_deg"]) < p.range_deg + 45.0  # hard stops hold even at 2 kN.m
    assert abs(out["motor_speed_rad_per_s"]) < 2 * p.no_load_speed_rad_per_s * p.gear_ratio


def test_nan_command_holds_last_valid():
    act = AnkleActuator(can_latency_s=0.0)
    for _ in range(500):
        act.step(0.001, 8.0, 0.0)
    for _ in range(500):
        out = act.step(0.001, math.nan, 0.0)
    assert out["drive_command_deg"] == pytest.approx(8.0)
    assert out["ankle_angle_deg"] == pytest.approx(8.0, abs=0.3)


def test_lost_frames_hold_last_command_and_telemetry():
    act = AnkleActuator(can_latency_s=0.001)
    for _ in range(300):
        act.step(0.001, 5.0, 0.0)
    act.link.drop_until(act._tick + 5 * 200)  # next 200 ms of frames are lost
    for _ in range(200):
        out = act.step(0.001, -10.0, 0.0)
    assert out["drive_command_deg"] == pytest.approx(5.0)
    assert out["telemetry_age_s"] > 0.19
    for _ in range(300):
        out = act.step(0.001, -10.0, 0.0)
    assert out["drive_command_deg"] == pytest.approx(-10.0)
    assert out["telemetry_age_s"] == pytest.approx(0.001)


def test_state_roundtrip_exact_with_jitter_and_losses():
    act = AnkleActuator(can_latency_s=0.003, can_jitter_s=0.002, can_loss_probability=0.1, seed=5)
    for k in range(200):
        act.step(0.001, 10 * math.sin(k * 0.01), 20.0)
    st = {k: v.copy() for k, v in act.get_state().items()}
    a = [act.step(0.001, 10 * math.sin(k * 0.01), 20.0) for k in range(200, 400)]
    act.set_state(st)
    b = [act.step(0.001, 10 * math.sin(k * 0.01), 20.0) for k in range(200, 400)]
    for x, y in zip(a, b, strict=True):
        for key in x:
            assert x[key] == y[key] or (x[key] != x[key] and y[key] != y[key]), key
    act.reset()
    assert act.time_s == 0.0 and act.get_state()["energy"].sum() == 0.0


def test_bad_step_and_constructor():
    act = AnkleActuator()
    with pytest.raises(PlantValueError, match="dt_s: expected a positive multiple"):
        act.step(0.00033, 0.0, 0.0)
    with pytest.raises(PlantValueError, match="internal_step_s: expected"):
        AnkleActuator(internal_step_s=0.0)


def test_step_cost_is_reported_not_asserted(capsys):
    """Measures act.step(1 ms, 5 substeps); printed for the record (benchmarks own timing)."""
    act = AnkleActuator()
    t0 = time.perf_counter()
    for k in range(3000):
        act.step(0.001, 10 * math.sin(k * 0.006), 30 * math.sin(k * 0.006))
    us = (time.perf_counter() - t0) / 3000 * 1e6
    print(f"act.step cost: {us:.1f} us")
    assert us > 0
