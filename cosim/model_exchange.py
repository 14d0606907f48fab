"""Model-exchange FMUs as components of the master: CVode between communication points.

A model-exchange FMU (FMI 2.0, chapter 3) has no ``fmi2DoStep``: the host integrates its
continuous states and handles its events. :class:`ModelExchangeStepper` gives such an
instance the ``do_step(component, t_s, h_s, no_prior)`` and ``fmi2Set*`` call signatures the
stepping loops of :mod:`cosim.master` use for co-simulation FMUs, so both kinds are stepped by
the same loops.

Semantics of one communication step ``t_k -> t_k + h``:

* The inputs set at ``t_k`` are held over the step (zero-order hold, as a co-simulation FMU
  holds them), unless the component's ``input_interpolation`` is ``"linear"``: then each
  interpolated input follows the line the master gives
  (:meth:`ModelExchangeStepper.set_real_input_derivatives`, called as
  ``fmi2SetRealInputDerivatives``), set at every time the model is evaluated at. A changed
  input is a discontinuity at ``t_k``: it is set in event mode and followed by the event
  iteration (``fmi2NewDiscreteStates`` until no new discrete states are needed) and an
  integrator restart. FMI 2.0 requires event mode for a discrete input; for a
  continuous one it is what lets the model react to the jump (an event indicator that changed
  sign with the input, say, which no root finding after the jump can see).
* CVode (SUNDIALS, BDF, dense linear solver, as shipped with fmpy) integrates with the stop
  time at the next time event or ``t_k + h``, whichever comes first, so the model is never
  evaluated beyond either. Its relative tolerance is the component's ``relative_tolerance``;
  the absolute tolerance of each state is that times the state's nominal value.
* State events (a root of an event indicator, found by CVode's root finding), time events
  (``nextEventTime``) and step events (``fmi2CompletedIntegratorStep``) are handled where they
  occur, inside the step: event mode, event iteration, continuous-time mode, integrator
  restart. A time event at ``t_k + h`` is handled before the outputs of ``t_k + h`` are read;
  one a rounding error after it (an event time computed as ``n * period``) too, at its own
  time, so the model, in event mode at time = nextEventTime as FMI 2.0 asks, sees it.
  A nextEventTime at the current time is an event at once (a model's time events at one
  instant are limited as its event iteration is); one before it is an error.
* ``terminateSimulation`` from the FMU ends the run at the step's start, as a co-simulation
  FMU's fmi2Discard with fmi2Terminated does (:class:`cosim.master.ComponentTerminated`).

Every failed FMI call, and a failure of CVode, raises the master's error naming the component,
the function and the time.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

FMI2_DISCARD = 2
DEFAULT_RELATIVE_TOLERANCE = 1e-6
MAX_EVENT_ITERATIONS = 1000
"""An event iteration still asking for new discrete states after this many calls fails, and
so do this many time events in a row at one instant (a nextEventTime that does not advance)."""
MAX_SOLVER_STEPS = 100_000
"""CVode's internal steps per call (one call per event-free stretch of a communication step)."""
SOLVER_NAME = "CVode (SUNDIALS, BDF, dense)"


@dataclass(frozen=True)
class ModelExchangeInfo:
    """The ``<ModelExchange>`` element of a model description and the counts a host needs."""

    model_identifier: str
    n_states: int
    n_event_indicators: int
    needs_completed_integrator_step: bool
    once_per_process: bool


class _CallFailed(Exception):
    def __init__(self, function: str, t_s: float | None, detail: str, status: int | None):
        super().__init__(function)
        self.function, self.t_s, self.detail, self.status = function, t_s, detail, status


def _time_tolerance_s(t_s: float) -> float:
    """Two times closer than this are one (communication points are computed as
    ``k * step_ns / 1e9``, event times by the FMU: they may differ in the last bits)."""
    return 1e-12 * max(1.0, abs(t_s))


def _solver_class():
    """A subclass of fmpy's CVode wrapper whose callbacks report FMU failures instead of
    letting an exception die inside a ctypes callback, and whose step stops at the given
    time (fmpy's steps past it and interpolates back)."""
    from fmpy.sundials import CVodeSolver
    from fmpy.sundials.cvode import (
        CV_NORMAL,
        CV_ROOT_RETURN,
        CVode,
        CVodeFree,
        CVodeGetRootInfo,
        CVodeReInit,
        CVodeSVtolerances,
    )
    from fmpy.sundials.libraries import sundials_core, sundials_cvode
    from fmpy.sundials.nvector_serial import NV_DATA_S, N_VDestroy_Serial
    from fmpy.sundials.sundials_types import sunrealtype

    cv_one_step = 2  # CV_ONE_STEP of cvode.h (fmpy defines no constant for it)
    set_stop_time = sundials_cvode.CVodeSetStopTime
    set_stop_time.argtypes = [ctypes.c_void_p, sunrealtype]
    set_stop_time.restype = ctypes.c_int
    free_linear_solver = sundials_core.SUNLinSolFree
    free_linear_solver.argtypes = [ctypes.c_void_p]
    free_linear_solver.restype = ctypes.c_int
    destroy_matrix = sundials_core.SUNMatDestroy
    destroy_matrix.argtypes = [ctypes.c_void_p]
    destroy_matrix.restype = None
    free_context = sundials_core.SUNContext_Free
    free_context.argtypes = [ctypes.POINTER(ctypes.c_void_p)]
    free_context.restype = ctypes.c_int

    class _Integrator(CVodeSolver):
        def __init__(self, stepper: ModelExchangeStepper, t0_s: float) -> None:
            self.stepper = stepper
            self.failure: _CallFailed | None = None
            self.n_rhs = 0
            self.discarded: _CallFailed | None = None  # a trial point the FMU refused
            self.n_discards = 0
            info = stepper.info
            self.t_set_s = t0_s  # the model's time: what a failed call is reported at

            def call(function):
                return lambda p, n: stepper.raw(function, self.t_set_s, p, n)

            def set_time(t):
                self.t_set_s = t
                stepper.raw("fmi2SetTime", t, t)
                if stepper.line_inputs is not None:
                    stepper.set_line_inputs(t)

            super().__init__(
                nx=info.n_states, nz=info.n_event_indicators,
                get_x=call("fmi2GetContinuousStates"), set_x=call("fmi2SetContinuousStates"),
                get_dx=call("fmi2GetDerivatives"), get_z=call("fmi2GetEventIndicators"),
                get_nominals=call("fmi2GetNominalsOfContinuousStates"), set_time=set_time,
                input=None, startTime=t0_s, relativeTolerance=stepper.relative_tolerance,
                maxNumSteps=MAX_SOLVER_STEPS)

        # CVode's callbacks: a failed FMU call stops the integration (a negative return),
        # and the failure is raised after CVode returns
        def f(self, t, y, ydot, user_data):
            self.n_rhs += 1
            try:
                self.set_time(t)
                if self.discrete:
                    np.ctypeslib.as_array(NV_DATA_S(ydot), (self.nx,))[:] = 0.0
                else:
                    self.set_x(NV_DATA_S(y), self.nx)
                    self.get_dx(NV_DATA_S(ydot), self.nx)
                return 0
            except _CallFailed as exc:
                if exc.function == "fmi2GetDerivatives" and exc.status == FMI2_DISCARD:
                    # FMI 2.0: the FMU cannot evaluate at this trial point (outside its
                    # domain): a recoverable error, CVode retries with a smaller step
                    self.discarded = exc
                    self.n_discards += 1
                    return 1
                self.failure = exc
                return -1

        def g(self, t, y, gout, user_data):
            try:
                self.set_time(t)
                if not self.discrete:
                    self.set_x(NV_DATA_S(y), self.nx)
                self.get_z(gout, self.nz)
                return 0
            except _CallFailed as exc:
                self.failure = exc
                return -1

        def step(self, t_s: float, t_stop_s: float,
                 after_each: Callable[[float], bool] | None = None) -> tuple[bool, float]:
            """Integrate from the current point to ``t_stop_s`` or the first root before it;
            the FMU is left at the point reached. Returns (root found, time reached).

            ``after_each(t_s) -> stop``: called with the FMU at each of CVode's own steps
            (and at the point reached), as ``fmi2CompletedIntegratorStep`` must be; a true
            return stops the integration there (the FMU asks for an event or to end).
            """
            set_stop_time(self.cvode_mem, t_stop_s)
            tret = sunrealtype(0.0)
            mode = CV_NORMAL if after_each is None else cv_one_step
            while True:
                flag = CVode(self.cvode_mem, t_stop_s, self.x, ctypes.byref(tret), mode)
                if flag < 0:
                    if self.failure is not None:
                        failure, self.failure = self.failure, None
                        raise failure
                    code, func, _file, msg = self.error_info or (flag, "CVode", "", "")
                    why = ""
                    if self.discarded is not None:  # the retries CVode gave up on
                        why = (f" after fmi2GetDerivatives returned fmi2Discard, last at "
                               f"t={self.discarded.t_s!r} s")
                    raise _CallFailed(SOLVER_NAME, t_s,
                                      f" integrating from t={t_s!r} s to {t_stop_s!r} s"
                                      f"{why}: {func}: {msg} (flag {flag})", None)
                self.discarded = None
                self.set_time(tret.value)
                if not self.discrete:
                    self.set_x(self.px, self.nx)
                done = flag == CV_ROOT_RETURN or tret.value >= t_stop_s
                if after_each is None or after_each(tret.value) or done:
                    break
            if flag == CV_ROOT_RETURN:
                roots = np.zeros(self.nz, dtype=np.int32)
                CVodeGetRootInfo(self.cvode_mem, np.ctypeslib.as_ctypes(roots))
            return flag == CV_ROOT_RETURN, tret.value

        def reset(self, t_s: float) -> None:
            if not self.discrete:
                self.get_x(self.px, self.nx)
                self.get_nominals(self.pabstol, self.nx)
                self.npabstol *= self.reltol
                # CVode keeps a copy of the absolute tolerances: give it the new ones
                # (fmpy's reset changes only its own vector, so a changed nominal was ignored)
                CVodeSVtolerances(self.cvode_mem, self.reltol, self.abstol)
            CVodeReInit(self.cvode_mem, t_s, self.x)

        def free(self) -> None:
            """Free CVode's memory, its linear solver, matrix, vectors and context: fmpy's
            CVodeSolver frees only the first, leaving 2 kB per instance and run."""
            if self.cvode_mem is None:
                return
            CVodeFree(ctypes.byref(ctypes.c_void_p(self.cvode_mem)))
            self.cvode_mem = None  # fmpy's __del__ then frees nothing
            free_linear_solver(self.LS)
            destroy_matrix(self.A)
            N_VDestroy_Serial(self.x)
            N_VDestroy_Serial(self.abstol)
            free_context(ctypes.byref(self.sunctx))

    return _Integrator


class ModelExchangeStepper:
    """Steps one instantiated model-exchange FMU over communication steps.

    Parameters
    ----------
    fmu : fmpy.fmi2.FMU2Model
        Instantiated, before ``fmi2ExitInitializationMode``.
    info : ModelExchangeInfo
    relative_tolerance : float
        CVode's relative tolerance (> 0).
    fail : callable
        ``fail(function, t_s, detail, status) -> Exception``: the master's error for a failed
        call of this component (naming the status, when not None, after the detail).
    stop_time_s : float or None
        The stop time given to ``fmi2SetupExperiment``: the model's time is never set past
        it (FMI 2.0 has the FMU return fmi2Error then), not by the rounding error of the last
        step's ``t_s + h_s`` nor for a time event a rounding error after it.
    """

    def __init__(self, fmu: Any, info: ModelExchangeInfo, relative_tolerance: float,
                 fail: Callable[[str, float | None, str, int | None], Exception],
                 stop_time_s: float | None = None) -> None:
        self.fmu = fmu
        self.info = info
        self.relative_tolerance = float(relative_tolerance)
        self._fail = fail
        self.stop_time_s = math.inf if stop_time_s is None else float(stop_time_s)
        self._functions = fmu._functions
        self._c = fmu.component
        self.mode = "initialization"
        self.t_s = 0.0
        self.next_event_s: float | None = None
        self.terminated = False
        self.terminated_at_s: float | None = None
        """When the FMU asked to end the simulation (an event inside a step, or its start)."""
        self._solver = None
        self.line_inputs: tuple[Any, int, Any, Any, Any] | None = None
        """Interpolated inputs over the current step: (value references, n, values at its
        start, derivatives, values now), or None when every input is held."""
        self._line_t0_s = 0.0
        self._real_set: tuple[Any, Any] | None = None  # the last fmi2SetReal's (vrs, values)
        self._line_positions: list[int] | None = None
        self._inputs_moved = False  # interpolated inputs left their set values in the step
        self.counts = {"state_events": 0, "time_events": 0, "step_events": 0,
                       "input_events": 0, "integrator_restarts": 0,
                       "completed_integrator_steps": 0}

    # FMI calls -------------------------------------------------------------------------
    def raw(self, function: str, t_s: float | None, *args: Any) -> None:
        """Call an FMI function of the instance; a status above fmi2Warning raises."""
        status = self._functions[function](self._c, *args)
        if status > 1:
            raise _CallFailed(function, t_s, "", status)

    def _error(self, exc: _CallFailed) -> Exception:
        return self._fail(exc.function, exc.t_s, exc.detail, exc.status)

    def setter(self, function: str) -> Callable[..., int]:
        """The ``fmi2Set*`` the stepping loops call for one value type: unchanged values are
        not set again; changed ones are set in event mode (entered here; the event iteration
        follows in :meth:`do_step`)."""
        raw = self._functions[function]
        last: list[bytes | None] = [None]
        real = function == "fmi2SetReal"

        def set_values(c: Any, vrs: Any, n: int, vals: Any) -> int:
            now = bytes(vals)
            if real:
                self._real_set = (vrs, vals)
                if self._inputs_moved:  # the FMU's inputs are the lines' ends, not these
                    last[0] = None
                    self._inputs_moved = False
            if now == last[0]:
                return 0
            if self.mode == "continuous-time":
                self._call_checked("fmi2EnterEventMode", self.t_s)
                self.mode = "event"
                self.counts["input_events"] += 1
            status = raw(c, vrs, n, vals)
            if status <= 1:
                last[0] = now
            return status

        return set_values

    def set_real_input_derivatives(self, c: Any, vrs: Any, n: int, orders: Any,
                                   values: Any) -> int:
        """Called as ``fmi2SetRealInputDerivatives`` after the step's ``fmi2SetReal``: the
        inputs ``vrs`` follow ``value + values[j] * (t - t_k)`` over the step from ``t_k``
        (first derivatives only). Returns 0 (fmi2OK); a value reference the master did not
        set raises."""
        del c, orders  # the master sets first derivatives only
        set_vrs, set_values = self._real_set
        if self._line_positions is None:
            where = {int(vr): i for i, vr in enumerate(set_vrs)}
            self._line_positions = [where[int(vr)] for vr in vrs]
            self.line_inputs = (vrs, n, (ctypes.c_double * n)(), values,
                                (ctypes.c_double * n)())
        _vrs, _n, base, _d, _now = self.line_inputs
        for j, i in enumerate(self._line_positions):
            base[j] = set_values[i]
        self._line_t0_s = self.t_s
        return 0

    def set_line_inputs(self, t_s: float) -> None:
        """Set the interpolated inputs to their lines' values at ``t_s``."""
        vrs, n, base, derivatives, now = self.line_inputs
        dt = t_s - self._line_t0_s
        for j in range(n):
            now[j] = base[j] + derivatives[j] * dt
        self.raw("fmi2SetReal", t_s, vrs, n, now)
        self._inputs_moved = True

    def _call_checked(self, function: str, t_s: float | None, *args: Any) -> None:
        try:
            self.raw(function, t_s, *args)
        except _CallFailed as exc:
            raise self._error(exc) from None

    # modes -----------------------------------------------------------------------------
    def start(self, t0_s: float) -> None:
        """After ``fmi2ExitInitializationMode``: the initial event iteration, continuous-time
        mode, and the integrator at ``t0_s``."""
        self.t_s = float(t0_s)
        self.mode = "event"
        try:
            self._event_iteration(self.t_s)
        except _CallFailed as exc:
            raise self._error(exc) from None
        if self.terminated:
            raise self._fail("fmi2NewDiscreteStates", self.t_s,
                             " (the FMU asked to terminate in its initial event iteration)",
                             None)

    def _event_iteration(self, t_s: float) -> None:
        """In event mode: fmi2NewDiscreteStates until converged, then continuous-time mode
        and an integrator restart (states may have jumped)."""
        info = fmi2_event_info()
        for _ in range(MAX_EVENT_ITERATIONS):
            self.raw("fmi2NewDiscreteStates", t_s, ctypes.byref(info))
            if info.terminateSimulation:
                self.terminated, self.terminated_at_s = True, t_s
                return
            if not info.newDiscreteStatesNeeded:
                break
        else:
            raise _CallFailed("fmi2NewDiscreteStates", t_s,
                              f" (still needing new discrete states after "
                              f"{MAX_EVENT_ITERATIONS} calls)", None)
        self.next_event_s = float(info.nextEventTime) if info.nextEventTimeDefined else None
        if self.next_event_s is not None and self.next_event_s < t_s - _time_tolerance_s(t_s):
            raise _CallFailed("fmi2NewDiscreteStates", t_s,
                              f" (nextEventTime={self.next_event_s!r} s is before the current "
                              f"time: FMI 2.0 asks for a time event not yet reached)", None)
        self.raw("fmi2EnterContinuousTimeMode", t_s)
        self.mode = "continuous-time"
        self._restart(t_s)

    def _restart(self, t_s: float) -> None:
        if self._solver is None:
            self._solver = _solver_class()(self, t_s)
        else:
            self._solver.reset(t_s)
            self.counts["integrator_restarts"] += 1

    # stepping --------------------------------------------------------------------------
    def do_step(self, c: Any, t_s: float, h_s: float, no_prior: int) -> int:
        """Integrate from ``t_s`` to ``t_s + h_s``; 0 (fmi2OK), or fmi2Discard when the FMU
        ended the simulation (:attr:`terminated`). Failures raise the master's error."""
        try:
            return self._step(t_s, min(t_s + h_s, self.stop_time_s))
        except _CallFailed as exc:
            raise self._error(exc) from None

    def _step(self, t_s: float, t_end_s: float) -> int:
        # the model's time is t_s, or a rounding error past it when a time event just past
        # the previous step's end was handled at its own time: time never goes back
        t_now = max(t_s, self.t_s)
        if self.mode == "event":  # an input changed at t_s
            self._event_iteration(t_now)
            if self.terminated:
                return FMI2_DISCARD
        solver = self._solver
        completed = self.info.needs_completed_integrator_step
        flags = (ctypes.c_int(), ctypes.c_int())
        refs = (ctypes.byref(flags[0]), ctypes.byref(flags[1]))

        def completed_step(t: float) -> bool:
            self.counts["completed_integrator_steps"] += 1
            self.raw("fmi2CompletedIntegratorStep", t, 1, *refs)
            return bool(flags[0].value or flags[1].value)

        end_tol = _time_tolerance_s(t_end_s)
        at_once = 0  # time events in a row without integrating (nextEventTime not advancing)
        while True:
            nxt = self.next_event_s
            t_stop = t_end_s if nxt is None or nxt >= t_end_s - end_tol else nxt
            state_event = step_event = False
            if t_stop > t_now + _time_tolerance_s(t_now):
                at_once = 0
                if completed:  # after every step of the integrator (FMI 2.0, 3.2.2)
                    flags[0].value = flags[1].value = 0
                    state_event, t_now = solver.step(t_now, t_stop, completed_step)
                    if flags[1].value:
                        self.terminated, self.terminated_at_s = True, t_now
                        return FMI2_DISCARD
                    step_event = bool(flags[0].value)
                else:
                    state_event, t_now = solver.step(t_now, t_stop)
            else:  # a time event at the time reached: nothing to integrate before it
                at_once += 1
                if at_once > MAX_EVENT_ITERATIONS:
                    raise _CallFailed("fmi2NewDiscreteStates", t_now,
                                      f" (nextEventTime={nxt!r} s, the current time, after "
                                      f"{MAX_EVENT_ITERATIONS} time events at it)", None)
            time_event = nxt is not None and nxt <= t_now + _time_tolerance_s(t_now)
            if time_event and min(nxt, self.stop_time_s) > t_now:
                # FMI 2.0: event mode at time = nextEventTime. One a rounding error past the
                # step's end (an event time computed as n * period) is handled there at its
                # own time: a model comparing its time with nextEventTime would not see it
                # at the end, and ask for it again, too close ahead for CVode to start.
                t_now = min(nxt, self.stop_time_s)
                solver.set_time(t_now)
            if state_event or time_event or step_event:
                self.counts["state_events"] += state_event
                self.counts["time_events"] += time_event
                self.counts["step_events"] += step_event
                self.raw("fmi2EnterEventMode", t_now)
                self.mode = "event"
                self._event_iteration(t_now)
                if self.terminated:
                    return FMI2_DISCARD
            if t_now >= t_end_s - end_tol:
                break
        self.t_s = t_now
        return 0

    def close(self) -> None:
        """Free the integrator (the FMU instance is the master's to free)."""
        if self._solver is not None:
            self._solver.free()

    def summary(self) -> dict[str, Any]:
        """What ``metrics.json`` says of the integration."""
        return {"solver": SOLVER_NAME, "relative_tolerance": self.relative_tolerance,
                "n_states": self.info.n_states,
                "n_event_indicators": self.info.n_event_indicators,
                "rhs_evaluations": self._solver.n_rhs if self._solver is not None else 0,
                "derivative_discards": (self._solver.n_discards if self._solver is not None
                                        else 0),

                **self.counts}


def fmi2_event_info():
    from fmpy.fmi2 import fmi2EventInfo

    return fmi2EventInfo()
