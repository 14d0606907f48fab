"""Run a system with libcosim (Open Simulation Platform, via ``libcosimpy``) for cross-checks.

Findings about libcosimpy 0.0.6 (see ``tests/cosim/test_master_libcosim.py``):

* libcosim loads the FMU's shared library into *this* process (FMI Library, ``dlopen``), so
  pythonfmu FMUs work: their binary finds the already running Python interpreter. It runs the
  slaves' FMI calls on worker threads; pythonfmu takes the GIL for each call.
* Times are integer nanoseconds; ``CosimExecution.from_step_size(step_ns)`` uses the fixed-step
  algorithm: at every communication point all slaves step in parallel and outputs are
  transferred to inputs after the step, i.e. **Jacobi**: every connection adds one
  communication step. Compare with our master's ``algorithm = "jacobi"``.
* The C API exported by libcosimpy has no per-slave step size (decimation factor), so
  :func:`run_with_libcosim` supports only systems where every component steps at the base
  step; :func:`run_ssp_with_libcosim` lets libcosim read an SSP archive itself, whose
  ``osp:StepSizeHint`` gives each component its own step.
* An FMU refusing a call during libcosim's initialization aborts the process
  (``terminate called after throwing an instance of 'cosim::error'``), not an error return.
* Time-series observers record Real and Integer variables only (no Boolean), sample 0 is the
  value after initialisation. ``CosimObserver.time_series_real_samples`` trims its result by
  counting step numbers equal to 0, which drops a sample whenever step 0 is included; this
  module calls the C function directly and uses the returned count.
* ``CosimExecution.connect_integer_variables`` raises AttributeError (it calls a misspelt
  private attribute); this module calls the underlying C function.
"""

from __future__ import annotations

from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import CosimRuntimeError, CosimValueError
from cosim.master import check_system, component_interface, read_fmu_info
from cosim.system import SystemConfig, load_system


def _samples(observer: Any, slave: int, vr: int, n: int, integer: bool
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimObserver import CosimObserver

    ctype = c_int if integer else c_double
    name = ("cosim_observer_slave_get_integer_samples" if integer
            else "cosim_observer_slave_get_real_samples")
    fn = wrap_function(
        lib=libcosimc(), funcname=name, restype=c_int64,
        argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                  ctype * n, c_int64 * n, c_int64 * n])
    values, steps, times = (ctype * n)(), (c_int64 * n)(), (c_int64 * n)()
    count = fn(observer.ptr(), slave, vr, 0, n, values, steps, times)
    if count < 0:
        raise CosimRuntimeError(f"libcosim: reading samples of slave {slave} vr {vr} failed")
    return (np.array(times[:count], dtype=np.int64), np.array(steps[:count], dtype=np.int64),
            np.array(values[:count], dtype=float))


def run_with_libcosim(system: SystemConfig | str, stop_time_s: float | None = None,
                      quiet: bool = True) -> dict[str, np.ndarray]:
    """Run ``system`` with libcosim's fixed-step (Jacobi) algorithm.

    Parameters
    ----------
    system : SystemConfig or path of a system file
        Every component must step at the base step; ``[[faults]]`` are not supported.
    stop_time_s : float or None
        Overrides the file's stop time.
    quiet : bool
        Limit libcosim's console log to errors.

    Returns
    -------
    dict of str to ndarray
        ``"time_ns"`` (int64, shape (n_steps + 1,)), ``"time_s"`` and one float column per
        recorded Real or Integer signal (Boolean signals are left out: libcosim's time-series
        observer does not record them).
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    if not isinstance(system, SystemConfig):
        system = load_system(system)
    if stop_time_s is not None:
        system = system.with_stop_time(stop_time_s)
    coarse = [c.name for c in system.components if c.step_multiple != 1]
    if coarse:
        raise CosimValueError(f"libcosim cross-check: components {coarse} have their own step "
                              "size; libcosimpy exposes no per-slave step (decimation)")
    if system.faults:
        raise CosimValueError("libcosim cross-check: [[faults]] are not supported")
    infos = {c.name: read_fmu_info(c.fmu_path) for c in system.components}
    plan = check_system(system, infos)
    _refuse_unit_conversions(plan)
    _refuse_uncompared_kinds(system, infos)
    if quiet:
        log_output_level(CosimLogLevel.ERROR)

    step_ns = system.simulation.step_ns
    n_steps = system.simulation.n_steps
    execution = CosimExecution.from_step_size(step_ns)
    slaves: dict[str, int] = {}
    keep_alive = []
    for comp in system.components:
        local = CosimLocalSlave(str(comp.fmu_path), comp.name)
        keep_alive.append(local)
        index = execution.add_local_slave(local)
        if index < 0:
            raise CosimRuntimeError(f"libcosim: cannot add component {comp.name!r}")
        slaves[comp.name] = index

    setters = {"Real": execution.real_initial_value, "Integer": execution.integer_initial_value,
               "Boolean": execution.boolean_initial_value,
               "String": execution.string_initial_value}
    for comp in system.components:
        for name, value in plan.start_values[comp.name].items():
            v = infos[comp.name].variables[name]
            if not setters[v.type](slaves[comp.name], v.value_reference, value):
                raise CosimRuntimeError(f"libcosim: start value {comp.name}.{name} refused")

    def connect_integer(*args: int) -> int:
        # libcosimpy 0.0.6 bug: connect_integer_variables calls a misspelt private attribute
        return execution._CosimExecution__connect_int_variables(
            execution._CosimExecution__ptr, *args)

    connect = {"Real": execution.connect_real_variables, "Integer": connect_integer,
               "Boolean": execution.connect_boolean_variables}
    for c in system.connections:
        src = infos[c.source_component].variables[c.source_variable]
        dst = infos[c.target_component].variables[c.target_variable]
        rc = connect[src.type](slaves[c.source_component], src.value_reference,
                               slaves[c.target_component], dst.value_reference)
        if rc not in (0, True):
            raise CosimRuntimeError(f"libcosim: connecting {c.source} -> {c.target} failed")

    return _observe_and_run(execution, slaves, infos, plan, n_steps, step_ns, keep_alive)


def _observe_and_run(execution: Any, slaves: dict[str, int], infos: dict[str, Any], plan: Any,
                     n_steps: int, step_ns: int, keep_alive: list[Any]) -> dict[str, np.ndarray]:
    """Record the plan's Real and Integer signals with a time-series observer, run to the
    stop time and return the samples (see :func:`run_with_libcosim`)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    observer = CosimObserver.create_time_series(buffer_size=n_steps + 1)
    execution.add_observer(observer)
    recorded = []
    for s in plan.signals:
        comp, var = s.split(".", 1)
        v = infos[comp].variables[var]
        if v.type in ("Real", "Integer"):
            vtype = CosimVariableType.REAL if v.type == "Real" else CosimVariableType.INTEGER
            observer.start_time_series(slaves[comp], v.value_reference, vtype)
            recorded.append((s, slaves[comp], v.value_reference, v.type == "Integer"))

    if not execution.simulate_until(n_steps * step_ns):
        from libcosimpy._internal import get_last_error_message

        raise CosimRuntimeError(f"libcosim: simulation failed: {get_last_error_message()}")

    out: dict[str, np.ndarray] = {}
    time_ns = None
    grid_ns = np.arange(n_steps + 1, dtype=np.int64) * step_ns
    for s, slave, vr, integer in recorded:
        t_ns, _steps, vals = _samples(observer, slave, vr, n_steps + 1, integer)
        if t_ns.size == n_steps + 1:  # sampled at every base step
            if time_ns is None:
                time_ns = t_ns
            elif not np.array_equal(time_ns, t_ns):
                raise CosimRuntimeError(f"libcosim: sample times of {s} differ from the others")
            out[s] = vals
            continue
        # a component with its own, coarser step is sampled at its steps only: each value is
        # held until the next, as our master records it at every base step
        if t_ns.size == 0 or t_ns[0] != 0 or np.any(np.diff(t_ns) <= 0):
            raise CosimRuntimeError(f"libcosim: sample times of {s} do not start at 0 and rise")
        out[s] = vals[np.searchsorted(t_ns, grid_ns, side="right") - 1]
    if time_ns is None:
        time_ns = grid_ns
    execution.stop()
    keep_alive.clear()
    return {"time_ns": time_ns, "time_s": time_ns / 1e9, **out}


def run_ssp_with_libcosim(ssp_path: Path | str, quiet: bool = True) -> dict[str, np.ndarray]:
    """Run an SSP archive (:mod:`cosim.ssp`) as libcosim reads it itself.

    libcosim takes the components, start values, connections, base step and each component's
    own step (``osp:StepSizeHint``) from the archive; we only name the signals to record (from
    the same archive, read by :func:`cosim.ssp.load_ssp`). Unlike :func:`run_with_libcosim`,
    components with their own step size are supported.

    Returns
    -------
    dict of str to ndarray
        As :func:`run_with_libcosim`.
    """
    import tempfile

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from cosim.ssp import load_ssp

    if quiet:
        log_output_level(CosimLogLevel.ERROR)
    with tempfile.TemporaryDirectory(prefix="pipcosim_ssp_") as tmp:
        system = load_ssp(ssp_path, tmp)
        _check_comparable(system)
        infos = {c.name: read_fmu_info(c.fmu_path) for c in system.components}
        plan = check_system(system, infos)
        _refuse_unit_conversions(plan)
        _refuse_uncompared_kinds(system, infos)
        execution = CosimExecution.from_ssp_file(str(Path(ssp_path).resolve()))
        slaves = {c.name: execution.slave_index_from_instance_name(c.name)
                  for c in system.components}
        missing = [name for name, index in slaves.items() if index < 0]
        if missing:
            raise CosimRuntimeError(f"libcosim: components {missing} not found in {ssp_path}")
        return _observe_and_run(execution, slaves, infos, plan, system.simulation.n_steps,
                                system.simulation.step_ns, [])


def _check_comparable(system: SystemConfig) -> None:
    """Refuse the multi-rate cases where libcosim and this master differ by design.

    * libcosim does not shorten a component's last step to end at the stop time (this
      master does): the stop time must be a whole number of every component's steps.
    * libcosim passes a value along a connection only when the producer ends a step at the
      moment the consumer starts one; this master's Jacobi mode gives the consumer the
      producer's outputs of its last completed step. The two agree when one step multiple
      divides the other, and not otherwise (a 3 ms component into a 2 ms one).

    Raises
    ------
    CosimValueError
    """
    sim = system.simulation
    multiple = {c.name: c.step_multiple for c in system.components}
    for c in system.components:
        if sim.n_steps % c.step_multiple:
            raise CosimValueError(
                f"libcosim cross-check: the stop time is not a whole number of component "
                f"{c.name!r}'s steps; libcosim does not shorten its last step, this master "
                f"does, so the two differ there by design")
    for conn in system.connections:
        a, b = multiple[conn.source_component], multiple[conn.target_component]
        if a % b and b % a:
            raise CosimValueError(
                f"libcosim cross-check: {conn.source} (every {a} base steps) -> "
                f"{conn.target} (every {b}): neither step divides the other, where libcosim "
                f"passes the value only when both are at a communication point and this "
                f"master's Jacobi mode passes the producer's last completed step")


def _refuse_uncompared_kinds(system: SystemConfig, infos) -> None:
    """libcosim runs co-simulation FMUs only: a model-exchange component would be compared
    with nothing; FMI 3.0 components are not compared either, nor interpolated inputs."""
    exchange = [c.name for c in system.components
                if component_interface(c, infos[c.name]) == "model-exchange"]
    if exchange:
        raise CosimValueError(f"libcosim cross-check: components {exchange} are model-exchange "
                              f"FMUs, which libcosim does not run (co-simulation only)")
    fmi3 = [c.name for c in system.components if infos[c.name].fmi_version == "3.0"]
    if fmi3:
        raise CosimValueError(f"libcosim cross-check: components {fmi3} are FMI 3.0 FMUs; the "
                              f"cross-check compares FMI 2.0 co-simulation FMUs only")
    interpolating = [c.name for c in system.components if c.input_interpolation != "hold"]
    if interpolating:
        raise CosimValueError(f"libcosim cross-check: components {interpolating} are given input "
                              f"derivatives here (input_interpolation), which libcosim does not "
                              f"set; their inputs would differ")


def _refuse_unit_conversions(plan: Any) -> None:
    """libcosim converts no units: a system that needs a conversion would differ there."""
    if plan.unit_conversions:
        raise CosimValueError(f"libcosim cross-check: connections {sorted(plan.unit_conversions)} "
                              f"convert units here, which libcosim does not")
