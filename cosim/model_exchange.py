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
MAX_LOOP_ITERATIONS = 50
"""Newton iterations of an algebraic loop in a group before it is reported as not solved."""
LOOP_TOLERANCE = 1e-10
"""An algebraic loop is solved when each torn value's residual is at the rounding level
(``LOOP_ROUNDING`` times 1 + the larger of the value's magnitude and the largest value the
group's links pass), or at most this times that and no longer shrinking (an FMU whose
outputs are computed to less than full precision)."""
LOOP_ROUNDING = 1e-14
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
    output_inputs: tuple[tuple[str, tuple[str, ...] | None], ...] = ()
    """Per output, the inputs its value depends on (``<ModelStructure><Outputs>``
    dependencies): () for none (a state, or dependencies naming no input), None when the
    model description does not say (FMI 2.0: then it depends on every input)."""

    def inputs_of(self, output: str) -> tuple[str, ...] | None:
        """The inputs ``output`` depends on (None: every input, undeclared)."""
        return dict(self.output_inputs).get(output)


class _CallFailed(Exception):
    def __init__(self, function: str, t_s: float | None, detail: str, status: int | None,
                 member: int = 0):
        super().__init__(function)
        self.function, self.t_s, self.detail, self.status = function, t_s, detail, status
        self.member = member  # which FMU of the stepper (0: the only one, or a group's first)


def same_value(a: Any, b: Any) -> bool:
    """``a == b``, with NaN the same as NaN (a value passed on again unchanged)."""
    return a == b or (a != a and b is not None and b != b)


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
            self.t_set_s = t0_s  # the model's time: what a failed call is reported at

            def call(function):
                return stepper.vector_function(function, lambda: self.t_set_s)

            def set_time(t):
                self.t_set_s = t
                stepper.set_time(t)
                if stepper.line_members:
                    stepper.set_line_inputs(t)

            super().__init__(
                nx=stepper.n_states, nz=stepper.n_event_indicators,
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
                    if self.stepper.links:
                        self.stepper.pass_links(t, continuous_only=True)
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
                if self.stepper.links:
                    self.stepper.pass_links(t, continuous_only=True)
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
                    why, member = "", 0
                    if self.discarded is not None:  # the retries CVode gave up on
                        why = (f" after fmi2GetDerivatives returned fmi2Discard, last at "
                               f"t={self.discarded.t_s!r} s")
                        member = self.discarded.member  # a group's: the one that discarded
                    names = [m.name for m in self.stepper.members]
                    whose = f" (the integrator of group {names})" if len(names) > 1 else ""
                    raise _CallFailed(SOLVER_NAME, t_s,
                                      f"{whose} integrating from t={t_s!r} s to {t_stop_s!r} s"
                                      f"{why}: {func}: {msg} (flag {flag})", None, member)
                self.discarded = None
                self.set_time(tret.value)
                if not self.discrete:
                    self.set_x(self.px, self.nx)
                if self.stepper.links:
                    self.stepper.pass_links(tret.value, continuous_only=True)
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


@dataclass
class _Member:
    """One FMU of a stepper: its raw functions and where its states and event indicators
    are in the integrator's vectors."""

    name: str
    fmu: Any
    info: ModelExchangeInfo
    fail: Callable[[str, float | None, str, int | None], Exception]
    x_offset: int = 0
    z_offset: int = 0

    def __post_init__(self) -> None:
        self.functions = self.fmu._functions
        self.c = self.fmu.component
        self.line_inputs: tuple[Any, int, Any, Any, Any] | None = None
        """Interpolated inputs over the current step: (value references, n, values at its
        start, derivatives, values now), or None when every input is held."""
        self.line_t0_s = 0.0
        self.real_set: tuple[Any, Any] | None = None  # the last fmi2SetReal's (vrs, values)
        self.line_positions: list[int] | None = None
        self.inputs_moved = False  # interpolated inputs left their set values in the step


@dataclass(frozen=True)
class Link:
    """A connection inside a group: ``source`` member's output to ``target`` member's input.

    ``continuous``: a continuous Real, passed wherever the integrator evaluates the group;
    the others are passed in event mode only (discrete variables change only at events).
    ``factor`` / ``offset``: the connection's unit conversion (``value -> factor * value +
    offset``). ``tear``: the link closes an algebraic loop; its target's value is solved for
    (:meth:`ModelExchangeStepper.pass_links`). ``name``: the connection, as errors name it.
    """

    source: int
    source_vr: int
    target: int
    target_vr: int
    vtype: str
    continuous: bool
    factor: float = 1.0
    offset: float = 0.0
    tear: bool = False
    name: str = ""


class ModelExchangeStepper:
    """Steps one instantiated model-exchange FMU, or a group of them as one system
    (:meth:`group`), over communication steps.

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
                 stop_time_s: float | None = None, *, name: str = "",
                 more: tuple[tuple[str, Any, ModelExchangeInfo, Callable], ...] = (),
                 links: tuple[Link, ...] = ()) -> None:
        self.members = [_Member(name, fmu, info, fail)]
        for other in more:
            self.members.append(_Member(*other))
        x_offset = z_offset = 0
        for m in self.members:
            m.x_offset, m.z_offset = x_offset, z_offset
            x_offset += m.info.n_states
            z_offset += m.info.n_event_indicators
        self.n_states, self.n_event_indicators = x_offset, z_offset
        self.links = tuple(links)
        self._link_last: list[Any] = [None] * len(self.links)  # the value each link set last
        self._calls = self._link_calls()
        self._tears = [i for i, link in enumerate(self.links) if link.tear]
        self.loop_counts = {"solves": 0, "newton_iterations": 0, "jacobians": 0}
        self._loop_jacobian: np.ndarray | None = None
        self._loop_solution: tuple[np.ndarray, np.ndarray] | None = None
        """The torn values of the last solution and their residual."""
        # a loop's failure names its torn connections and the first one's target
        self._loop_failure = (
            "the algebraic loop torn at " + ", ".join(self.links[i].name for i in self._tears),
            self.links[self._tears[0]].target if self._tears else 0)
        self.terminated_by: str = name
        """The member that ended the simulation (a group's: any of them)."""
        self._event_order = _event_order(len(self.members), self.links)
        self._has_discrete_links = any(not link.continuous for link in self.links)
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
        self._next_event_member = 0  # the member whose nextEventTime is next_event_s
        self.terminated = False
        self.terminated_at_s: float | None = None
        """When the FMU asked to end the simulation (an event inside a step, or its start)."""
        self._solver = None
        self.line_members: list[int] = []  # the members with interpolated inputs
        self.counts = {"state_events": 0, "time_events": 0, "step_events": 0,
                       "input_events": 0, "integrator_restarts": 0,
                       "completed_integrator_steps": 0}

    @classmethod
    def group(cls, members: list[tuple[str, Any, ModelExchangeInfo, Callable]],
              links: tuple[Link, ...], relative_tolerance: float,
              stop_time_s: float | None = None) -> ModelExchangeStepper:
        """A stepper that integrates several model-exchange FMUs as one system.

        Parameters
        ----------
        members : list of (name, fmu, info, fail)
            The FMUs, instantiated, before ``fmi2ExitInitializationMode``; ``fail`` as for
            one FMU (each member's errors name it).
        links : tuple of Link
            Their connections to each other, in an order in which each link's source output
            is known when it is passed (sources whose outputs depend on inputs after the
            links that set those inputs): no algebraic loop.
        relative_tolerance, stop_time_s
            As for one FMU.
        """
        (name, fmu, info, fail), *more = members
        return cls(fmu, info, relative_tolerance, fail, stop_time_s, name=name,
                   more=tuple(more), links=links)

    # FMI calls -------------------------------------------------------------------------
    def raw(self, function: str, t_s: float | None, *args: Any, member: int = 0) -> None:
        """Call an FMI function of an instance; a status above fmi2Warning raises."""
        m = self.members[member]
        status = m.functions[function](m.c, *args)
        if status > 1:
            raise _CallFailed(function, t_s, "", status, member)

    def _all(self, function: str, t_s: float, *args: Any) -> None:
        """Call ``function`` of every member."""
        for j, m in enumerate(self.members):
            status = m.functions[function](m.c, *args)
            if status > 1:
                raise _CallFailed(function, t_s, "", status, j)

    def _error(self, exc: _CallFailed) -> Exception:
        return self.members[exc.member].fail(exc.function, exc.t_s, exc.detail, exc.status)

    def set_time(self, t_s: float) -> None:
        """``fmi2SetTime`` of every member."""
        self._all("fmi2SetTime", t_s, t_s)

    def vector_function(self, function: str, now: Callable[[], float]) -> Callable[[Any, int],
                                                                                     None]:
        """``function(pointer, n)`` over the integrator's vector of all members' states (or
        nominals, derivatives; event indicators for fmi2GetEventIndicators): each member is
        called with its slice. ``now()`` is the time a failure is reported at."""
        indicators = function == "fmi2GetEventIndicators"
        if len(self.members) == 1:
            m = self.members[0]
            fn, c = m.functions[function], m.c

            def single(p: Any, n: int) -> None:
                status = fn(c, p, n)
                if status > 1:
                    raise _CallFailed(function, now(), "", status)

            return single
        parts = [(j, m.functions[function], m.c,
                  m.z_offset if indicators else m.x_offset,
                  m.info.n_event_indicators if indicators else m.info.n_states)
                 for j, m in enumerate(self.members)]
        parts = [part for part in parts if part[4]]

        parts = [(j, fn, c, 8 * offset, count) for j, fn, c, offset, count in parts]
        byref = ctypes.byref

        def sliced(p: Any, n: int) -> None:
            del n
            first = p.contents  # the vector's first element; each slice is an offset of it
            for j, fn, c, offset_bytes, count in parts:
                status = fn(c, byref(first, offset_bytes), count)
                if status > 1:
                    raise _CallFailed(function, now(), "", status, j)

        return sliced

    def _link_calls(self) -> list[tuple]:
        """Per link, what passing it calls: (link, get, source component, source vr,
        set, target component, target vr, value); built once."""
        calls = []
        for link in self.links:
            src, dst = self.members[link.source], self.members[link.target]
            value = {"Real": ctypes.c_double, "Integer": ctypes.c_int,
                     "Boolean": ctypes.c_int}[link.vtype]()
            calls.append((link, src.functions[f"fmi2Get{link.vtype}"], src.c,
                          ctypes.byref(ctypes.c_uint(link.source_vr)),
                          dst.functions[f"fmi2Set{link.vtype}"], dst.c,
                          ctypes.byref(ctypes.c_uint(link.target_vr)), value))
        return calls

    def _link_source_value(self, i: int, t_s: float) -> float | int:
        """The value link ``i`` passes now: its source output, unit-converted."""
        link, get, c, vr, _set, _c, _vr, value = self._calls[i]
        status = get(c, vr, 1, ctypes.byref(value))
        if status > 1:
            raise _CallFailed(f"fmi2Get{link.vtype}", t_s, "", status, link.source)
        v = value.value
        return link.factor * v + link.offset if link.vtype == "Real" else v

    def _discrete_links_changed(self, t_s: float) -> bool:
        """Whether a link that is passed in event mode only (into a discrete input, or of a
        discrete output) has a new value at this communication point."""
        return any(not same_value(self._link_source_value(i, t_s), self._link_last[i])
                   for i, link in enumerate(self.links) if not link.continuous)

    def pass_links(self, t_s: float, continuous_only: bool, source: int | None = None) -> bool:
        """Pass the group's links in their order: each source output read and, when it
        differs from what the link set last, set on its target. ``continuous_only``: the
        continuous Real links only (continuous-time mode); ``source``: only the links from
        that member. Returns whether any value changed."""
        if self._tears:
            return self._solve_loops(t_s, continuous_only)
        return self._pass(t_s, continuous_only, source)

    def _pass(self, t_s: float, continuous_only: bool, source: int | None = None) -> bool:
        """One pass over the links that are not torn (see :meth:`pass_links`)."""
        changed = False
        last = self._link_last
        for i, (link, _g, _c, _vr, set_, c, vr, value) in enumerate(self._calls):
            if link.tear or (continuous_only and not link.continuous):
                continue
            if source is not None and link.source != source:
                continue
            v = self._link_source_value(i, t_s)
            if same_value(v, last[i]):
                continue
            value.value = v
            status = set_(c, vr, 1, ctypes.byref(value))
            if status > 1:
                raise _CallFailed(f"fmi2Set{link.vtype}", t_s, "", status, link.target)
            last[i] = v
            changed = True
        return changed

    def _set_link(self, i: int, v: float, t_s: float) -> None:
        link, _g, _c, _vr, set_, c, vr, value = self._calls[i]
        value.value = v
        status = set_(c, vr, 1, ctypes.byref(value))
        if status > 1:
            raise _CallFailed(f"fmi2Set{link.vtype}", t_s, "", status, link.target)
        self._link_last[i] = v

    def _solve_loops(self, t_s: float, continuous_only: bool) -> bool:
        """Pass the links with the algebraic loops solved: the torn links' target values
        ``tau`` such that, with them set and the other links passed in their order, each torn
        link's source gives its own ``tau`` back. Newton's method with a forward-difference
        Jacobian, from the values of the last solution. Returns whether any link's value
        changed.

        When the last solution gives its own residual again (nothing the loop depends on
        changed), it stands: a Newton step from it would move it only by the residual's
        rounding noise, and the event iteration would count that as a change every round."""
        tears = self._tears
        before = list(self._link_last)

        def residual(tau: np.ndarray) -> np.ndarray:
            for i, v in zip(tears, tau, strict=True):
                self._set_link(i, float(v), t_s)
            self._pass(t_s, continuous_only)
            return np.array([self._link_source_value(i, t_s) for i in tears]) - tau

        tau = np.array([self._link_last[i] if self._link_last[i] is not None
                        else self._link_source_value(i, t_s) for i in tears], dtype=float)
        self.loop_counts["solves"] += 1
        function, member = self._loop_failure
        jac = self._loop_jacobian  # the last solve's: a linear loop's is constant
        last = self._loop_solution
        previous = math.inf
        for iteration in range(MAX_LOOP_ITERATIONS):
            r = residual(tau)
            # the rounding level of a residual is set by the largest values it is computed
            # from (a force from two positions 1e5 m from the origin carries their noise),
            # not by the torn value alone
            magnitude = max((abs(v) for v in self._link_last
                             if v is not None and math.isfinite(v)), default=0.0)
            scale = 1.0 + np.maximum(np.abs(tau), magnitude)
            size = float(np.max(np.abs(r) / scale))
            # a noisy residual below the tolerance that stops shrinking is as good as it gets
            if size <= LOOP_ROUNDING or (size <= LOOP_TOLERANCE and size > 0.5 * previous):
                break
            if (iteration == 0 and last is not None and np.array_equal(tau, last[0])
                    and np.array_equal(r, last[1])):
                break  # the last solution, with the same residual: unchanged
            self.loop_counts["newton_iterations"] += 1
            if jac is None or size > 0.1 * previous:  # none yet, or Newton is slow with it
                self.loop_counts["jacobians"] += 1
                jac = np.empty((len(tears), len(tears)))
                for j in range(len(tears)):
                    delta = 1e-7 * (1.0 + abs(tau[j]))
                    probe = tau.copy()
                    probe[j] += delta
                    jac[:, j] = (residual(probe) - r) / delta
            previous = size
            try:
                tau = tau - np.linalg.solve(jac, r)
            except np.linalg.LinAlgError:
                raise _CallFailed(function, t_s, " (its Jacobian is singular: the loop has no "
                                  "unique solution)", None, member) from None
            if not np.all(np.isfinite(tau)):
                raise _CallFailed(function, t_s, f" (Newton's method diverged: "
                                  f"{tau.tolist()})", None, member)
        else:
            raise _CallFailed(function, t_s, f" (not solved in {MAX_LOOP_ITERATIONS} Newton "
                              f"iterations; residual {r.tolist()})", None, member)
        self._loop_jacobian = jac
        self._loop_solution = (tau, r)
        return any(not same_value(a, b) for a, b in zip(self._link_last, before, strict=True))

    def _enter_event_mode(self, t_s: float) -> None:
        self._all("fmi2EnterEventMode", t_s)
        self.mode = "event"

    def setter(self, function: str, member: int = 0) -> Callable[..., int]:
        """The ``fmi2Set*`` the stepping loops call for one value type of one member:
        unchanged values are not set again; changed ones are set in event mode (entered
        here, for every member; the event iteration follows in :meth:`do_step`)."""
        raw = self.members[member].functions[function]
        last: list[bytes | None] = [None]
        real = function == "fmi2SetReal"

        m = self.members[member]

        def set_values(c: Any, vrs: Any, n: int, vals: Any) -> int:
            now = bytes(vals)
            if real:
                m.real_set = (vrs, vals)
                if m.inputs_moved:  # the FMU's inputs are the lines' ends, not these
                    last[0] = None
                    m.inputs_moved = False
            if now == last[0]:
                return 0
            if self.mode == "continuous-time":
                try:
                    self._enter_event_mode(self.t_s)
                except _CallFailed as exc:
                    raise self._error(exc) from None
                self.counts["input_events"] += 1
            status = raw(c, vrs, n, vals)
            if status <= 1:
                last[0] = now
            return status

        return set_values

    def set_real_input_derivatives(self, c: Any, vrs: Any, n: int, orders: Any,
                                   values: Any, member: int = 0) -> int:
        """Called as ``fmi2SetRealInputDerivatives`` of ``member`` after the step's
        ``fmi2SetReal``: the inputs ``vrs`` follow ``value + values[j] * (t - t_k)`` over the
        step from ``t_k`` (first derivatives only). Returns 0 (fmi2OK); a value reference the
        master did not set raises."""
        del c, orders  # the master sets first derivatives only
        m = self.members[member]
        set_vrs, set_values = m.real_set
        if m.line_positions is None:
            where = {int(vr): i for i, vr in enumerate(set_vrs)}
            m.line_positions = [where[int(vr)] for vr in vrs]
            m.line_inputs = (vrs, n, (ctypes.c_double * n)(), values,
                             (ctypes.c_double * n)())
            self.line_members.append(member)
        _vrs, _n, base, _d, _now = m.line_inputs
        for j, i in enumerate(m.line_positions):
            base[j] = set_values[i]
        m.line_t0_s = self.t_s
        return 0

    def set_line_inputs(self, t_s: float) -> None:
        """Set the interpolated inputs to their lines' values at ``t_s``."""
        for member in self.line_members:
            m = self.members[member]
            vrs, n, base, derivatives, now = m.line_inputs
            dt = t_s - m.line_t0_s
            for j in range(n):
                now[j] = base[j] + derivatives[j] * dt
            self.raw("fmi2SetReal", t_s, vrs, n, now, member=member)
            m.inputs_moved = True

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
            member = next(m for m in self.members if m.name == self.terminated_by)
            raise member.fail("fmi2NewDiscreteStates", self.t_s,
                              " (the FMU asked to terminate in its initial event iteration)",
                              None)

    def _event_iteration(self, t_s: float) -> None:
        """In event mode: fmi2NewDiscreteStates until converged, then continuous-time mode
        and an integrator restart (states may have jumped).

        A group's members are iterated upstream first (the order of their links), each
        one's links passed right after it, so a member handling an event at this instant
        sees the values its sources took at it; rounds repeat until no link's value
        changes."""
        info = fmi2_event_info()
        next_event: float | None = None
        next_member = 0
        for _ in range(MAX_EVENT_ITERATIONS):
            next_event = None
            changed = False
            for j in self._event_order:
                m = self.members[j]
                for _ in range(MAX_EVENT_ITERATIONS):
                    self.raw("fmi2NewDiscreteStates", t_s, ctypes.byref(info), member=j)
                    if info.terminateSimulation:
                        self.terminated, self.terminated_at_s = True, t_s
                        self.terminated_by = m.name
                        return
                    if not info.newDiscreteStatesNeeded:
                        break
                else:
                    raise _CallFailed("fmi2NewDiscreteStates", t_s,
                                      f" (still needing new discrete states after "
                                      f"{MAX_EVENT_ITERATIONS} calls)", None, j)
                if info.nextEventTimeDefined:
                    t_next = float(info.nextEventTime)
                    if t_next < t_s - _time_tolerance_s(t_s):
                        raise _CallFailed(
                            "fmi2NewDiscreteStates", t_s,
                            f" (nextEventTime={t_next!r} s is before the current time: FMI "
                            f"2.0 asks for a time event not yet reached)", None, j)
                    if next_event is None or t_next < next_event:
                        next_event, next_member = t_next, j
                if self.links:
                    changed |= self.pass_links(t_s, continuous_only=False, source=j)
            if not changed:
                break
        else:
            raise _CallFailed("fmi2NewDiscreteStates", t_s,
                              f" (the group's connections still changing after "
                              f"{MAX_EVENT_ITERATIONS} event iterations)", None)
        self.next_event_s, self._next_event_member = next_event, next_member
        self._all("fmi2EnterContinuousTimeMode", t_s)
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
        if (self.mode == "continuous-time" and self._has_discrete_links
                and self._discrete_links_changed(t_now)):
            # sampled at communication points too, as between components that are not in
            # a group: a continuous output into a discrete input has no event of its own
            self._enter_event_mode(t_now)
            self.counts["input_events"] += 1
        if self.mode == "event":  # an input changed at t_s
            self._event_iteration(t_now)
            if self.terminated:
                return FMI2_DISCARD
        solver = self._solver
        needing = [j for j, m in enumerate(self.members)
                   if m.info.needs_completed_integrator_step]
        completed = bool(needing)
        flags = (ctypes.c_int(), ctypes.c_int())
        refs = (ctypes.byref(flags[0]), ctypes.byref(flags[1]))
        asked = (ctypes.c_int(), ctypes.c_int())  # one member's answer
        asked_refs = (ctypes.byref(asked[0]), ctypes.byref(asked[1]))

        def completed_step(t: float) -> bool:
            self.counts["completed_integrator_steps"] += 1
            if len(needing) == 1:
                self.raw("fmi2CompletedIntegratorStep", t, 1, *refs, member=needing[0])
                if flags[1].value:
                    self.terminated_by = self.members[needing[0]].name
                return bool(flags[0].value or flags[1].value)
            for j in needing:  # a group: every member that needs it; any may ask
                self.raw("fmi2CompletedIntegratorStep", t, 1, *asked_refs, member=j)
                flags[0].value |= asked[0].value
                if asked[1].value and not flags[1].value:
                    flags[1].value = 1
                    self.terminated_by = self.members[j].name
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
                                      f"{MAX_EVENT_ITERATIONS} time events at it)", None,
                                      self._next_event_member)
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
                self._enter_event_mode(t_now)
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
        group = {"components": [m.name for m in self.members],
                 "connections": len(self.links)} if len(self.members) > 1 else {}
        if self._tears:
            group["algebraic_loops"] = {"torn_connections": len(self._tears),
                                        **self.loop_counts}
        return {"solver": SOLVER_NAME, "relative_tolerance": self.relative_tolerance,
                **group,
                "n_states": self.n_states,
                "n_event_indicators": self.n_event_indicators,
                "rhs_evaluations": self._solver.n_rhs if self._solver is not None else 0,
                "derivative_discards": (self._solver.n_discards if self._solver is not None
                                        else 0),
                **self.counts}


def _event_order(n_members: int, links: tuple[Link, ...]) -> list[int]:
    """Member indices with each link's source before its target where the links allow
    (Kahn's algorithm, ties and cycles broken by index)."""
    remaining = list(range(n_members))
    preds = {j: {link.source for link in links if link.target == j and link.source != j}
             for j in remaining}
    order: list[int] = []
    while remaining:
        ready = [j for j in remaining if not preds[j] & set(remaining)]
        pick = ready[0] if ready else remaining[0]
        order.append(pick)
        remaining.remove(pick)
    return order


def fmi2_event_info():
    from fmpy.fmi2 import fmi2EventInfo

    return fmi2EventInfo()
