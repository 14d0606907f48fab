"""The C FMI 3.0 model-exchange test FMU (``c_fmus/cosimtest_fmi3_ball.c``: a bouncing ball,
a time-sampled height, a continuous and a discrete input, an FMU-requested end) on its own,
driven through fmpy's :class:`fmpy.fmi3.FMU3Model`, not the master.

The FMU refuses every call its FMI 3.0 mode does not allow. The ball's motion between events
is a parabola, so the references are closed-form and the hand-written loop below integrates
it exactly (Heun's method is exact for a constant acceleration); a bounce is located by
bisection on the event indicator.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

pytestmark = pytest.mark.fmu

G_MPS2, E, H0_M = 9.81, 0.8, 1.0
T_BOUNCE_S = math.sqrt(2.0 * H0_M / G_MPS2)
V_IMPACT_MPS = math.sqrt(2.0 * G_MPS2 * H0_M)
FMI3_ERROR = 3


class Log:
    """The FMU's log messages, as (status, message)."""

    def __init__(self):
        self.messages: list[tuple[int, str]] = []

    def __call__(self, env, status, category, message):
        self.messages.append((status, message.decode("utf-8")))

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s == FMI3_ERROR]


@pytest.fixture
def ball(c_fmi3_ball_fmu, tmp_path):
    """An instantiated FMU3Model of the ball with a Log (``ball.log``); freed afterwards."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Model

    md = read_model_description(str(c_fmi3_ball_fmu))
    fmu = FMU3Model(guid=md.guid, unzipDirectory=extract(str(c_fmi3_ball_fmu), str(tmp_path)),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="ball")
    fmu.log = Log()
    fmu.instantiate(logMessage=fmu.log)
    fmu.vr = {v.name: v.valueReference for v in md.modelVariables}
    yield fmu
    fmu.freeInstance()


def _initialize(fmu, stop_time=None, **parameters):
    """Parameters set in the instantiated mode, initialization, the first event iteration:
    the FMU in continuous-time mode. Returns (nextEventTimeDefined, nextEventTime)."""
    for name, value in parameters.items():
        if isinstance(value, int):
            fmu.setInt32([fmu.vr[name]], [value])
        else:
            fmu.setFloat64([fmu.vr[name]], [value])
    fmu.enterInitializationMode(startTime=0.0, stopTime=stop_time)
    fmu.exitInitializationMode()
    need_update, terminate, _, _, defined, next_time = fmu.updateDiscreteStates()
    assert not need_update and not terminate
    fmu.enterContinuousTimeMode()
    return defined, next_time


def _states(fmu):
    x = (ctypes.c_double * 2)()
    fmu.getContinuousStates(x, 2)
    return np.array(x[:])


def _set_states(fmu, x):
    fmu.setContinuousStates((ctypes.c_double * 2)(*x), 2)


def _derivatives(fmu):
    dx = (ctypes.c_double * 2)()
    fmu.getContinuousStateDerivatives(dx, 2)
    return np.array(dx[:])


def _indicator(fmu):
    z = (ctypes.c_double * 1)()
    fmu.getEventIndicators(z, 1)
    return z[0]


def _heun(fmu, t, x, dt):
    """The state at t + dt from (t, x) (exact: the acceleration is constant), set in the FMU."""
    fmu.setTime(t)
    _set_states(fmu, x)
    k1 = _derivatives(fmu)
    fmu.setTime(t + dt)
    _set_states(fmu, x + dt * k1)
    k2 = _derivatives(fmu)
    x_new = x + 0.5 * dt * (k1 + k2)
    _set_states(fmu, x_new)
    return x_new


def _run(fmu, stop_s, dt=1e-3, next_time=None):
    """Fixed-step integration to ``stop_s`` with state events (sign change of the event
    indicator to <= 0, located by bisection) and time events (``next_time``). Returns the
    events as (time, kind, states after the event, terminateSimulation) and the number of
    fmi3CompletedIntegratorStep calls."""
    events, n_completed = [], 0
    t, x = 0.0, _states(fmu)
    z = _indicator(fmu)
    while t < stop_s - 1e-12:
        step = min(dt, stop_s - t)
        time_event = next_time is not None and t + step >= next_time - 1e-12
        if time_event:
            step = next_time - t
        x_new = _heun(fmu, t, x, step)
        z_new = _indicator(fmu)
        state_event = z > 0.0 and z_new <= 0.0
        if state_event:  # bisection: the first time with z <= 0 (within 1e-13 s)
            lo, hi = 0.0, step
            while hi - lo > 1e-13:
                mid = 0.5 * (lo + hi)
                _heun(fmu, t, x, mid)
                if _indicator(fmu) <= 0.0:
                    hi = mid
                else:
                    lo = mid
            step, time_event = hi, False
            x_new = _heun(fmu, t, x, step)
        t += step
        enter_event_mode, terminate = fmu.completedIntegratorStep()
        n_completed += 1
        assert not enter_event_mode and not terminate
        x = x_new
        if state_event or time_event:
            fmu.enterEventMode()
            need_update, terminate, _, changed, defined, next_event = fmu.updateDiscreteStates()
            assert not need_update
            next_time = next_event if defined else None
            if changed:
                x = _states(fmu)
            events.append((t, "state" if state_event else "time", x.copy(), terminate))
            if terminate:
                break
            fmu.enterContinuousTimeMode()
        z = _indicator(fmu)
    return events, n_completed


def test_the_fmu_is_valid_fmi3_model_exchange(c_fmi3_ball_fmu):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(c_fmi3_ball_fmu)) == []
    md = read_model_description(str(c_fmi3_ball_fmu))
    assert md.fmiVersion == "3.0" and md.coSimulation is None
    assert md.modelExchange.modelIdentifier == "cosimtest_fmi3_ball"
    assert md.modelExchange.needsCompletedIntegratorStep is True
    assert (md.numberOfContinuousStates, md.numberOfEventIndicators) == (2, 1)
    assert [(d.variable.name, d.variable.derivative.name) for d in md.derivatives] == [
        ("der(h_m)", "h_m"), ("der(v_mps)", "v_mps")]
    assert [u.variable.name for u in md.eventIndicators] == ["floor_distance_m"]
    outputs = {u.variable.name: u.dependencies for u in md.outputs}
    assert [v.name for v in outputs["h_m"]] == ["h_m"]
    assert [v.name for v in outputs["v_mps"]] == ["v_mps"]
    assert set(outputs) == {"h_m", "v_mps", "bounces", "h_sampled_m", "n_samples",
                            "completed_steps", "odd_bounces"}


def test_bounces_and_samples_in_a_hand_written_loop(ball):
    assert (ball.getNumberOfContinuousStates(), ball.getNumberOfEventIndicators()) == (2, 1)
    defined, next_time = _initialize(ball, stop_time=2.0, sample_period_s=0.1,
                                     stop_after_bounces=2)
    assert defined and next_time == pytest.approx(0.1)
    events, n_completed = _run(ball, 2.0, next_time=next_time)
    bounces = [e for e in events if e[1] == "state"]
    samples = [e for e in events if e[1] == "time"]
    # the first bounce at sqrt(2 h0 / g), v = e sqrt(2 g h0) after it; the second one a flight
    # of 2 e v_impact / g later, where the FMU asks to end the simulation
    t1, t2 = T_BOUNCE_S, T_BOUNCE_S + 2.0 * E * V_IMPACT_MPS / G_MPS2
    assert [e[0] for e in bounces] == pytest.approx([t1, t2], abs=1e-9)
    assert bounces[0][2] == pytest.approx([0.0, E * V_IMPACT_MPS], abs=1e-9)
    assert [e[3] for e in bounces] == [False, True]
    assert ball.getInt32([ball.vr["bounces"]])[0] == 2
    # a sample at each multiple of 0.1 s before the end, h_sampled_m the height there
    assert [e[0] for e in samples] == pytest.approx([0.1 * k for k in range(1, 12)])
    assert ball.getInt32([ball.vr["n_samples"]])[0] == len(samples) == 11
    t_last = samples[-1][0]
    h_last = E * V_IMPACT_MPS * (t_last - t1) - 0.5 * G_MPS2 * (t_last - t1) ** 2
    assert ball.getFloat64([ball.vr["h_sampled_m"]])[0] == pytest.approx(h_last, abs=1e-9)
    assert ball.getInt32([ball.vr["completed_steps"]])[0] == n_completed
    # terminateSimulation: continuous-time mode is refused, fmi3Terminate is what was left;
    # after that refusal (an fmi3Error) only fmi3FreeInstance or fmi3Reset are
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException):
        ball.enterContinuousTimeMode()
    with pytest.raises(FMICallException):
        ball.terminate()
    assert ball.log.errors() == [
        "ball: fmi3EnterContinuousTimeMode: fmi3UpdateDiscreteStates returned "
        "terminateSimulation: call fmi3Terminate",
        "ball: fmi3Terminate: not allowed after fmi3Error (FMI 3.0: fmi3FreeInstance or "
        "fmi3Reset)"]


def test_a_kick_in_event_mode_and_a_floor_input(ball):
    _initialize(ball, kick_mps=1.5)
    ball.enterEventMode()
    ball.setInt32([ball.vr["kicks"]], [2])  # +2 kicks: v += 3 m/s in this event
    ball.setFloat64([ball.vr["floor_m"]], [0.25])
    need_update, terminate, _, changed, defined, _ = ball.updateDiscreteStates()
    assert changed and not (need_update or terminate or defined)
    assert _states(ball) == pytest.approx([H0_M, 3.0])
    ball.enterContinuousTimeMode()
    assert _indicator(ball) == pytest.approx(H0_M - 0.25)
    assert ball.getFloat64([ball.vr["floor_distance_m"]])[0] == pytest.approx(H0_M - 0.25)
    events, _ = _run(ball, 2.0)
    # up at 3 m/s from 1 m, down to the floor at 0.25 m: h = 1 + 3 t - g t^2 / 2 = 0.25
    t_hit = (3.0 + math.sqrt(9.0 + 2.0 * G_MPS2 * 0.75)) / G_MPS2
    assert events[0][0] == pytest.approx(t_hit, abs=1e-9)
    assert events[0][2][0] == pytest.approx(0.25)
    assert ball.log.errors() == []


def test_fmpy_simulate_fmu_model_exchange(c_fmi3_ball_fmu):
    """fmpy's own FMI 3.0 model-exchange loop (CVode). Its CVode evaluates the model past the
    stop time, which the FMU refuses (FMI 3.0), so the stop time is not passed."""
    from fmpy import simulate_fmu

    result = simulate_fmu(str(c_fmi3_ball_fmu), fmi_type="ModelExchange", stop_time=1.0,
                          output_interval=1e-3, relative_tolerance=1e-8, set_stop_time=False,
                          output=["h_m", "bounces", "completed_steps"])
    first = int(np.argmax(result["bounces"] > 0))
    assert result["time"][first] == pytest.approx(T_BOUNCE_S, abs=1e-5)
    assert result["bounces"][-1] == 1 and result["completed_steps"][-1] > 100


@pytest.mark.parametrize("mode", ["instantiated", "initialization", "event", "continuous-time"])
def test_calls_in_a_wrong_mode_are_refused(ball, mode):
    from fmpy.fmi1 import FMICallException

    vr = ball.vr
    x, z = (ctypes.c_double * 2)(), (ctypes.c_double * 1)()
    refused = {  # what each mode must refuse (name: call)
        "instantiated": {
            "fmi3GetContinuousStateDerivatives": lambda: ball.getContinuousStateDerivatives(x, 2),
            "fmi3GetEventIndicators": lambda: ball.getEventIndicators(z, 1),
            "fmi3ExitInitializationMode": ball.exitInitializationMode,
            "fmi3UpdateDiscreteStates": ball.updateDiscreteStates,
            "fmi3Terminate": ball.terminate,
            "fmi3SetTime": lambda: ball.setTime(0.0)},
        "initialization": {
            "fmi3EnterInitializationMode": ball.enterInitializationMode,
            "fmi3SetContinuousStates": lambda: ball.setContinuousStates(x, 2),
            "fmi3EnterContinuousTimeMode": ball.enterContinuousTimeMode,
            "fmi3GetNumberOfContinuousStates": ball.getNumberOfContinuousStates},
        "event": {
            "fmi3SetContinuousStates": lambda: ball.setContinuousStates(x, 2),
            "fmi3SetFloat64(continuous state)": lambda: ball.setFloat64([vr["h_m"]], [0.5]),
            "fmi3SetFloat64(fixed parameter)": lambda: ball.setFloat64([vr["g_mps2"]], [1.0]),
            "fmi3SetInt32(fixed parameter)": lambda: ball.setInt32([vr["stop_after_bounces"]],
                                                                   [1]),
            "fmi3CompletedIntegratorStep": ball.completedIntegratorStep,
            "fmi3EnterEventMode": ball.enterEventMode},
        "continuous-time": {
            "fmi3UpdateDiscreteStates": ball.updateDiscreteStates,
            "fmi3SetInt32(kicks)": lambda: ball.setInt32([vr["kicks"]], [1]),
            "fmi3SetBoolean(hold_samples)": lambda: ball.setBoolean([vr["hold_samples"]],
                                                                    [True]),
            "fmi3EnterContinuousTimeMode": ball.enterContinuousTimeMode,
            "fmi3GetNumberOfEventIndicators": ball.getNumberOfEventIndicators},
    }[mode]
    if mode != "instantiated":
        ball.enterInitializationMode()
    if mode in ("event", "continuous-time"):
        ball.exitInitializationMode()
    if mode == "continuous-time":
        ball.updateDiscreteStates()
        ball.enterContinuousTimeMode()
    for name, call in refused.items():
        n = len(ball.log.messages)
        with pytest.raises(FMICallException) as error:
            call()
        assert error.value.status == FMI3_ERROR
        assert error.value.function == name.split("(")[0]
        assert ball.log.messages[n:] == [
            (FMI3_ERROR, f"ball: {name} is not allowed in {mode} mode")]
    # nothing refused changed the mode: a legal call of it still works
    if mode == "continuous-time":
        ball.setTime(0.01)
        assert ball.completedIntegratorStep() == (False, False)
        assert ball.getInt32([vr["completed_steps"]]) == [1]
    else:
        assert ball.getFloat64([vr["g_mps2"]]) == [9.81]


def test_invalid_values_are_refused(ball):
    from fmpy.fmi1 import FMICallException

    vr = ball.vr
    for call in (lambda: ball.setFloat64([vr["accel_in_mps2"]], [math.nan]),
                 lambda: ball.setFloat64([vr["floor_m"]], [math.inf]),
                 lambda: ball.setFloat64([vr["e"]], [1.5]),
                 lambda: ball.setFloat64([vr["sample_period_s"]], [-1.0]),
                 lambda: ball.setInt32([vr["stop_after_bounces"]], [-1]),
                 lambda: ball.setFloat64([vr["bounces"]], [1.0]),  # an Int32 output
                 lambda: ball.setFloat64([vr["h_sampled_m"]], [1.0]),  # an output
                 lambda: ball.getFloat64([99])):
        with pytest.raises(FMICallException):
            call()
    assert len(ball.log.errors()) == 8
    assert ball.getFloat64([vr["accel_in_mps2"], vr["floor_m"], vr["e"]]) == [0.0, 0.0, 0.8]
    _initialize(ball, stop_time=1.0)
    ball.setTime(0.5)
    ball.completedIntegratorStep()
    ball.setTime(0.75)
    ball.completedIntegratorStep()
    ball.enterEventMode()
    for call in (lambda: ball.setTime(0.7),  # before the last event
                 lambda: ball.setTime(1.5),  # past the stop time
                 lambda: ball.setTime(math.nan)):
        with pytest.raises(FMICallException):
            call()
    ball.setTime(0.75)
    ball.updateDiscreteStates()
    ball.enterContinuousTimeMode()
    with pytest.raises(FMICallException):
        _set_states(ball, [math.nan, 0.0])
    assert _states(ball) == pytest.approx([H0_M, 0.0])
    assert "before the last event" in ball.log.errors()[-4]
    assert "past the stop time" in ball.log.errors()[-3]


def test_after_an_error_only_free_instance_or_reset_ends_it(ball):
    from fmpy.fmi1 import FMICallException

    _initialize(ball)
    with pytest.raises(FMICallException):
        ball.setFloat64([ball.vr["floor_m"]], [math.nan])
    with pytest.raises(FMICallException) as error:  # FMI 3.0: fmi3FreeInstance or fmi3Reset
        ball.terminate()
    assert error.value.status == FMI3_ERROR
    assert ball.log.errors()[-1] == ("ball: fmi3Terminate: not allowed after fmi3Error (FMI 3.0: "
                                     "fmi3FreeInstance or fmi3Reset)")
    ball.reset()
    _initialize(ball)
    ball.terminate()
