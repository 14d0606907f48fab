"""The co-simulation master: any FMI 2.0 FMUs, co-simulation ones run on ``fmpy.fmi2.FMU2Slave``,
model-exchange ones integrated between communication points (:mod:`cosim.model_exchange`).

Stepping semantics (tested in ``tests/cosim/test_master_timing.py``)
--------------------------------------------------------------------
* Integer step counter ``k``; the communication point is ``t_k = k * step_ns`` nanoseconds,
  passed to the FMUs as ``(k * step_ns) / 1e9`` (never accumulated, so no drift).
* A component with step multiple ``m`` is stepped when ``k % m == 0`` with
  ``doStep(t_k, m * step)`` (the last step is shortened to end at the stop time). What it
  outputs after that step belongs to ``t_k+m``: it is recorded from row ``k + m`` on (held
  until its next step ends) and, in Jacobi mode, reaches other components at ``t_k+m``, as in
  libcosim; in Gauss-Seidel mode the components after it in the order get these newest values
  at once (the slow component steps first, the fast ones hold its output over the step).
* Gauss-Seidel (default): components are stepped in a topological order of the connection
  graph (ties in file order). Before its doStep a component's inputs are set from the newest
  outputs of its sources; so a connection from an earlier to a later component adds **zero**
  communication steps (the consumer stepping ``t_k -> t_k+1`` sees the producer's value at
  ``t_k+1``). Connections that close a cycle are "broken" at the edge pointing backwards in the
  order (reported in :attr:`Plan.notes`): along them the consumer sees the value of the previous
  communication point, i.e. **one** step.
* Jacobi (``[simulation] algorithm = "jacobi"``): at each communication point all due inputs are
  set from the outputs at ``t_k``, then all due components step; every connection adds one
  communication step. This is what libcosim's fixed-step algorithm does.
* Initialisation (in FMI initialization mode): every component's outputs are read once from
  its start values, then one pass in stepping order sets each component's inputs from the
  outputs read so far and reads its outputs again; so a connection that closes a cycle, and
  every connection in Jacobi mode, passes its source's initial output.
* Row ``k`` of the results holds every recorded variable as read after all doSteps that end at
  ``t_k`` (row 0: after initialisation). With a record interval of ``r`` base steps the rows
  are ``k = 0, r, 2r, ...`` and the stop time (a last row between two record points).

Fault hook
----------
Each connection carries a tuple of transforms ``transform(k: int, t_s: float, value: float) ->
float`` applied in order between the get and the set. They come from two places:

* the ``transforms`` argument of :func:`run_system`, keyed by a source signal
  ``"comp.var"`` (every connection from it) or by ``"comp.var->comp2.var2"`` (one connection);
* the system's ``[[faults]]``, handed to the fault-injection module ``cosim.faults``, which
  must provide ``build_transforms(faults, system) -> Mapping[str, Sequence[Transform]]`` (same
  keys) and may provide ``build_start_overrides(faults, system) -> Mapping[str, Mapping[str,
  value]]`` (component -> start values/parameters merged over the file's; this is the hook for
  faults on the actuator's CAN link such as ``can_latency``, which map to FMU parameters).
  Without that module, a system with faults is refused.
"""

from __future__ import annotations

import array
import ctypes
import difflib
import gc
import itertools
import shutil
import sys
import tempfile
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

# scipy's LAPACK wrappers load its bundled libgfortran. Loaded for the first time inside a
# pythonfmu FMU's call (the PipController imports scipy.linalg on instantiation) from a worker
# thread, the process aborted at exit, in libgfortran's exit handler (_gfortrani_close_units ->
# free: "free(): corrupted unsorted chunks"), after every result was written: 6 of 6 runs of the
# demo's system in a thread, 0 of 11 with this import first (in any thread, before the FMU).
# tests/cosim/test_master_exit.py.
import scipy.linalg  # noqa: E402, F401, I001

from cosim import pacing
from cosim.errors import CosimRuntimeError, CosimValueError
from cosim.file_versions import FileVersion, file_version
from cosim.fmi3_model import Fmi3Model
from cosim.fmi3_slave import SUPPORTED_TYPES as SUPPORTED_FMI3_TYPES
from cosim.fmi3_slave import Fmi3Slave, fmi3_function_name, fmi3_names
from cosim.groups import (
    check_groups,
    contracted_order,
    group_links,
    internal_connections,
    members_in_order,
)
from cosim.input_lines import InputLines, LineSets, newest_sample_step
from cosim.metrics import configured_metrics, timing_stats_us
from cosim.model_exchange import (
    DEFAULT_RELATIVE_TOLERANCE,
    ModelExchangeInfo,
    ModelExchangeStepper,
    same_value,
)
from cosim.outpaths import check_output_dir
from cosim.results import write_json_atomic, write_results_csv
from cosim.stale import warn_if_stale
from cosim.system import ComponentConfig, SystemConfig, empty_metrics, load_system

Transform = Callable[[int, float, float], float]
TYPES = ("Real", "Integer", "Boolean")
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
FMI2_DISCARD = 2
FMI2_ERROR = 3
FMI2_FATAL = 4
_N_LOG = 10
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


# --------------------------------------------------------------------------- descriptions


@dataclass(frozen=True)
class VariableInfo:
    """What the master needs to know of one model variable.

    ``min`` / ``max`` are the range the model description declares for a Real (float) or
    Integer / Enumeration (int) variable, on the variable or its declared type; None when it
    declares none.
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    min: float | int | None = None
    max: float | int | None = None
    unit: str | None = None
    """The unit the model description gives (on the variable or its declared type)."""
    enumeration: bool = False
    """Declared as an Enumeration (``type`` is then ``"Integer"``, as it is set and got)."""
    bound_error: str | None = None
    """Why a declared ``min`` / ``max`` could not be read (then both are None): refused only
    when the variable is given a start value, so one malformed bound does not refuse the
    whole FMU."""


@dataclass(frozen=True)
class FmuInfo:
    """Model description of one component's FMU (read once per run)."""

    path: Path
    guid: str
    model_identifier: str
    variables: Mapping[str, VariableInfo]
    can_handle_variable_step: bool = True
    """``canHandleVariableCommunicationStepSize``: False forbids a shortened last step."""
    once_per_process: bool = False
    """``canBeInstantiatedOnlyOncePerProcess``: True forbids a second instance in a run."""
    units: Mapping[str, tuple[tuple[int, ...], float, float]] = field(default_factory=dict)
    """``<UnitDefinitions>``: unit name -> (SI base-unit exponents kg m s A K mol cd rad,
    factor, offset), with ``value_SI = factor * value + offset``."""
    co_simulation: bool = True
    """The FMU has a ``<CoSimulation>`` interface (``model_identifier`` etc. are its)."""
    fmi_version: str = "2.0"
    """``"2.0"``, or ``"3.0"`` (through :class:`cosim.fmi3_slave.Fmi3Slave` and
    :class:`cosim.fmi3_model.Fmi3Model`)."""
    model_exchange: ModelExchangeInfo | None = None
    """Its ``<ModelExchange>`` interface, when it has one."""
    can_interpolate_inputs: bool = False
    """``canInterpolateInputs`` of an FMI 2.0 ``<CoSimulation>``: it takes input derivatives
    (``fmi2SetRealInputDerivatives``)."""

    def outputs(self) -> list[str]:
        """Names of the output variables, in model-description order."""
        return [v.name for v in self.variables.values() if v.causality == "output"]

    def recordable_outputs(self) -> list[str]:
        """Names of the output variables the master can record (Real, Integer, Boolean
        scalars), in model-description order: what ``[record]`` defaults to."""
        return [v.name for v in self.variables.values()
                if v.causality == "output" and v.type in TYPES]


_INFO_CACHE: dict[FileVersion, FmuInfo] = {}
_INFO_LOCK = threading.Lock()


def read_fmu_info(path: Path) -> FmuInfo:
    """Read an FMU's model description (no validation: pythonfmu 0.7 FMUs fail it).

    Parsed once per file: a file of the same path, size, modification time, inode and change
    time gives the cached description (a campaign checks each of its scenarios against it; a
    file replaced by one of the same size and time stamps, as ``cp -p`` leaves it, is read
    anew).
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"FMU not found: {path}")
    key = file_version(path)
    with _INFO_LOCK:
        info = _INFO_CACHE.get(key)
    if info is None:
        info = _read_fmu_info(Path(path))
        with _INFO_LOCK:
            _INFO_CACHE[key] = info
    return info if info.path == Path(path) else replace(info, path=Path(path))


def _read_fmu_info(path: Path) -> FmuInfo:
    import fmpy

    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exception subclasses of many kinds
        raise CosimValueError(f"{path}: cannot read the model description: {exc}") from exc
    fmi3 = md.fmiVersion == "3.0"
    if md.fmiVersion not in ("2.0", "3.0") or not (md.coSimulation or md.modelExchange):
        kinds = [k for k, x in (("co-simulation", md.coSimulation),
                                ("model exchange", md.modelExchange)) if x is not None]
        raise CosimValueError(
            f"{path}: expected an FMI 2.0 or 3.0 FMU (co-simulation or model exchange), got "
            f"FMI {md.fmiVersion} ({' and '.join(kinds) or 'no interface'})"
        )
    variables = {}
    for v in md.modelVariables:
        if fmi3:  # handled as FMI 2.0 types; the others are named if a system uses them
            vtype = SUPPORTED_FMI3_TYPES.get(v.type, v.type)
            if getattr(v, "dimensions", None):
                vtype = f"{v.type} array"
        else:
            vtype = "Integer" if v.type == "Enumeration" else v.type
        try:
            low, high = (_declared_bound(v, key, vtype, path) for key in ("min", "max"))
            bound_error = None
        except CosimValueError as exc:  # an error only for a variable that is given a value
            low = high = None
            bound_error = str(exc)
        variables[v.name] = VariableInfo(v.name, int(v.valueReference), vtype,
                                         v.causality or "local", v.variability or "continuous",
                                         low, high, _unit_of(v),
                                         v.type == "Enumeration" and not fmi3, bound_error)
    me = md.modelExchange
    me_info = None if me is None else ModelExchangeInfo(
        me.modelIdentifier, int(md.numberOfContinuousStates or 0),
        int(md.numberOfEventIndicators or 0), bool(me.needsCompletedIntegratorStep),
        bool(me.canBeInstantiatedOnlyOncePerProcess), _output_inputs(md))
    cs = md.coSimulation
    units = {}
    for u in md.unitDefinitions or ():
        b = u.baseUnit
        if b is not None:
            units[u.name] = (tuple(int(getattr(b, k)) for k in _BASE_UNITS), float(b.factor),
                             float(b.offset))
    token = md.instantiationToken if fmi3 else md.guid
    version = "3.0" if fmi3 else "2.0"
    if cs is None:  # model exchange only: the master integrates it at any step
        return FmuInfo(Path(path), token, me.modelIdentifier, variables, True,
                       me_info.once_per_process, units, co_simulation=False,
                       fmi_version=version, model_exchange=me_info)
    if fmi3:  # FMI 3.0 has no canInterpolateInputs (input derivatives are not set)
        return FmuInfo(Path(path), token, cs.modelIdentifier, variables,
                       bool(cs.canHandleVariableCommunicationStepSize),
                       bool(cs.canBeInstantiatedOnlyOncePerProcess), units,
                       co_simulation=True, fmi_version="3.0", model_exchange=me_info)
    return FmuInfo(Path(path), md.guid, cs.modelIdentifier, variables,
                   bool(cs.canHandleVariableCommunicationStepSize),
                   bool(cs.canBeInstantiatedOnlyOncePerProcess), units,
                   model_exchange=me_info,
                   can_interpolate_inputs=bool(cs.canInterpolateInputs))


def _output_inputs(md: Any) -> tuple[tuple[str, tuple[str, ...] | None], ...]:
    """Per output of fmpy's model description ``md``, the inputs it depends on: () for a
    continuous state (its value is the state's) and for dependencies that name no input,
    None when the dependencies are not given (FMI 2.0: every input, then)."""
    states = {d.variable.derivative.name for d in md.derivatives or ()
              if d.variable.derivative is not None}
    out = []
    for o in md.outputs or ():
        name = o.variable.name
        if name in states:
            out.append((name, ()))
        elif o.dependencies is None:
            out.append((name, None))
        else:
            out.append((name, tuple(d.name for d in o.dependencies if d.causality == "input")))
    return tuple(out)


def component_interface(comp: ComponentConfig, info: FmuInfo) -> str:
    """The FMI interface the master uses for ``comp``: the one it names, else co-simulation
    when the FMU has it, else model exchange.

    Raises
    ------
    CosimValueError
        The component names an interface its FMU does not have (or model exchange of an FMI
        3.0 FMU), or gives a ``relative_tolerance`` for a co-simulation FMU.
    """
    has = {"co-simulation": info.co_simulation,
           "model-exchange": info.model_exchange is not None}
    chosen = comp.interface or ("co-simulation" if info.co_simulation else "model-exchange")
    if not has[chosen]:
        available = [k for k, v in has.items() if v]
        raise CosimValueError(f"components.{comp.name}.interface: its FMU has no {chosen} "
                              f"interface; it has {available}")
    if chosen == "co-simulation" and comp.relative_tolerance is not None:
        raise CosimValueError(
            f"components.{comp.name}.relative_tolerance: a co-simulation FMU integrates "
            f"itself; the tolerance is for a model-exchange component (interface = "
            f"\"model-exchange\")")
    return chosen


def once_per_process(comp: ComponentConfig, info: FmuInfo) -> bool:
    """``canBeInstantiatedOnlyOncePerProcess`` of the interface the master runs ``comp``
    with (an FMU with both interfaces declares it per interface)."""
    if component_interface(comp, info) == "model-exchange":
        return info.model_exchange.once_per_process
    return info.once_per_process


_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _unit_of(v: Any) -> str | None:
    """The unit of fmpy's variable ``v``: its own, else its declared type's."""
    unit = getattr(v, "unit", None)
    if unit is None and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or None


def _declared_bound(v: Any, key: str, vtype: str, path: Path) -> float | int | None:
    """The ``min`` or ``max`` (``key``) a model description declares for fmpy's variable
    ``v``: its own, else its declared type's; a number, or None when there is none.

    fmpy keeps the attribute's text. A NaN bound bounds nothing and counts as none.

    Raises
    ------
    CosimValueError
        If the text is not a number of the variable's type.
    """
    text = getattr(v, key, None)
    declared_type = getattr(v, "declaredType", None)
    if text is None and declared_type is not None:
        text = getattr(declared_type, key, None)
    if text is None or vtype not in ("Real", "Integer"):
        return None
    kind = "a number" if vtype == "Real" else "an integer"
    try:
        value = float(text) if vtype == "Real" else int(text)
    except ValueError:
        raise CosimValueError(f"{path}: variable {v.name!r}: {key}={text!r} in the model "
                              f"description is not {kind}") from None
    return None if vtype == "Real" and np.isnan(value) else value


def _unknown_name(name: str, valid: Sequence[str], what: str) -> CosimValueError:
    close = difflib.get_close_matches(name, valid, n=5, cutoff=0.5)
    rest = [v for v in valid if v not in close]
    hint = f"; did you mean {close}?" if close else ""
    return CosimValueError(f"{what}: unknown variable {name!r}{hint} valid names: "
                           f"{close + rest}")


def _lookup(infos: Mapping[str, FmuInfo], signal: str, what: str,
            causalities: Sequence[str] | None = None) -> VariableInfo:
    comp, var = signal.split(".", 1)
    info = infos[comp]
    v = info.variables.get(var)
    if v is None or (causalities is not None and v.causality not in causalities):
        # only for the message: once per lookup, it made checking n signals O(n^2)
        valid = [v.name for v in info.variables.values()
                 if causalities is None or v.causality in causalities]
        kind = f" ({'/'.join(causalities)})" if causalities else ""
        if v is not None:
            raise CosimValueError(f"{what}: {signal!r} has causality {v.causality!r}, expected "
                                  f"{'/'.join(causalities or ())}; valid names{kind}: {valid}")
        raise _unknown_name(var, valid, f"{what} ({comp}{kind})")
    if v.type not in TYPES and v.type != "String":
        fmi3 = (f" (of an FMI 3.0 FMU this master handles scalar "
                f"{', '.join(SUPPORTED_FMI3_TYPES)} variables)" if infos[comp].fmi_version == "3.0"
                else "")
        raise CosimValueError(f"{what}: {signal!r} has unsupported type {v.type}{fmi3}")
    return v


def _coerce_start(value: Any, v: VariableInfo, what: str) -> Any:
    if v.type == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CosimValueError(f"{what}: Real variable expects a number, got {value!r}")
        return float(value)
    if v.type == "Integer":
        if isinstance(value, bool) or not (isinstance(value, int) or
                                           (isinstance(value, float) and value.is_integer())):
            raise CosimValueError(f"{what}: Integer variable expects an integer, got {value!r}")
        if not INT32_MIN <= value <= INT32_MAX:  # fmi2Integer is a C int: it would wrap
            raise CosimValueError(f"{what}: Integer variable (FMI 2.0: 32 bits) expects an "
                                  f"integer in [{INT32_MIN}, {INT32_MAX}], got {value!r}")
        return int(value)
    if v.type == "Boolean":
        if not isinstance(value, bool):
            raise CosimValueError(f"{what}: Boolean variable expects true/false, got {value!r}")
        return value
    if not isinstance(value, str):
        raise CosimValueError(f"{what}: String variable expects a string, got {value!r}")
    return value


def _check_declared_range(value: Any, v: VariableInfo, what: str) -> None:
    """Refuse a coerced Real or Integer start value outside the variable's declared range.

    Raises
    ------
    CosimValueError
        Naming the setting ``what``, the value and the declared range (NaN is in no range).
    """
    if v.bound_error is not None:
        raise CosimValueError(f"{what}: {v.bound_error}")
    if v.type not in ("Real", "Integer") or (v.min is None and v.max is None):
        return
    low = -np.inf if v.min is None else v.min
    high = np.inf if v.max is None else v.max
    if not low <= value <= high:
        if v.min is not None and v.max is not None:
            expected = f"in [{v.min!r}, {v.max!r}]"
        else:
            expected = f">= {v.min!r}" if v.min is not None else f"<= {v.max!r}"
        raise CosimValueError(f"{what}: expected a value {expected} (the variable's declared "
                              f"range, from the FMU's model description), got {value!r}")


# --------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class Plan:
    """Everything decided before the run, from the system file and the model descriptions.

    Attributes
    ----------
    order : tuple of str
        Component stepping order (Gauss-Seidel topological order, or file order for Jacobi).
    broken_connections : tuple of str
        Connections ``"a.x->b.y"`` that close a cycle and so see the previous value.
    signals : tuple of str
        Recorded signals (columns of the results).
    start_values : mapping component -> {variable: value}
        Start values after fault overrides, coerced to the variable types.
    notes : tuple of str
        Human-readable remarks (cycles broken, units converted, ...).
    unit_conversions : mapping ``"a.x->b.y"`` -> (factor, offset)
        Real connections between variables of different but compatible units: the target
        gets ``factor * value + offset`` (from the model descriptions' unit definitions).
    """

    order: tuple[str, ...]
    broken_connections: tuple[str, ...]
    signals: tuple[str, ...]
    start_values: Mapping[str, Mapping[str, Any]]
    notes: tuple[str, ...] = ()
    unit_conversions: Mapping[str, tuple[float, float]] = field(default_factory=dict)


def gauss_seidel_order(names: Sequence[str], edges: Sequence[tuple[str, str]]
                       ) -> tuple[list[str], list[tuple[str, str]]]:
    """Topological order of components; cycles broken deterministically.

    Kahn's algorithm, always taking the ready component that comes first in ``names``. When
    no component is ready (a cycle), the first remaining component in ``names`` is taken and
    its incoming edges from remaining components are reported as broken.

    Parameters
    ----------
    names : sequence of str
        Components in file order.
    edges : sequence of (source, target)
        Component-level connections (self-loops allowed: they are always "broken").

    Returns
    -------
    order : list of str
    broken : list of (source, target)
        Edges along which the consumer is stepped before the producer.
    """
    remaining = list(names)
    preds = {n: {s for s, t in edges if t == n and s != n} for n in names}
    order: list[str] = []
    broken: list[tuple[str, str]] = []
    while remaining:
        ready = [n for n in remaining if not (preds[n] & set(remaining))]
        pick = ready[0] if ready else remaining[0]
        if not ready:
            broken.extend((s, pick) for s in sorted(preds[pick] & set(remaining),
                                                     key=list(names).index))
        order.append(pick)
        remaining.remove(pick)
    broken.extend((s, t) for s, t in edges if s == t)
    return order, broken


def _fault_plan(system: SystemConfig) -> tuple[dict[str, list[Transform]],
                                               dict[str, dict[str, Any]]]:
    if not system.faults:
        return {}, {}
    import cosim.faults as faults_mod  # lazily: only systems with [[faults]] need it

    transforms = {k: list(v) for k, v in
                  dict(faults_mod.build_transforms(system.faults, system)).items()}
    overrides: dict[str, dict[str, Any]] = {}
    if hasattr(faults_mod, "build_start_overrides"):
        overrides = {k: dict(v) for k, v in
                     dict(faults_mod.build_start_overrides(system.faults, system)).items()}
    return transforms, overrides


def _unit_conversion(c: Any, src: VariableInfo, dst: VariableInfo, src_info: FmuInfo,
                     dst_info: FmuInfo) -> tuple[float, float] | None:
    """The (factor, offset) that takes a Real connection's value from its source's unit to
    its target's, or None when no conversion is needed (same unit, or either undeclared).

    Raises
    ------
    CosimValueError
        The units measure different quantities, or one is not defined in its model
        description (so no conversion can be derived).
    """
    if src.type != "Real" or src.unit is None or dst.unit is None or src.unit == dst.unit:
        return None
    a, b = src_info.units.get(src.unit), dst_info.units.get(dst.unit)
    where = f"connection {c.source} -> {c.target}: {src.unit!r} -> {dst.unit!r}"
    if a is None or b is None:
        missing = src.unit if a is None else dst.unit
        raise CosimValueError(f"{where}: the units differ and {missing!r} has no definition "
                              f"in its FMU's <UnitDefinitions>, so no conversion can be made")
    if a[0] != b[0]:
        raise CosimValueError(f"{where}: the units measure different quantities (SI exponents "
                              f"kg m s A K mol cd rad {a[0]} and {b[0]})")
    for name, (_, factor, offset) in ((src.unit, a), (dst.unit, b)):
        if factor == 0.0 or not (np.isfinite(factor) and np.isfinite(offset)):
            raise CosimValueError(f"{where}: the definition of {name!r} (factor {factor!r}, "
                                  f"offset {offset!r}) converts nothing")
    # value_SI = f_a * x + o_a = f_b * y + o_b
    return a[1] / b[1], (a[2] - b[2]) / b[1]


def check_capabilities(system: SystemConfig, infos: Mapping[str, FmuInfo]) -> None:
    """Refuse a run that needs what an FMU's model description says it cannot do.

    * ``canHandleVariableCommunicationStepSize="false"``: a component of step multiple ``m``
      takes steps of ``m`` base steps; when the run's step count is not a multiple of ``m``
      its last step is shorter (it ends at the stop time), which such an FMU cannot take.
    * ``canBeInstantiatedOnlyOncePerProcess="true"``: two components of one run (one
      process) from the same FMU (the same GUID).
    * An FMI 3.0 model-exchange component with input clocks: the importer activates them
      (``fmi3SetClock`` in event mode at their ticks), which this master does not, so what
      they clock would never run.

    Raises
    ------
    CosimValueError
        Names the component and what would work instead.
    """
    sim = system.simulation
    first_of: dict[str, str] = {}
    for comp in system.components:
        info = infos[comp.name]
        exchange = component_interface(comp, info) == "model-exchange"
        if once_per_process(comp, info):
            other = first_of.setdefault(info.guid, comp.name)
            if other != comp.name:
                raise CosimValueError(
                    f"components.{comp.name}: its FMU declares canBeInstantiatedOnlyOncePer"
                    f"Process=\"true\" and component {other!r} already instantiates it (GUID "
                    f"{info.guid}); a run is one process, so use it once per system")
        if exchange and info.fmi_version == "3.0":
            clocks = [v.name for v in info.variables.values()
                      if v.type == "Clock" and v.causality == "input"]
            if clocks:
                raise CosimValueError(
                    f"components.{comp.name}: its FMU (FMI 3.0 model exchange) has input "
                    f"clocks {clocks}, which the importer must activate in event mode; this "
                    f"master handles no clocks, so the partitions they clock would never run")
        if exchange:  # the master integrates it to any point, a shortened last step too
            continue
        m = comp.step_multiple
        if info.can_handle_variable_step or sim.n_steps % m == 0:
            continue
        comm_s = m * sim.step_ns / 1e9
        last_s = (sim.n_steps % m) * sim.step_ns / 1e9
        below = (sim.n_steps // m) * comm_s
        options = [x for x in (below, below + comm_s) if x > 0]
        raise CosimValueError(
            f"components.{comp.name}: its FMU declares canHandleVariableCommunicationStepSize"
            f"=\"false\", but the stop time {sim.n_steps * sim.step_ns / 1e9:g} s is not a whole "
            f"number of its {comm_s:g} s communication steps (the last one would be "
            f"{last_s:g} s); use a multiple of {comm_s:g} s, such as "
            f"{' or '.join(f'{x:g}' for x in options)} s"
        )


def check_system(system: SystemConfig, infos: Mapping[str, FmuInfo],
                 start_overrides: Mapping[str, Mapping[str, Any]] | None = None) -> Plan:
    """Check every variable name and type against the FMUs; decide order and recorded signals.

    Raises
    ------
    CosimValueError
        Unknown variable (the message lists the valid names, close matches first), type
        mismatch in a connection, start value of the wrong type, on an output or outside
        the range the FMU's model description declares for the variable, a shortened last
        step for an FMU that cannot take one, a second instance of an FMU that allows only
        one (:func:`check_capabilities`).
    """
    check_capabilities(system, infos)
    start_values: dict[str, dict[str, Any]] = {}
    overrides = dict(start_overrides or {})
    for comp in system.components:
        from_faults = dict(overrides.pop(comp.name, {}))
        merged = {**dict(comp.start), **from_faults}
        coerced = {}
        for name, value in merged.items():
            what = (f"{comp.name}.{name} (the value a [[faults]] entry sets)"
                    if name in from_faults else f"components.{comp.name}.start.{name}")
            v = _lookup(infos, f"{comp.name}.{name}", what)
            if v.causality not in ("parameter", "input") or v.variability == "constant":
                raise CosimValueError(
                    f"{what}: only parameters and inputs take start values; {name!r} is a "
                    f"{v.variability} {v.causality}"
                )
            coerced[name] = _coerce_start(value, v, what)
            _check_declared_range(coerced[name], v, what)
        start_values[comp.name] = coerced
    if overrides:
        raise CosimValueError(f"fault start overrides name unknown components {sorted(overrides)}")

    conversions: dict[str, tuple[float, float]] = {}
    conversion_notes: list[str] = []
    for c in system.connections:
        src = _lookup(infos, c.source, "connections.from", ("output",))
        dst = _lookup(infos, c.target, "connections.to", ("input",))
        if src.type != dst.type or src.type == "String":
            raise CosimValueError(
                f"connection {c.source} -> {c.target}: types differ or unsupported "
                f"({src.type} -> {dst.type}); Real, Integer and Boolean must match"
            )
        conversion = _unit_conversion(c, src, dst, infos[c.source_component],
                                      infos[c.target_component])
        if conversion is not None:
            key = f"{c.source}->{c.target}"
            conversions[key] = conversion
            factor, offset = conversion
            conversion_notes.append(f"units converted on {key}: {src.unit} -> {dst.unit} "
                                    f"(x {factor:.12g}{f' + {offset:.12g}' if offset else ''})")

    for m in system.metrics:  # named as the metric's setting, before they join the record
        keys = ("actual", "reference") if hasattr(m, "reference") else ("input", "output")
        for key, s in zip(keys, m.signals, strict=True):
            _lookup(infos, s, f"metrics.{m.name}.{key}")

    if system.record.signals is None:
        # not every output: a String, or an FMI 3.0 FMU's Float32, array, clock, ... output
        # refused the run, though the system does not use it
        signals = [f"{c.name}.{v}" for c in system.components
                   for v in infos[c.name].recordable_outputs()]
    else:
        signals = list(system.record.signals)
    for m in system.metrics:
        signals.extend(s for s in m.signals if s not in signals)
    for s in signals:
        v = _lookup(infos, s, "record.signals")
        if v.type == "String":
            raise CosimValueError(f"record.signals: cannot record String variable {s!r}")

    names = [c.name for c in system.components]
    edges = [(c.source_component, c.target_component) for c in system.connections]
    notes: list[str] = []
    if system.groups:
        check_groups(system, component_interface, infos)
        for g in system.groups:  # an algebraic loop in a group is refused before the run
            group_links(system, g, infos, conversions)
    if system.simulation.algorithm == "jacobi":
        order, broken_edges = names, []
    elif system.groups:  # each group one node, its components together
        order, broken_edges = contracted_order(system, gauss_seidel_order)
    else:
        order, broken_edges = gauss_seidel_order(names, edges)
    broken = tuple(f"{c.source}->{c.target}" for c in system.connections
                   if (c.source_component, c.target_component) in broken_edges)
    if broken:
        notes.append("cycle in the connections broken (these inputs see the value of the "
                     f"previous communication point): {', '.join(broken)}")
    notes.extend(conversion_notes)
    interpolated = interpolated_connections(system, infos)
    if interpolated:
        notes.append("inputs given a line over each step (input_interpolation = "
                     f"\"linear\"): {', '.join(f'{c.source}->{c.target}' for c in interpolated)}")
    return Plan(order=tuple(order), broken_connections=broken, signals=tuple(signals),
                start_values=start_values, notes=tuple(notes), unit_conversions=conversions)


def check_transformed(system: SystemConfig, infos: Mapping[str, FmuInfo], plan: Plan,
                      transformed: Collection[str]) -> None:
    """Refuse faults (or other transforms) on connections where the run cannot apply them.

    Parameters
    ----------
    system : SystemConfig
    infos : mapping of component name to FmuInfo
    plan : Plan
        Of :func:`check_system` (its unit conversions).
    transformed : collection of str
        Connection keys (``"a.x"`` or ``"a.x->b.y"``) that carry transforms.

    Raises
    ------
    CosimValueError
        A transform on a connection inside a group (:func:`cosim.groups.group_links`), or on
        an interpolated connection from a source with a coarser step than its target's.
    """
    for g in system.groups:
        group_links(system, g, infos, plan.unit_conversions, sorted(transformed))
    for c in interpolated_connections(system, infos):
        # a line's transforms act once per source sample: from a coarser source a fault
        # window between two samples, or a delay off its step, would act otherwise than held
        src_m = system.component(c.source_component).step_multiple
        dst_m = system.component(c.target_component).step_multiple
        if src_m > dst_m and (c.source in transformed
                              or f"{c.source}->{c.target}" in transformed):
            raise CosimValueError(
                f"components.{c.target_component}.input_interpolation: connection {c.source} "
                f"-> {c.target} carries a fault, and its source steps every {src_m} base "
                f"steps, its target every {dst_m}: a line's faults act on the source's "
                f"samples only, so a fault between two of them would not act as it does on "
                f"a held input; use \"hold\" for {c.target_component!r}, or one step for both")


def interpolated_connections(system: SystemConfig, infos: Mapping[str, FmuInfo]) -> list:
    """The connections whose target is given a line: into a continuous Real input of a
    component with ``input_interpolation = "linear"``.

    Raises
    ------
    CosimValueError
        Such a component is an FMI 3.0 co-simulation FMU, a co-simulation FMU that does not declare
        ``canInterpolateInputs`` (a model-exchange one the master integrates itself), or no
        connection reaches a continuous Real input of it.
    """
    chosen = []
    for comp in system.components:
        if comp.input_interpolation == "hold":
            continue
        info = infos[comp.name]
        what = f"components.{comp.name}.input_interpolation"
        exchange = component_interface(comp, info) == "model-exchange"
        if info.fmi_version != "2.0" and not exchange:
            other = (" (its FMU also has model exchange, which the master integrates with the "
                     "lines: give interface = \"model-exchange\")"
                     if info.model_exchange is not None else "")
            raise CosimValueError(f"{what}: input derivatives are given to FMI 2.0 co-simulation "
                                  f"FMUs (fmi2SetRealInputDerivatives); this component is an "
                                  f"FMI {info.fmi_version} co-simulation FMU{other}")
        if not exchange and not info.can_interpolate_inputs:
            # an FMU with both interfaces can have its lines as a model-exchange component
            other = (", or interface = \"model-exchange\" (its FMU has that interface, "
                     "which the master integrates with the lines)"
                     if info.model_exchange is not None else "")
            raise CosimValueError(
                f"{what}: its FMU does not declare canInterpolateInputs=\"true\", so it would "
                f"ignore input derivatives; use \"hold\"{other} ({info.path.name})")
        group = system.group_of(comp.name)
        mine = [c for c in system.connections if c.target_component == comp.name
                and info.variables[c.target_variable].type == "Real"
                and info.variables[c.target_variable].variability == "continuous"
                # a group's own connections are passed inside its integrator
                and (group is None or c.source_component not in group.components)]
        if not mine:
            raise CosimValueError(f"{what}: no connection reaches a continuous Real input of "
                                  f"{comp.name!r}, so there is nothing to interpolate")
        chosen.extend(mine)
    return chosen


# --------------------------------------------------------------------------- instances


def _log_callbacks() -> tuple[Any, Any, Any]:
    """The ctypes logger, allocator and deallocator callbacks, one set for the process.

    fmpy's printf proxy (``fmpy.logging.addLoggerProxy``) keeps the logger it forwards to in
    one C global of the process, overwritten by every call. With a logger callback per run, that
    global pointed at the last run's: an FMU of another run in the same process (the campaign's
    threaded workers) logged into the wrong run, and once that run's callback object was
    collected, into freed memory. So the callbacks live as long as the process, and each run's
    messages are told apart by the ``componentEnvironment`` its callback struct carries.
    """
    global _LOG_CALLBACKS
    with _LOG_LOCK:
        if _LOG_CALLBACKS is None:
            from fmpy.fmi1 import calloc, free
            from fmpy.fmi2 import (
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackLoggerTYPE,
            )

            _LOG_CALLBACKS = (fmi2CallbackLoggerTYPE(_dispatch_log),
                              fmi2CallbackAllocateMemoryTYPE(calloc),
                              fmi2CallbackFreeMemoryTYPE(free))
        return _LOG_CALLBACKS


def _dispatch_log(env, instance_name, status, category, message) -> None:
    """The process's logger callback: the message goes to the run its environment names
    (dropped if that run is over)."""
    logs = _LOG_RUNS.get(env or 0)
    if logs is not None:
        logs.add(instance_name, status, message)


_LOG_LOCK = threading.Lock()
_LOG_CALLBACKS: tuple[Any, Any, Any] | None = None
_LOG_RUNS: weakref.WeakValueDictionary[int, _Logs] = weakref.WeakValueDictionary()
_LOG_KEYS = itertools.count(1)


class _Logs:
    """The last messages of every FMU instance of one run (the fmpy logger callback's share)."""

    def __init__(self) -> None:
        from fmpy.fmi2 import fmi2CallbackFunctions

        logger, allocate, free = _log_callbacks()
        self.messages: dict[str, deque[str]] = {}
        self.k = -1  # the base step being run (set by the stepping loops)
        self.error_k: dict[str, int] = {}  # the base step of each instance's newest error
        self.key = next(_LOG_KEYS)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = logger
        self.callbacks.allocateMemory = allocate
        self.callbacks.freeMemory = free
        self.callbacks.componentEnvironment = self.key
        _LOG_RUNS[self.key] = self
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self.callbacks))
        except Exception:  # pragma: no cover - the proxy only formats printf arguments
            pass

    def add(self, instance_name, status, message) -> None:
        name = (instance_name or b"?").decode("utf-8", "replace")
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        text = (message or b"").decode("utf-8", "replace")
        self.messages.setdefault(name, deque(maxlen=_N_LOG)).append(f"[{label}] {text}")
        if status >= FMI2_ERROR:
            self.error_k[name] = self.k

    def last(self, name: str) -> list[str]:
        return list(self.messages.get(name, ()))


_LOAD_LOCK = threading.Lock()
"""One FMU library loaded at a time in the process: fmpy changes the process's working
directory to the library's folder and back while it loads, so two runs in threads (a
threaded campaign) loading at once could leave it in a temporary folder of theirs, deleted
after the run; every later load then failed (``os.getcwd()``: no such file or directory)."""


class _Instance:
    """One instantiated FMU with preallocated value-reference and value arrays per type."""

    _CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}

    def __init__(self, name: str, info: FmuInfo, multiple: int, unzip_dir: Path,
                 logs: _Logs, interface: str = "co-simulation",
                 relative_tolerance: float | None = None, group: str | None = None) -> None:
        self.name = name
        self.group = group  # the [groups] entry that integrates it, or None
        self.member_index = 0  # its index in its stepper (a group's member)
        self.info = info
        self.multiple = multiple
        self.logs = logs
        self.interface = interface
        self.relative_tolerance = relative_tolerance
        self.fmu = None
        self.me: ModelExchangeStepper | None = None  # a model-exchange component's integrator
        self.instantiated = False
        # out of initialization mode: fmi2Terminate is allowed (FMI 2.0 and 3.0 allow no
        # fmi2Terminate in initialization mode; an instance failing there is only freed)
        self.initialized = False
        self.fatal = False  # a call returned fmi2Fatal: no further call is allowed
        self.errored = False  # a call returned fmi2Error / fmi3Error
        self.unzip_dir = unzip_dir
        # filled by _prepare_io: per type (vr array, value array, n, raw function)
        self.get_io: list[tuple[Any, Any, int, Any, str]] = []
        self.set_io: list[tuple[Any, Any, int, Any, str]] = []
        self.init_set_io: list[tuple[Any, Any, int, Any, str]] = []  # initialization only
        self.get_index: dict[str, tuple[str, int]] = {}
        self.get_arrays: dict[str, Any] = {}  # read right after each doStep
        # what connections (Jacobi) and the recorder see: the outputs of the component's last
        # communication point; the get arrays themselves unless it has its own coarser step
        self.pub_arrays: dict[str, Any] = {}
        self.set_arrays: dict[str, Any] = {}
        self.dostep_ns = array.array("q")
        self.interpolated_inputs = 0  # inputs given a line over each step
        self.get_ns = 0
        self.set_ns = 0
        self.n_get = 0
        self.n_set = 0

    # FMI calls -----------------------------------------------------------------
    def fail(self, function: str, t_s: float | None, detail: str = "",
             status: int | None = None) -> CosimRuntimeError:
        """The error for a failed call; ``status`` fmi2Fatal marks the instance unusable,
        fmi2Error as :attr:`errored`."""
        if status == FMI2_FATAL:
            self.fatal = True
        elif status == FMI2_ERROR:
            self.errored = True
        if self.info.fmi_version == "3.0":
            exchange = self.interface == "model-exchange"
            function = fmi3_function_name(function, exchange)
            detail = fmi3_names(detail, exchange)
        when = f" at t={t_s!r} s" if t_s is not None else ""
        logs = self.logs.last(self.name)
        log_txt = ("; last FMU log messages: " + " | ".join(logs)) if logs else ""
        return CosimRuntimeError(
            f"component {self.name!r}: {function} failed{when}{detail}{log_txt}"
        )

    def fail_with_status(self, function: str, t_s: float | None, detail: str = "",
                         status: int | None = None) -> CosimRuntimeError:
        """:meth:`fail`, the status named after the detail when there is one (as the
        stepping loops name a failed call's status)."""
        if status is None:
            return self.fail(function, t_s, detail)
        return _status_error(self, function, t_s, status, detail)

    def call(self, function: str, t_s: float | None, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except CosimRuntimeError:
            raise
        except Exception as exc:
            raise self.fail(function, t_s, f" ({exc})", getattr(exc, "status", None)) from exc

    def load(self, start_time_s: float, stop_time_s: float, callbacks: Any) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        self.call("extract", None, lambda: extract(str(self.info.path),
                                                   unzipdir=str(self.unzip_dir)))
        exchange = self.interface == "model-exchange"
        kind, identifier = ((FMU2Model, self.info.model_exchange.model_identifier) if exchange
                            else (FMU2Slave, self.info.model_identifier))
        if self.info.fmi_version == "3.0":
            kind = partial(Fmi3Model if exchange else Fmi3Slave, log=self.logs.add)
        with _LOAD_LOCK:
            self.fmu = self.call("load", None, lambda: kind(
                guid=self.info.guid, unzipDirectory=str(self.unzip_dir),
                modelIdentifier=identifier, instanceName=self.name))
        self.call("fmi2Instantiate", None,
                  lambda: self.fmu.instantiate(callbacks=callbacks, loggingOn=True))
        self.instantiated = True
        if exchange and self.group is None:  # a group's stepper is made for all its members
            tol = self.relative_tolerance or DEFAULT_RELATIVE_TOLERANCE
            self.me = ModelExchangeStepper(self.fmu, self.info.model_exchange, tol,
                                           self.fail_with_status, stop_time_s)
        self.call("fmi2SetupExperiment", start_time_s,
                  lambda: self.fmu.setupExperiment(startTime=start_time_s,
                                                   stopTime=stop_time_s))

    def set_start(self, values: Mapping[str, Any]) -> None:
        setters = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                   "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}
        for name, value in values.items():
            v = self.info.variables[name]  # (fmpy's setString encodes str as UTF-8 itself)
            self.call(f"fmi2Set{v.type} (start value of {name!r})", 0.0,
                      lambda v=v, value=value: setters[v.type]([v.value_reference], [value]))

    def close(self) -> list[str]:
        """Terminate (if initialised) and free; returns problems instead of raising."""
        problems = []
        if self.me is not None:
            self.me.close()
        if self.fmu is None:
            return problems
        if self.fatal:
            # FMI 2.0: after fmi2Fatal "it is not possible to call any other function for any
            # of the FMU instances". Terminating and freeing such a pythonfmu FMU anyway crashed
            # the process (segmentation fault) in 5 of 6 runs; the instance and its library
            # are left as they are (a leak, until the process exits).
            v = self.info.fmi_version
            problems.append(f"component {self.name!r}: returned fmi{v[0]}Fatal, so it was "
                            f"neither terminated nor freed (FMI {v} allows no further call)")
            self.fmu = None
            return problems
        # each problem as a failed call reads (FMI 3.0's function name, the FMU's log)
        if self.instantiated:
            # FMI 3.0: after fmi3Error "fmi3FreeInstance or fmi3Reset must be called", not
            # fmi3Terminate (an FMI 2.0 FMU is terminated, as this master always did)
            if self.initialized and not (self.errored and self.info.fmi_version == "3.0"):
                try:
                    self.fmu.terminate()
                except Exception as exc:
                    problems.append(str(self.fail("fmi2Terminate", None, f" ({exc})")))
            try:
                self.fmu.freeInstance()  # also unloads the shared library
            except Exception as exc:
                problems.append(str(self.fail("fmi2FreeInstance", None, f" ({exc})")))
        else:
            try:
                self.fmu.freeLibrary()
            except Exception as exc:
                problems.append(f"component {self.name!r}: unloading the library failed ({exc})")
        self.fmu = None
        return problems

    # preallocated I/O ------------------------------------------------------------
    def prepare_io(self, get_names: Sequence[str], set_names: Sequence[str],
                   init_set_names: Sequence[str] = ()) -> None:
        """Preallocate the get and set calls. ``init_set_names``: inputs set at
        initialization only (:attr:`init_set_io`), not by the stepping loops: those a
        group's links feed, which its integrator passes."""
        funcs = self.fmu._functions
        for direction, names in (("get", get_names), ("set", set_names),
                                 ("init", init_set_names)):
            io = []
            for vtype in TYPES:
                vs = [self.info.variables[n] for n in names if self.info.variables[n].type == vtype]
                if not vs:
                    continue
                vrs = (ctypes.c_uint * len(vs))(*[v.value_reference for v in vs])
                vals = (self._CTYPES[vtype] * len(vs))()
                fname = f"fmi2{'Get' if direction == 'get' else 'Set'}{vtype}"
                fn = funcs[fname]
                if direction == "set" and self.me is not None:
                    fn = self.me.setter(fname, self.member_index)  # changed: event mode
                io.append((vrs, vals, len(vs), fn, fname))
                for i, v in enumerate(vs):
                    if direction == "get":
                        self.get_index[v.name] = (vtype, i)
                    else:
                        self.set_arrays.setdefault(v.name, (vals, i))
                if direction == "get":
                    self.get_arrays[vtype] = vals
            setattr(self, {"get": "get_io", "set": "set_io", "init": "init_set_io"}[direction],
                    io)
        self.pub_arrays = (self.get_arrays if self.multiple == 1 else
                           {t: type(a)() for t, a in self.get_arrays.items()})


# --------------------------------------------------------------------------- result


@dataclass
class RunResult:
    """What a run produced.

    Attributes
    ----------
    step_index : ndarray of int64, shape (n_rows,)
        Integer step counter of each row.
    time_s : ndarray, shape (n_rows,)
        ``step_index * step_ns / 1e9``.
    signals : tuple of str, length n_signals
    values : ndarray, shape (n_rows, n_signals)
    metrics : dict
        The content of ``metrics.json``.
    plan : Plan
    out_dir : Path or None
    step_lateness_s : ndarray, shape (n_steps,), or None
        Paced runs: each base step's finish minus its wall-clock deadline (s; negative = on
        time with that much to spare, :mod:`cosim.pacing`). None when not paced.
    """

    step_index: np.ndarray
    time_s: np.ndarray
    signals: tuple[str, ...]
    values: np.ndarray
    metrics: dict[str, Any]
    plan: Plan
    out_dir: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    step_lateness_s: np.ndarray | None = None

    def __getitem__(self, signal: str) -> np.ndarray:
        """Column of one recorded signal, shape (n_rows,)."""
        try:
            return self.values[:, self.signals.index(signal)]
        except ValueError:
            raise CosimValueError(f"signal {signal!r} was not recorded; recorded: "
                                  f"{list(self.signals)}") from None

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{"time_s": ..., signal: column, ...}``."""
        return {"time_s": self.time_s, **{s: self[s] for s in self.signals}}


# --------------------------------------------------------------------------- run


def _progress(total: int, enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, unit="step", unit_scale=True, desc="cosim", leave=False)


def run_system(system: SystemConfig | Path | str, out_dir: Path | str | None = None,
               stop_time_s: float | None = None, progress: bool = True,
               transforms: Mapping[str, Sequence[Transform]] | None = None,
               algorithm: str | None = None,
               real_time_factor: float | None = None) -> RunResult:
    """Run a system and (optionally) write ``results.csv`` and ``metrics.json``.

    Parameters
    ----------
    system : SystemConfig or path of a system file
    out_dir : Path, str or None
        Where to write ``results.csv`` and ``metrics.json`` (and, paced, ``deadlines.csv``:
        each base step's start time and lateness); nothing is written when None.
    stop_time_s : float or None
        Overrides ``[simulation] stop_time_s``.
    progress : bool
        Show a tqdm bar (only on a terminal).
    transforms : mapping or None
        Extra connection transforms ``f(k, t_s, value) -> value``, keyed by source signal
        ``"comp.var"`` or by connection ``"comp.var->comp2.var2"``; applied after the fault
        module's transforms.
    algorithm : str or None
        Overrides ``[simulation] algorithm`` (``"gauss-seidel"`` or ``"jacobi"``).
    real_time_factor : float or None
        Overrides ``[simulation] real_time_factor``: pace the steps to the wall clock at this
        factor (1 = real time; :mod:`cosim.pacing`); ``metrics["real_time"]`` then holds the
        step-deadline statistics. The results are those of the unpaced run.

    Returns
    -------
    RunResult

    Raises
    ------
    CosimValueError
        Invalid system or variable names (before any FMU is instantiated).
    CosimRuntimeError
        An FMU call failed (the message names component, FMI function and time).
    """
    if not isinstance(system, SystemConfig):
        system = load_system(system)
    if stop_time_s is not None:
        system = system.with_stop_time(stop_time_s)
    if algorithm is not None:
        system = system.with_algorithm(algorithm)
    if real_time_factor is not None:
        system = system.with_real_time_factor(real_time_factor)
    if out_dir is not None:
        check_output_dir(out_dir, "out_dir")
    infos = {c.name: read_fmu_info(c.fmu_path) for c in system.components}
    fault_transforms, overrides = _fault_plan(system)
    plan = check_system(system, infos, overrides)
    empty = empty_metrics(system)  # a shorter stop time than the file's: warned, not refused
    for note in empty:
        print(f"warning: {note}", file=sys.stderr)
    if empty:
        plan = replace(plan, notes=plan.notes + tuple(empty))
    # This project's FMUs built from older FMU scripts: warned and noted in metrics.json.
    stale = warn_if_stale(c.fmu_path for c in system.components)
    if stale:
        plan = replace(plan, notes=plan.notes + tuple(stale))

    all_transforms: dict[str, list[Transform]] = {k: list(v) for k, v in fault_transforms.items()}
    for key, fs in dict(transforms or {}).items():
        all_transforms.setdefault(key, []).extend(fs)
    for key, (factor, offset) in plan.unit_conversions.items():
        # last: faults and given transforms act in the source's unit
        all_transforms.setdefault(key, []).append(_linear(factor, offset))
    conn_keys = {c.source for c in system.connections} | {
        f"{c.source}->{c.target}" for c in system.connections}
    stray = sorted(set(all_transforms) - conn_keys)
    if stray:
        raise CosimValueError(f"transforms for signals that feed no connection: {stray}; "
                              f"connections: {sorted(conn_keys)}")
    # not unit conversions; refused before any FMU is loaded
    check_transformed(system, infos, plan, set(fault_transforms) | set(transforms or {}))

    logs = _Logs()
    tmp = Path(tempfile.mkdtemp(prefix="pipcosim_"))
    instances: dict[str, _Instance] = {}
    try:
        for i, comp in enumerate(system.components):
            # the folder is named by position: a component's name is any text (from an SSP,
            # say) and is only the FMI instance name; as a path, "/x" had escaped the temp
            # folder, and a "(" in a pythonfmu FMU's resource path crashed the process
            group = system.group_of(comp.name)
            instances[comp.name] = _Instance(
                comp.name, infos[comp.name], comp.step_multiple, tmp / f"component_{i}", logs,
                component_interface(comp, infos[comp.name]), comp.relative_tolerance,
                group.name if group is not None else None)
        return _run(system, plan, instances, logs, all_transforms, out_dir, progress)
    finally:
        problems = []
        for inst in instances.values():
            problems.extend(inst.close())
        shutil.rmtree(tmp, ignore_errors=True)
        if problems and sys.exc_info()[0] is None:
            raise CosimRuntimeError("cleaning up the FMUs failed: " + "; ".join(problems))


def _run(system: SystemConfig, plan: Plan, instances: dict[str, _Instance], logs: _Logs,
         transforms: Mapping[str, Sequence[Transform]], out_dir: Path | str | None,
         progress: bool) -> RunResult:
    sim = system.simulation
    step_ns, n_steps = sim.step_ns, sim.n_steps
    stop_s = n_steps * step_ns / 1e9
    t_setup0 = time.perf_counter_ns()

    # what each instance reads (connection sources + recorded; each once, in first-use order:
    # dict keys, as a list's "in" was quadratic in the signals) and writes (connection targets)
    get_names: dict[str, dict[str, None]] = {n: {} for n in instances}
    set_names: dict[str, list[str]] = {n: [] for n in instances}
    # a group's connections to itself: set at initialization, then passed by its integrator
    # only (set by the loops too, they overwrote the integrator's value with the initial one
    # whenever another input of that component and type changed)
    internal = {id(c) for g in system.groups for c in internal_connections(system, g)}
    init_set_names: dict[str, list[str]] = {n: [] for n in instances}
    for c in system.connections:
        get_names[c.source_component].setdefault(c.source_variable)
        (init_set_names if id(c) in internal else set_names)[c.target_component].append(
            c.target_variable)
    for s in plan.signals:
        comp, var = s.split(".", 1)
        get_names[comp].setdefault(var)

    for name in plan.order:
        instances[name].load(0.0, stop_s, logs.callbacks)
    for g in system.groups:  # one integrator for each group's components
        members = [instances[m] for m in members_in_order(system, g)]  # as group_links numbers
        stepper = ModelExchangeStepper.group(
            [(i.name, i.fmu, i.info.model_exchange, i.fail_with_status) for i in members],
            group_links(system, g, {n: i.info for n, i in instances.items()},
                        plan.unit_conversions),
            g.relative_tolerance or DEFAULT_RELATIVE_TOLERANCE, stop_s)
        for j, inst in enumerate(members):
            inst.me, inst.member_index = stepper, j
    for name in plan.order:
        inst = instances[name]
        inst.prepare_io(list(get_names[name]), set_names[name], init_set_names[name])
        inst.set_start(plan.start_values[name])

    # connection copy lists per target: (src values, src index, dst values, dst index, transforms)
    copies: dict[str, list[tuple[Any, int, Any, int, tuple[Transform, ...]]]] = {
        n: [] for n in instances}
    # interpolated connections: set at initialization as the others, given a line in the loop
    interpolated = {id(c) for c in interpolated_connections(
        system, {n: inst.info for n, inst in instances.items()})}
    line_args: dict[str, list[tuple]] = {n: [] for n in instances}
    loop_copies: dict[str, list[tuple[Any, int, Any, int, tuple[Transform, ...]]]] = {
        n: [] for n in instances}
    position = {n: i for i, n in enumerate(plan.order)}
    shared: dict[str, tuple[Transform, ...]] = {}

    def source_chain(signal: str) -> tuple[Transform, ...]:
        """The transforms of a source signal, as one chain that all its connections share."""
        if signal not in shared:
            chain = tuple(transforms.get(signal, ()))
            shared[signal] = (_SharedChain(chain),) if chain else ()
        return shared[signal]

    for c in system.connections:
        src = instances[c.source_component]
        dst = instances[c.target_component]
        vtype, si = src.get_index[c.source_variable]
        dvals, di = dst.set_arrays[c.target_variable]
        tr = source_chain(c.source) + tuple(transforms.get(f"{c.source}->{c.target}", ()))
        # Gauss-Seidel: the newest outputs (a coarse source's of the end of its step);
        # Jacobi: those of the source's last communication point, as libcosim passes them
        src_vals = (src.pub_arrays if sim.algorithm == "jacobi" else src.get_arrays)[vtype]
        copies[c.target_component].append((src_vals, si, dvals, di, tr))
        if id(c) in internal:
            continue
        if id(c) not in interpolated:
            loop_copies[c.target_component].append((src_vals, si, dvals, di, tr))
            continue
        newest = partial(newest_sample_step, source_multiple=src.multiple, n_steps=n_steps,
                         algorithm=sim.algorithm, source_stepped_first=position[
                             c.source_component] < position[c.target_component])
        line_args[c.target_component].append(
            (src_vals, si, dvals, di, tr, dst.info.variables[c.target_variable].value_reference,
             newest))
    lines = {n: InputLines(args, step_ns, (
        partial(instances[n].me.set_real_input_derivatives, member=instances[n].member_index)
        if instances[n].me is not None
        else instances[n].fmu._functions["fmi2SetRealInputDerivatives"]))
        for n, args in line_args.items() if args}
    for n, line_set in lines.items():
        instances[n].interpolated_inputs = line_set.n

    # initialisation inside init mode: every component's outputs read once (from its start
    # values), then one pass of connection values in stepping order; so a connection that
    # closes a cycle, or any in Jacobi order, passes its source's initial output, not zeros
    for name in plan.order:
        inst = instances[name]
        inst.call("fmi2EnterInitializationMode", 0.0, inst.fmu.enterInitializationMode)
    for name in plan.order:
        _get_all(instances[name], 0.0)
        _publish_now(instances[name])
    for name in plan.order:
        inst = instances[name]
        _copy_inputs(copies[name], 0, 0.0)
        _set_all(inst, 0.0)
        _get_all(inst, 0.0)
        _publish_now(inst)
    for name in plan.order:
        inst = instances[name]
        inst.call("fmi2ExitInitializationMode", 0.0, inst.fmu.exitInitializationMode)
        inst.initialized = True
    steppers = {id(inst.me): inst.me for inst in (instances[n] for n in plan.order)
                if inst.me is not None}
    for stepper in steppers.values():  # a group's after all its components left initialization
        stepper.start(0.0)
    # coarse components: (multiple, (published, read, bytes) per type), published at the end
    # of each of their steps (_end_step), before the row of that time is recorded
    publish = tuple((inst.multiple, tuple((inst.pub_arrays[t], raw, ctypes.sizeof(raw))
                                          for t, raw in inst.get_arrays.items()))
                    for inst in (instances[n] for n in plan.order) if inst.multiple > 1)
    for name in plan.order:
        _get_all(instances[name], 0.0)
    _end_step(-1, n_steps, 0, (), publish)  # the initial outputs: every coarse one published
    for line_set in lines.values():  # each line's first sample: its source's initial output
        line_set.take_initial()
    for inst in instances.values():
        inst.get_ns = inst.set_ns = inst.n_get = inst.n_set = 0

    # recording: every step copies each recorded instance's get arrays into a row of a
    # preallocated buffer (one numpy slice assignment each); columns are assembled afterwards
    rec_m = system.record.interval_multiple
    # a row every rec_m steps, and the final state when the stop time falls between two
    n_rows = n_steps // rec_m + 1 + (1 if n_steps % rec_m else 0)
    rec_bufs = []
    for name in plan.order:
        inst = instances[name]
        for vtype, arr in inst.pub_arrays.items():
            idx, cols = [], []
            for j, s in enumerate(plan.signals):
                comp, var = s.split(".", 1)
                if comp == name and inst.get_index[var][0] == vtype:
                    idx.append(inst.get_index[var][1])
                    cols.append(j)
            if cols:
                view = np.frombuffer(arr, dtype=np.float64 if vtype == "Real" else np.intc)
                buf = np.empty((n_rows, len(view)), dtype=view.dtype)
                buf[0] = view
                rec_bufs.append((view, buf, np.asarray(idx), np.asarray(cols)))
    rec_pairs = [(view, buf) for view, buf, _, _ in rec_bufs]
    setup_ns = time.perf_counter_ns() - t_setup0

    slots = []
    for n in plan.order:
        inst = instances[n]
        if inst.group is None:
            slots.append(_slot(inst, loop_copies[n], lines.get(n)))
        elif inst.member_index == 0:  # a group: one slot, at its first component
            members = [instances[m] for m in plan.order if instances[m].group == inst.group]
            line_sets = [lines[m.name] for m in members if m.name in lines]
            slots.append(_group_slot(members, [c for m in members for c in loop_copies[m.name]],
                                     LineSets(line_sets) if line_sets else None))
    loop = _loop_jacobi if sim.algorithm == "jacobi" else _loop_gauss_seidel
    bar = _progress(n_steps, progress)
    loop_ns = 0
    factor = sim.real_time_factor
    wait_ns = 0  # paced runs: wall time spent waiting for a step's start
    lateness_ns = np.zeros(n_steps if factor else 0, dtype=np.int64)
    loop_args = (slots, n_steps, step_ns, rec_m, rec_pairs, publish, logs)
    # The objects that exist now (FMUs, modules, buffers) live through the run: moved out of
    # the collector's generations, a full collection no longer scans them. Without it one
    # stalled a step by 100-120 ms in a 20 s paced run of the 3-FMU system. No collection
    # first: it took 30-110 ms here, a tenth of a short campaign scenario, and garbage that
    # is frozen now is collected after the run.
    gc.freeze()
    ended: ComponentTerminated | None = None
    try:
        chunk = max(1, min(n_steps, 1000 * rec_m))
        k = 0
        t_loop0 = time.perf_counter_ns()
        try:
            while k < n_steps:
                k_end = min(n_steps, k + chunk)
                if factor:
                    wait_ns += pacing.run_paced(loop, loop_args, k, k_end, t_loop0,
                                                step_ns / factor, lateness_ns)
                else:
                    loop(slots, k, k_end, n_steps, step_ns, rec_m, rec_pairs, publish, logs)
                if bar is not None:
                    bar.update(k_end - k)
                k = k_end
        except ComponentTerminated as exc:
            ended = exc
            wait_ns += getattr(exc, "paced_wait_ns", 0)  # a paced run's wait in that chunk
        loop_ns = time.perf_counter_ns() - t_loop0
    finally:
        gc.unfreeze()
        if bar is not None:
            bar.close()
    for slot in slots:
        inst = slot[-1]
        acc = slot[-2]
        n_calls = len(inst.dostep_ns)
        inst.get_ns, inst.set_ns = acc[0], acc[1]
        # fmi2SetRealInputDerivatives counts as a set call (its time is in set_ns); a
        # group's calls are all its components' (counted on its first)
        inst.n_get = n_calls * len(slot[4])
        inst.n_set = n_calls * (len(slot[3]) + (slot[7] is not None))

    if ended is not None:
        # The run ends at t_k, the last communication point every component reached (in
        # Gauss-Seidel order the ones before the terminating component are already past it).
        how = ("terminateSimulation" if instances[ended.component].me is not None
               or instances[ended.component].info.fmi_version == "3.0"
               else "fmi2Discard with fmi2Terminated")
        print(f"note: {ended} ({how}); results end there",
              file=sys.stderr)
        n_steps = ended.k
        n_rows = n_steps // rec_m + 1  # up to the last record point, whose rows are complete
        stop_s = n_steps * step_ns / 1e9
        lateness_ns = lateness_ns[:n_steps]
    values = np.full((n_rows, len(plan.signals)), np.nan)
    for _view, buf, idx, cols in rec_bufs:
        values[:, cols] = buf[:n_rows, idx]
    step_index = np.minimum(np.arange(n_rows, dtype=np.int64) * rec_m, n_steps)
    time_s = step_index * step_ns / 1e9
    metrics = _metrics(system, plan, instances, loop_ns, setup_ns, stop_s, time_s, values,
                       wait_ns)
    metrics["terminated"] = None if ended is None else {
        "component": ended.component, "time_s": ended.t_s,
        "last_successful_time_s": ended.last_successful_time_s,
        "planned_stop_time_s": sim.n_steps * step_ns / 1e9}
    metrics["real_time"] = (pacing.deadline_stats(lateness_ns, step_ns / 1e9, factor)
                            if factor else None)
    result = RunResult(step_index=step_index, time_s=time_s, signals=plan.signals, values=values,
                       metrics=metrics, plan=plan,
                       out_dir=Path(out_dir) if out_dir is not None else None,
                       step_lateness_s=lateness_ns / 1e9 if factor else None)
    if out_dir is not None:
        out = Path(out_dir)
        integer = [instances[sig.split(".", 1)[0]].info.variables[sig.split(".", 1)[1]].type
                   != "Real" for sig in plan.signals]
        write_results_csv(out / "results.csv", step_index, step_ns, plan.signals, values,
                          integer_columns=integer)
        if factor:  # each base step's start time and lateness
            write_results_csv(out / "deadlines.csv", np.arange(n_steps, dtype=np.int64),
                              step_ns, ["step_lateness_s"], (lateness_ns / 1e9)[:, None])
        write_json_atomic(out / "metrics.json", metrics)
    return result


class _SharedChain:
    """A source signal's transforms (its faults), called by each connection from it: one
    faulty signal, which every consumer sees the same. A call with the step and the value
    of the previous one returns its result again, so a second consumer at a step draws no
    second noise sample and pushes no second sample into a delay (before, each consumer
    had its own draws, and adding one changed what the others saw)."""

    __slots__ = ("_chain", "_k", "_in", "_out")

    def __init__(self, chain: Sequence[Transform]) -> None:
        self._chain = tuple(chain)
        self._k: int | None = None
        self._in = self._out = 0.0

    def __call__(self, k: int, t_s: float, value: float) -> float:
        if k == self._k and same_value(value, self._in):
            return self._out
        out = value
        for f in self._chain:
            out = f(k, t_s, out)
        self._k, self._in, self._out = k, value, out
        return out


def _linear(factor: float, offset: float) -> Transform:
    """The connection transform ``value -> factor * value + offset`` (a unit conversion)."""
    def convert(k: int, t_s: float, value: float) -> float:
        return factor * value + offset

    return convert


def _copy_inputs(copies, k: int, t_s: float) -> None:
    for src, si, dst, di, tr in copies:
        v = src[si]
        for f in tr:
            v = f(k, t_s, v)
        dst[di] = v


def _set_all(inst: _Instance, t_s: float) -> None:
    """Set every input of ``inst`` (at initialization)."""
    comp = inst.fmu.component
    for vrs, vals, n, fn, fname in (*inst.set_io, *inst.init_set_io):
        t0 = time.perf_counter_ns()
        status = fn(comp, vrs, n, vals)
        inst.set_ns += time.perf_counter_ns() - t0
        inst.n_set += 1
        if status > 1:
            raise _status_error(inst, fname, t_s, status)


def _get_all(inst: _Instance, t_s: float) -> None:
    comp = inst.fmu.component
    for vrs, vals, n, fn, fname in inst.get_io:
        t0 = time.perf_counter_ns()
        status = fn(comp, vrs, n, vals)
        inst.get_ns += time.perf_counter_ns() - t0
        inst.n_get += 1
        if status > 1:
            raise _status_error(inst, fname, t_s, status)


def _publish_now(inst: _Instance) -> None:
    """Publish a coarse component's outputs as read (Jacobi connections and the recorder
    read the published ones); nothing to do for one at the base step."""
    for vtype, raw in inst.get_arrays.items():
        if inst.pub_arrays[vtype] is not raw:
            ctypes.memmove(inst.pub_arrays[vtype], raw, ctypes.sizeof(raw))


def _split_copies(copies) -> tuple[tuple, tuple]:
    """A slot's connection copies: the plain ones, and those with transforms (with the
    cast of their target's type)."""
    plain = tuple((src, si, dst, di) for src, si, dst, di, tr in copies if not tr)
    casts = {ctypes.c_double: float, ctypes.c_int: int}
    with_tr = tuple((src, si, dst, di, tr, casts[dst._type_]) for src, si, dst, di, tr
                    in copies if tr)
    return plain, with_tr


def _slot(inst: _Instance, copies, lines: InputLines | None = None) -> tuple:
    """Everything the inner loop needs of one instance, as one flat tuple (``lines``: its
    interpolated connections, or None)."""
    plain, with_tr = _split_copies(copies)
    sets = tuple((fn, vrs, n, vals, fname) for vrs, vals, n, fn, fname in inst.set_io)
    gets = tuple((fn, vrs, n, vals, fname) for vrs, vals, n, fn, fname in inst.get_io)
    do_step = inst.me.do_step if inst.me is not None else inst.fmu._functions["fmi2DoStep"]
    return (inst.multiple, plain, with_tr, sets, gets, do_step, inst.fmu.component, lines,
            inst.dostep_ns.append, [0, 0], inst)


def _group_slot(members: Sequence[_Instance], copies, lines: LineSets | None = None) -> tuple:
    """The slot of a group: its components' connection copies, sets and gets (each call
    bound to its component, a failure naming it), their interpolated inputs (``lines``), one
    doStep of the group's integrator; doStep time and I/O counted on the first component."""
    stepper = members[0].me

    def bound(fn, inst, fname):
        component = inst.fmu.component

        def call(_c, vrs, n, vals):
            status = fn(component, vrs, n, vals)
            if status > 1:
                raise _status_error(inst, fname, stepper.t_s, status)
            return status

        return call

    sets, gets = [], []
    for inst in members:
        sets += [(bound(fn, inst, fname), vrs, n, vals, fname)
                 for vrs, vals, n, fn, fname in inst.set_io]
        gets += [(bound(fn, inst, fname), vrs, n, vals, fname)
                 for vrs, vals, n, fn, fname in inst.get_io]
    plain, with_tr = _split_copies(copies)
    first = members[0]
    return (first.multiple, plain, with_tr, tuple(sets), tuple(gets), stepper.do_step, None,
            lines, first.dostep_ns.append, [0, 0], first)


def _set_derivatives(lines: InputLines, c: Any, acc: list, inst: _Instance, t_s: float) -> None:
    """``fmi2SetRealInputDerivatives`` of a component's interpolated inputs (its time counts
    as set time)."""
    t0 = time.perf_counter_ns()
    status = lines.fn(c, lines.vrs, lines.n, lines.orders, lines.derivatives)
    acc[1] += time.perf_counter_ns() - t0
    if status > 1:
        raise _status_error(inst, "fmi2SetRealInputDerivatives", t_s, status)


def _status_error(inst: _Instance, fname: str, t_s: float, status: int,
                  detail: str = "") -> CosimRuntimeError:
    return inst.fail(fname, t_s, f"{detail} with status {status} ({_STATUS[min(status, 5)]})",
                     status)


class ComponentTerminated(Exception):
    """A component ended the simulation: its doStep returned fmi2Discard and
    ``fmi2GetBooleanStatus(fmi2Terminated)`` is true (FMI 2.0, 4.2.3).

    Raised by the stepping loops, caught by the run, which then ends at ``t_k``: the last
    communication point that every component reached.
    """

    def __init__(self, component: str, k: int, t_s: float,
                 last_successful_time_s: float | None) -> None:
        super().__init__(f"component {component!r} ended the simulation at t={t_s!r} s")
        self.component = component
        self.k = k
        self.t_s = t_s
        self.last_successful_time_s = last_successful_time_s


def _status_kind(inst: _Instance, getter: str, kind: int) -> Any:
    """An ``fmi2Get*Status`` value, or None when the FMU does not provide it."""
    try:
        return getattr(inst.fmu, getter)(kind)
    except Exception:  # fmpy raises on any non-OK status; an FMU need not support the kind
        return None


def _do_step_failed(inst: _Instance, k: int, t_s: float, h_s: float,
                    status: int) -> Exception:
    """What a doStep status above fmi2Warning means: the component ending the simulation, or
    an error naming the component, the time, the step and the status (or, for an FMI 3.0
    step the façade refused, :attr:`cosim.fmi3_slave.Fmi3Slave.step_problem`)."""
    if inst.me is not None:  # model exchange: its only non-raising failure is an end
        return ComponentTerminated(inst.me.terminated_by or inst.name, k, t_s,
                                   inst.me.terminated_at_s)
    problem = getattr(inst.fmu, "step_problem", None)
    if problem is not None:  # FMI 3.0: the FMU returned fmi3OK, but the step is unusable
        return inst.fail("fmi2DoStep", t_s, f" (step {h_s!r} s; {problem})")
    if status == FMI2_DISCARD:
        from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

        # pythonfmu reports every do_step that returns False as fmi2Discard with fmi2Terminated
        # true, also a failed one (measured with pythonfmu 0.7), so a step in which the FMU
        # logged an error failed, whatever the flag says (an error it logged at an earlier
        # step and carried on from does not count)
        logged_error = inst.logs.error_k.get(inst.name) == k
        if not logged_error and _status_kind(inst, "getBooleanStatus", fmi2Terminated):
            return ComponentTerminated(inst.name, k, t_s, _status_kind(
                inst, "getRealStatus", fmi2LastSuccessfulTime))
        flag = ("terminateSimulation false" if inst.info.fmi_version == "3.0"
                else "not fmi2Terminated")
        why = ("it logged an error" if logged_error else
               f"{flag}, so the FMU did not end the simulation")
        return _status_error(inst, "fmi2DoStep", t_s, status,
                             f" (step {h_s!r} s; {why}: the step failed)")
    return _status_error(inst, "fmi2DoStep", t_s, status, f" (step {h_s!r} s)")


def _end_step(k: int, n_steps: int, rec_m: int, rec_pairs, publish) -> None:
    """After the doSteps of base step ``k``: publish the coarse components whose step ends
    at ``t_k+1`` (or at the stop time), then record the row of ``t_k+1`` when it is one.
    ``k = -1``: after initialization, publish every coarse component (``rec_m = 0``: no row).
    """
    for m, pairs in publish:
        if (k + 1) % m == 0 or k + 1 == n_steps:
            for pub, raw, size in pairs:
                ctypes.memmove(pub, raw, size)
    if not rec_m:
        return
    if rec_m == 1 or (k + 1) % rec_m == 0:
        row = (k + 1) // rec_m
        for view, buf in rec_pairs:
            buf[row] = view
    elif k + 1 == n_steps:  # the final state, between two record points
        for view, buf in rec_pairs:
            buf[-1] = view


def _loop_gauss_seidel(slots, k0, k1, n_steps, step_ns, rec_m, rec_pairs, publish, logs):
    """Gauss-Seidel steps ``k0 <= k < k1``: per component in order set, doStep, get."""
    pc = time.perf_counter_ns
    end_step = _end_step
    for k in range(k0, k1):
        t_s = k * step_ns / 1e9
        logs.k = k
        for m, plain, with_tr, sets, gets, do_step, c, lines, append, acc, inst in slots:
            if k % m:
                continue
            for src, si, dst, di in plain:
                dst[di] = src[si]
            for src, si, dst, di, tr, cast in with_tr:
                v = src[si]
                for f in tr:
                    v = f(k, t_s, v)
                dst[di] = cast(v)
            if lines is not None:
                lines.update(k)
            for fn, vrs, n, vals, fname in sets:
                t0 = pc()
                status = fn(c, vrs, n, vals)
                acc[1] += pc() - t0
                if status > 1:
                    raise _status_error(inst, fname, t_s, status)
            if lines is not None:
                _set_derivatives(lines, c, acc, inst, t_s)
            h_s = min(m, n_steps - k) * step_ns / 1e9
            t0 = pc()
            status = do_step(c, t_s, h_s, 1)
            append(pc() - t0)
            if status > 1:
                raise _do_step_failed(inst, k, t_s, h_s, status)
            for fn, vrs, n, vals, fname in gets:
                t0 = pc()
                status = fn(c, vrs, n, vals)
                acc[0] += pc() - t0
                if status > 1:  # the outputs of the step's end, where the model is
                    raise _status_error(inst, fname, (k + min(m, n_steps - k)) * step_ns / 1e9,
                                        status)
        end_step(k, n_steps, rec_m, rec_pairs, publish)


def _loop_jacobi(slots, k0, k1, n_steps, step_ns, rec_m, rec_pairs, publish, logs):
    """Jacobi steps ``k0 <= k < k1``: all copies and sets, then all doSteps, then all gets."""
    pc = time.perf_counter_ns
    end_step = _end_step
    for k in range(k0, k1):
        t_s = k * step_ns / 1e9
        logs.k = k
        due = [slot for slot in slots if k % slot[0] == 0]
        for _m, plain, with_tr, _s, _g, _d, _c, lines, *_rest in due:
            for src, si, dst, di in plain:
                dst[di] = src[si]
            for src, si, dst, di, tr, cast in with_tr:
                v = src[si]
                for f in tr:
                    v = f(k, t_s, v)
                dst[di] = cast(v)
            if lines is not None:
                lines.update(k)
        for _m, _p, _w, sets, _g, _d, c, lines, _a, acc, inst in due:
            for fn, vrs, n, vals, fname in sets:
                t0 = pc()
                status = fn(c, vrs, n, vals)
                acc[1] += pc() - t0
                if status > 1:
                    raise _status_error(inst, fname, t_s, status)
            if lines is not None:
                _set_derivatives(lines, c, acc, inst, t_s)
        for m, _p, _w, _s, _g, do_step, c, _, append, _acc, inst in due:
            h_s = min(m, n_steps - k) * step_ns / 1e9
            t0 = pc()
            status = do_step(c, t_s, h_s, 1)
            append(pc() - t0)
            if status > 1:
                raise _do_step_failed(inst, k, t_s, h_s, status)
        for m, _p, _w, _s, gets, _d, c, _, _a, acc, inst in due:
            for fn, vrs, n, vals, fname in gets:
                t0 = pc()
                status = fn(c, vrs, n, vals)
                acc[0] += pc() - t0
                if status > 1:  # the outputs of the step's end, where the model is
                    raise _status_error(inst, fname, (k + min(m, n_steps - k)) * step_ns / 1e9,
                                        status)
        end_step(k, n_steps, rec_m, rec_pairs, publish)


def _metrics(system: SystemConfig, plan: Plan, instances: Mapping[str, _Instance],
             loop_ns: int, setup_ns: int, stop_s: float, time_s: np.ndarray,
             values: np.ndarray, wait_ns: int = 0) -> dict[str, Any]:
    components = {}
    fmu_ns = 0
    for name in plan.order:
        inst = instances[name]
        d = np.frombuffer(inst.dostep_ns, dtype=np.int64) if len(inst.dostep_ns) else np.zeros(0)
        fmu_ns += int(d.sum()) + inst.get_ns + inst.set_ns
        components[name] = {
            "fmi_version": inst.info.fmi_version,
            "interface": inst.interface,
            "step_multiple": inst.multiple,
            "interpolated_inputs": inst.interpolated_inputs,
            "do_step": timing_stats_us(d),
            "get_total_us": inst.get_ns / 1e3,
            "set_total_us": inst.set_ns / 1e3,
            "n_get_calls": inst.n_get,
            "n_set_calls": inst.n_set,
            "get_mean_us": inst.get_ns / 1e3 / inst.n_get if inst.n_get else None,
            "set_mean_us": inst.set_ns / 1e3 / inst.n_set if inst.n_set else None,
        }
        if inst.group is not None:
            components[name]["group"] = inst.group
        if inst.me is not None and inst.member_index == 0:  # a group's: on its first
            components[name]["model_exchange"] = inst.me.summary()
    columns = {s: values[:, j] for j, s in enumerate(plan.signals)}
    return {
        "system": str(system.path) if system.path else None,
        "algorithm": system.simulation.algorithm,
        "order": list(plan.order),
        "broken_connections": list(plan.broken_connections),
        "notes": list(plan.notes),
        "step_size_s": system.simulation.step_size_s,
        "stop_time_s": stop_s,
        "n_steps": round(stop_s * 1e9 / system.simulation.step_ns),
        "wall_time_s": loop_ns / 1e9,
        "setup_time_s": setup_ns / 1e9,
        "real_time_factor": stop_s / (loop_ns / 1e9) if loop_ns else None,
        "fmu_call_time_s": fmu_ns / 1e9,
        # a paced run's waits for the wall clock are not the master's work
        "master_overhead": (loop_ns - wait_ns) / fmu_ns if fmu_ns else None,
        "components": components,
        "metrics": configured_metrics(system.metrics, time_s, columns),
    }
