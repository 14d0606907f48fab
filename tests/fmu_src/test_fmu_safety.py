"""Host errors, crafted states, implausible inputs and step sizes: logged and refused (later
doSteps return fmi2Discard), never a Python exception that pythonfmu makes fmi2Fatal."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fmu_harness import FmuInstance, input_rows

from fmu_src.runtime import STATUS_INPUT_MISSING, CommandLimiter, FmuParameterError
from fmu_src.state_codec import state_from_bytes, state_to_bytes

pytestmark = pytest.mark.fmu

STEP_S = 0.001
FMUS = ("PipController", "BaselineController", "AnkleActuator", "GaitSource")
HDR = '{"format":"pipcosim-fmu-state/1","state":'


def _ready(built_fmus, name, start=None, n_steps=200):
    inst = FmuInstance(built_fmus.fmus[name], instance_name=f"safety_{name}")
    inst.instantiate()
    inst.initialize(start or {})
    inputs = input_rows(inst.names("input"), n_steps, STEP_S)
    in_vr = [inst.vr(n) for n in inst.names("input")]
    for k in range(n_steps):
        if in_vr:
            inst.fmu.setReal(in_vr, [float(v) for v in inputs[k]])
        inst.fmu.doStep(k * STEP_S, STEP_S)
    return inst


def _errors(inst):
    return [m for status, m in inst.messages if status == 3]


def _assert_failed(inst, expected: str, t: float = 1.0) -> None:
    assert any(expected in m for m in _errors(inst)), inst.messages
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(t, STEP_S)
    inst.close()


def _restore(inst, data: bytes) -> None:
    state = inst.fmu.deSerializeFMUstate(data)  # raises on fmi2Fatal
    inst.fmu.setFMUstate(state)
    inst.fmu.freeFMUstate(state)


def _saved(inst):
    state = inst.fmu.getFMUstate()
    data = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    return state_from_bytes(data)


@pytest.mark.parametrize("kind", ["deep", "deep_state", "shape_inf", "shape_wrap", "shape_big",
                                  "dtype_object", "extra_key"])
def test_crafted_state_bytes_are_refused_not_fatal(built_fmus, kind):
    data = {
        "deep": b"[" * 100000 + b"]" * 100000,
        "deep_state": (HDR + "[" * 5000 + "]" * 5000 + "}").encode(),
        "shape_inf": (HDR + '{"__dict__":{"a":{"__ndarray__":["<f8",[1e400],""]}}}}').encode(),
        "shape_wrap": (HDR + json.dumps({"__dict__": {"a": {"__ndarray__": [
            "<f8", [2**32, 2**32], ""]}}}) + "}").encode(),
        "shape_big": (HDR + json.dumps({"__dict__": {"a": {"__ndarray__": [
            "<f8", [10**30], ""]}}}) + "}").encode(),
        "dtype_object": (HDR + json.dumps({"__dict__": {"a": {"__ndarray__": [
            "|O", [1], "AAAAAAAAAAA="]}}}) + "}").encode(),
        "extra_key": None,
    }[kind]
    inst = _ready(built_fmus, "PipController", n_steps=10)
    if data is None:  # a well-formed state of this FMU with one key more
        state = _saved(inst)
        state["do_step"] = 5
        data = state_to_bytes(state)
    _restore(inst, data)
    _assert_failed(inst, "could not be restored")


@pytest.mark.parametrize("name", ["PipController", "BaselineController"])
@pytest.mark.parametrize("edit", ["last_huge", "last_nan", "out_outside", "limit_inf",
                                  "limits_swapped"])
def test_an_edited_state_with_unsafe_commands_or_limits_is_refused(built_fmus, name, edit):
    inst = _ready(built_fmus, name)
    state = _saved(inst)
    if name == "PipController":
        arrays = list(state["_pc_arrays"])
        if edit == "last_huge":
            state["_pc_last_cmd"] = 1e6
        elif edit == "last_nan":
            state["_pc_last_cmd"] = math.nan
        elif edit == "out_outside":
            arrays[3] = np.array([80.0, 10.0])
        state["_pc_arrays"] = tuple(arrays)
    else:
        bc = list(state["_bc"])
        if edit == "last_huge":
            bc[5] = 1e6
        elif edit == "last_nan":
            bc[5] = math.nan
        elif edit == "out_outside":
            bc[0] = [80.0, 10.0]
        state["_bc"] = tuple(bc)
    if edit == "limit_inf":
        state["cmd_max_deg"] = math.inf
    elif edit == "limits_swapped":
        state["cmd_min_deg"], state["cmd_max_deg"] = 10.0, -10.0
    _restore(inst, state_to_bytes(state))
    _assert_failed(inst, "could not be restored")


@pytest.mark.parametrize("name", ["PipController", "BaselineController"])
def test_a_restored_state_brings_its_own_rate_limit(built_fmus, name):
    slow = _ready(built_fmus, name, {"cmd_max_rate_dps": 5.0}, n_steps=300)
    state = _saved(slow)
    slow.close()
    fast = _ready(built_fmus, name, n_steps=10)  # default 400 deg/s
    _restore(fast, state_to_bytes(state))
    assert fast.get("cmd_max_rate_dps") == 5.0
    inputs = input_rows(fast.names("input"), 900, STEP_S)
    in_vr = [fast.vr(n) for n in fast.names("input")]
    cmd = [fast.get("ankle_angle_cmd_deg")]
    for k in range(300, 900):
        fast.fmu.setReal(in_vr, [float(v) for v in inputs[k]])
        fast.fmu.doStep(k * STEP_S, STEP_S)
        cmd.append(fast.get("ankle_angle_cmd_deg"))
    assert np.max(np.abs(np.diff(cmd))) <= 5.0 * STEP_S * (1 + 1e-9)
    assert not _errors(fast), fast.messages
    fast.close()


def _host_error_cases(inst):
    f = inst.fmu
    return {
        "set_output": (lambda: f.setReal([inst.vr("ankle_angle_cmd_deg")], [1.0]),
                       "ankle_angle_cmd_deg) is an output variable"),
        "unknown_vr": (lambda: f.getReal([99999]), "value reference 99999 does not exist"),
        "get_integer_as_real": (lambda: f.getReal([inst.vr("status")]),
                                "(status) is an Integer, not a Real"),
        "set_boolean_as_real": (lambda: f.setReal([inst.vr("adapt_stride_duration")], [1.0]),
                                "(adapt_stride_duration) is a Boolean, not a Real"),
        "set_fixed_after_init": (lambda: f.setReal([inst.vr("cmd_max_deg")], [80.0]),
                                 "(cmd_max_deg) is a fixed parameter"),
        "get_string": (lambda: f.getString([0]), "(stride_duration_s) is a Real, not a String"),
    }


@pytest.mark.parametrize("case", ["set_output", "unknown_vr", "get_integer_as_real",
                                  "set_boolean_as_real", "set_fixed_after_init", "get_string"])
def test_host_errors_are_logged_not_applied_and_fail_the_instance(built_fmus, case):
    inst = _ready(built_fmus, "BaselineController", n_steps=50)
    before = inst.get("ankle_angle_cmd_deg"), inst.get("cmd_max_deg")
    call, expected = _host_error_cases(inst)[case]
    call()  # fmi2OK from pythonfmu: no exception reached it
    assert (inst.get("ankle_angle_cmd_deg"), inst.get("cmd_max_deg")) == before
    _assert_failed(inst, expected)


def test_inputs_and_parameters_are_set_as_before(built_fmus):
    inst = FmuInstance(built_fmus.fmus["BaselineController"])
    inst.instantiate()
    inst.initialize({"cmd_max_deg": 20.0, "adapt_stride_duration": False})
    assert inst.get("cmd_max_deg") == 20.0 and not inst.get("adapt_stride_duration")
    inst.set("heel_pressure_mbar", 321.0)
    assert inst.get("heel_pressure_mbar") == 321.0
    inst.fmu.doStep(0.0, STEP_S)
    assert not _errors(inst), inst.messages
    inst.close()


@pytest.mark.parametrize("name", FMUS)
def test_do_step_after_terminate_is_refused(built_fmus, name):
    inst = _ready(built_fmus, name, n_steps=5)
    inst.fmu.terminate()
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.005, STEP_S)
    assert any("terminated" in m for m in _errors(inst)), inst.messages
    inst.fmu.fmi2FreeInstance(inst.fmu.component)


@pytest.mark.parametrize("name", FMUS)
@pytest.mark.parametrize("t", [math.nan, math.inf, -math.inf])
def test_a_non_finite_communication_point_is_refused(built_fmus, name, t):
    inst = _ready(built_fmus, name, n_steps=5)
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(t, STEP_S)
    _assert_failed(inst, "the communication point must be a finite time")  # and stays refused


@pytest.mark.parametrize("name", ["PipController", "GaitSource", "AnkleActuator"])
@pytest.mark.parametrize("h", [1e6, 1e300])
def test_a_huge_step_is_refused_not_run(built_fmus, name, h):
    inst = _ready(built_fmus, name, n_steps=5)
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.005, h)
    _assert_failed(inst, "at most 3600000")


@pytest.mark.parametrize("h", [-1.0, 0.0, math.inf, math.nan])
def test_baseline_refuses_non_positive_or_non_finite_steps(built_fmus, h):
    inst = _ready(built_fmus, "BaselineController", n_steps=300)
    before = inst.get("ankle_angle_cmd_deg")
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.3, h)
    assert inst.get("ankle_angle_cmd_deg") == before
    _assert_failed(inst, "communication step must be finite and > 0 s")


def test_a_failed_step_is_not_reported_as_a_failed_initialization(built_fmus):
    inst = _ready(built_fmus, "PipController", n_steps=5)
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.005, 0.0005)
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.005, STEP_S)
    last = _errors(inst)[-1]
    assert "cannot step, step at t=0.005 s failed" in last, inst.messages
    assert "initialization" not in last
    inst.close()


@pytest.mark.parametrize("value", [1e6, 1e300, -1e300])
def test_pip_treats_implausible_inputs_as_missing_without_gating(built_fmus, value):
    inst = FmuInstance(built_fmus.fmus["PipController"])
    n = 2500
    from fmu_harness import run_controller

    inputs = input_rows(inst.names("input"), n, STEP_S)
    inputs[1000:2000, 0] = value
    names, out = run_controller(built_fmus.fmus["PipController"], inputs,
                                start={"gate_sigma": 0.0})
    cmd = out[:, names.index("ankle_angle_cmd_deg")]
    est = out[:, names.index("ankle_angle_deg_est")]
    status = out[:, names.index("status")].astype(np.int64)
    assert np.all(status[1000:2000] & STATUS_INPUT_MISSING)
    assert np.all(np.isfinite(cmd)) and np.all(np.abs(cmd) <= 30.0)
    assert np.all(np.abs(est) < 90.0)


def test_baseline_treats_a_huge_heel_pressure_as_missing(built_fmus):
    from fmu_harness import run_controller

    from fmu_src.fmu_baseline_controller import STATUS_WAITING_FOR_HEEL_STRIKE

    inputs = np.full((200, 1), 1e6)
    names, out = run_controller(built_fmus.fmus["BaselineController"], inputs)
    status = out[:, names.index("status")].astype(np.int64)
    assert np.all(status & STATUS_INPUT_MISSING)
    assert np.all(status & STATUS_WAITING_FOR_HEEL_STRIKE)  # no heel strike taken


@pytest.mark.parametrize("dt", [0.0, -1.0, math.nan, math.inf])
def test_command_limiter_refuses_a_non_positive_or_non_finite_step(dt):
    limiter = CommandLimiter(-30.0, 30.0, 400.0, 5.0)
    with pytest.raises(FmuParameterError, match="time step"):
        limiter.apply(-30.0, dt)
    assert limiter.last_deg == 5.0


@pytest.mark.parametrize(("name", "value"), [("lookahead_s", 0.05), ("noise_scale", 2.0),
                                             ("gate_sigma", 3.0)])
def test_a_state_of_an_instance_with_other_estimator_settings_is_refused(built_fmus, name,
                                                                          value):
    """The estimator is built at initialization: a state of one built otherwise would run
    with settings other than the ones it reads back."""
    other = _ready(built_fmus, "PipController", {name: value}, n_steps=100)
    state = _saved(other)
    other.close()
    inst = _ready(built_fmus, "PipController", n_steps=10)
    _restore(inst, state_to_bytes(state))
    _assert_failed(inst, f"the state has {name} = {value!r}, this instance was initialized")
    same = _ready(built_fmus, "PipController", {name: value}, n_steps=10)
    _restore(same, state_to_bytes(state))  # the same settings: restored
    assert not _errors(same), same.messages
    same.close()


@pytest.mark.parametrize("name", FMUS)
@pytest.mark.parametrize("t", [0.25, 0.1999, 0.1])  # ahead, a hair back, a step back
def test_a_communication_point_other_than_the_expected_one_is_refused(built_fmus, name, t):
    """After 200 steps of 1 ms the next doStep must start at 0.2 s (as the Reference FMUs
    check it); a gap, a jump or a step back without restoring a state is the host's mistake."""
    inst = _ready(built_fmus, name, n_steps=200)
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(t, STEP_S)
    _assert_failed(inst, f"doStep at t={t!r} s: expected the communication point 0.2")


@pytest.mark.parametrize("name", FMUS)
def test_a_host_that_adds_up_its_steps_is_not_refused(built_fmus, name):
    """t += h rounds differently from k * h; over 2000 steps the two differ by up to 1e-13 s,
    and each communication point is within rounding of the previous one plus its step."""
    inst = FmuInstance(built_fmus.fmus[name], instance_name=f"sum_{name}")
    inst.instantiate()
    inst.initialize({})
    t = 0.0
    for _ in range(2000):
        inst.fmu.doStep(t, STEP_S)
        t += STEP_S
    assert t != 2000 * STEP_S and not _errors(inst), inst.messages
    inst.close()


@pytest.mark.parametrize("name", FMUS)
def test_a_restored_state_brings_its_communication_point(built_fmus, name):
    inst = _ready(built_fmus, name, n_steps=100)  # the next point is 0.1 s
    state = inst.fmu.getFMUstate()
    for k in range(100, 150):
        inst.fmu.doStep(k * STEP_S, STEP_S)
    inst.fmu.setFMUstate(state)  # back to 0.1 s, as a host that iterates a step does
    inst.fmu.freeFMUstate(state)
    inst.fmu.doStep(0.1, STEP_S)
    assert not _errors(inst), inst.messages
    # a state from a build without the key (older) leaves the next point open
    old = _saved(inst)
    del old["_next_time_s"]
    _restore(inst, state_to_bytes(old))
    inst.fmu.doStep(0.5, STEP_S)
    assert not _errors(inst), inst.messages
    _restore(inst, state_to_bytes({**old, "_next_time_s": "soon"}))
    _assert_failed(inst, "_next_time_s: expected a finite time or null, got 'soon'")


@pytest.mark.parametrize("name", FMUS)
def test_the_first_step_starts_at_the_experiment_s_start_time(built_fmus, name):
    for t0, first, ok in ((5.0, 5.0, True), (5.0, 0.0, False)):
        inst = FmuInstance(built_fmus.fmus[name], instance_name=f"start_{name}")
        inst.instantiate()
        inst.fmu.setupExperiment(startTime=t0)
        inst.fmu.enterInitializationMode()
        inst.fmu.exitInitializationMode()
        if ok:
            inst.fmu.doStep(first, STEP_S)
            assert not _errors(inst), inst.messages
            inst.close()
        else:
            with pytest.raises(Exception, match="discard"):
                inst.fmu.doStep(first, STEP_S)
            _assert_failed(inst, "doStep at t=0.0 s: expected the communication point 5.0 s")


@pytest.mark.parametrize("name", FMUS)
def test_a_discarded_step_is_retried_after_restoring_the_state_before_it(built_fmus, name):
    """FMI 2.0's answer to fmi2Discard from doStep: restore the state taken before the step
    and try again (another step size, the right communication point)."""
    inst = _ready(built_fmus, name, n_steps=100)
    before = inst.fmu.getFMUstate()
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.5, STEP_S)  # the wrong communication point (0.1 s expected)
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.1, STEP_S)  # refused since
    inst.fmu.setFMUstate(before)
    inst.fmu.doStep(0.1, STEP_S)  # the retry
    inst.fmu.doStep(0.101, STEP_S)
    inst.fmu.freeFMUstate(before)
    inst.close()


def test_a_retry_with_another_step_size_after_a_refused_one(built_fmus):
    inst = _ready(built_fmus, "GaitSource", n_steps=10)
    before = inst.fmu.getFMUstate()
    with pytest.raises(Exception, match="discard"):
        inst.fmu.doStep(0.01, 0.0015)  # not a multiple of the 1 ms sample period
    inst.fmu.setFMUstate(before)
    inst.fmu.doStep(0.01, 0.001)
    inst.fmu.freeFMUstate(before)
    inst.close()


@pytest.mark.parametrize("name", ["GaitSource", "PipController"])
def test_a_failed_restore_is_not_undone_by_a_later_one(built_fmus, name):
    inst = _ready(built_fmus, name, n_steps=10)
    good = inst.fmu.getFMUstate()
    _restore(inst, b"not a state")
    inst.fmu.setFMUstate(good)  # a half-restored instance stays refused
    inst.fmu.freeFMUstate(good)
    _assert_failed(inst, "could not be restored", t=0.01)


@pytest.mark.parametrize("name, key, value", [
    ("GaitSource", "subject_seed", 2**40),
    ("AnkleActuator", "seed", 2**31),
    ("PipController", "status", -(2**31) - 1),
])
def test_a_state_integer_beyond_32_bits_is_refused(built_fmus, name, key, value):
    """fmi2GetInteger would have wrapped it (2**31 read back as -2**31) or raised in the
    host."""
    inst = _ready(built_fmus, name, n_steps=10)
    state = _saved(inst)
    state[key] = value
    _restore(inst, state_to_bytes(state))
    _assert_failed(inst, f"variable {key}: expected a 32-bit integer, got {value}")


@pytest.mark.parametrize("name, start, key, value", [
    ("AnkleActuator", {}, "can_latency_s", 0.004),
    ("AnkleActuator", {}, "internal_step_s", -1.0),
    ("GaitSource", {}, "speed_mps", 50.0),
    ("GaitSource", {}, "sample_period_s", 0.5),
])
def test_a_plant_refuses_a_state_of_an_instance_set_up_otherwise(built_fmus, name, start, key,
                                                                 value):
    """The plant's model was built from its parameters at initialization: a state carrying
    others (or out of range) had been restored, its parameters reading back values the plant
    did not use."""
    inst = _ready(built_fmus, name, start, n_steps=10)
    state = _saved(inst)
    state[key] = value
    _restore(inst, state_to_bytes(state))
    _assert_failed(inst, f"the state has {key} = {value!r}, this instance was initialized with")


def test_precompute_is_bounded_in_samples_not_only_seconds(built_fmus):
    """Both in range, together 360 million samples: an hour and 47 GB at initialization."""
    inst = FmuInstance(built_fmus.fmus["GaitSource"], instance_name="precompute")
    inst.instantiate()
    inst.initialize({"sample_period_s": 1e-5, "precompute_s": 3600.0})
    _assert_failed(inst, "precompute_s must be at most 3600000 samples of sample_period_s=1e-05 "
                         "s, that is <= 36 s, got 3600.0")
