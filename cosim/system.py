"""The TOML system file of ``pipcosim run``: parse and validate into frozen dataclasses.

The format is described in ARCHITECTURE.md ("System file"). Everything that can be checked
without opening an FMU is checked here (step sizes, stop time, names of the form
``component.variable``, known components, metric settings); variable names are checked against
the FMUs' model descriptions by :func:`cosim.master.check_system` before any FMU is
instantiated.

Times are kept as integer nanoseconds as well as seconds: the base step must be a whole number
of nanoseconds, every component step an integer multiple of the base step, and the stop time a
whole number of base steps. The master's time is then ``k * step_ns`` exactly.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from cosim.errors import CosimValueError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ALGORITHMS = ("gauss-seidel", "jacobi")
INTERFACES = ("co-simulation", "model-exchange")
"""``[components.NAME] interface``: the FMI interface of the FMU that the master uses."""
INPUT_INTERPOLATIONS = ("hold", "linear")
"""``[components.NAME] input_interpolation``: what a component is given of its connected
continuous Real inputs over a step: the value at the step's start, held (FMI's default), or a
line through the last two outputs of each source that reached it: for a co-simulation FMU
the value and the line's slope (``fmi2SetRealInputDerivatives``; the FMU must declare
``canInterpolateInputs``), a model-exchange one is set to the line wherever it is evaluated."""
MAX_REAL_TIME_FACTOR = 1000.0
METRIC_KINDS = ("tracking", "latency")
StartValue = float | int | bool | str


def _relative_tolerance(value: Any, what: str) -> float | None:
    """An integrator's relative tolerance: None, or a number in (0, 1) as a float."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value < 1.0:
        raise CosimValueError(f"{what}: expected a number in (0, 1), got {value!r}")
    return float(value)


def seconds_to_ns(value_s: float, what: str) -> int:
    """Convert seconds to integer nanoseconds, refusing values that are not whole nanoseconds.

    Parameters
    ----------
    value_s : float
        Time in seconds.
    what : str
        Name of the setting, for the error message.

    Returns
    -------
    int
        The time in nanoseconds.
    """
    if isinstance(value_s, bool) or not isinstance(value_s, (int, float)):
        raise CosimValueError(f"{what}: expected a number of seconds, got {value_s!r}")
    if not math.isfinite(value_s):
        raise CosimValueError(f"{what}: expected a finite number of seconds, got {value_s!r}")
    exact = value_s * 1e9
    ns = round(exact)
    if abs(ns - exact) > 1e-3 + 1e-12 * abs(exact):
        raise CosimValueError(f"{what}: {value_s!r} s is not a whole number of nanoseconds")
    return int(ns)


def split_signal(signal: str, what: str) -> tuple[str, str]:
    """Split ``"component.variable"`` at the first dot (variable names may contain dots)."""
    if not isinstance(signal, str) or "." not in signal:
        raise CosimValueError(f"{what}: expected 'component.variable', got {signal!r}")
    component, variable = signal.split(".", 1)
    if not component or not variable:
        raise CosimValueError(f"{what}: expected 'component.variable', got {signal!r}")
    return component, variable


def _frozen_mapping(value: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(value or {}))


@dataclass(frozen=True)
class SimulationConfig:
    """The ``[simulation]`` table.

    Attributes
    ----------
    step_size_s : float
        Base communication step.
    stop_time_s : float
        End of the run (the run starts at 0).
    algorithm : str
        ``"gauss-seidel"`` (default; order from the connections) or ``"jacobi"``.
    real_time_factor : float or None
        None (default): step as fast as possible. A number > 0: pace the steps to the wall
        clock, that many simulated seconds per wall-clock second (1 = real time), and report
        the missed step deadlines (:mod:`cosim.pacing`).
    """

    step_size_s: float
    stop_time_s: float
    algorithm: str = "gauss-seidel"
    real_time_factor: float | None = None

    def __post_init__(self) -> None:
        step_ns = seconds_to_ns(self.step_size_s, "simulation.step_size_s")
        if step_ns <= 0:
            raise CosimValueError(
                f"simulation.step_size_s: expected > 0, got {self.step_size_s!r}"
            )
        stop_ns = seconds_to_ns(self.stop_time_s, "simulation.stop_time_s")
        if stop_ns <= 0:
            raise CosimValueError(
                f"simulation.stop_time_s: expected > 0, got {self.stop_time_s!r}"
            )
        if stop_ns % step_ns:
            raise CosimValueError(
                f"simulation.stop_time_s: {self.stop_time_s!r} s is not a whole number of "
                f"base steps ({self.step_size_s!r} s)"
            )
        if self.algorithm not in ALGORITHMS:
            raise CosimValueError(
                f"simulation.algorithm: expected one of {ALGORITHMS}, got {self.algorithm!r}"
            )
        f = self.real_time_factor
        if f is not None and (isinstance(f, bool) or not isinstance(f, (int, float))
                              or not math.isfinite(f) or not 0.0 < f <= MAX_REAL_TIME_FACTOR):
            raise CosimValueError(
                f"simulation.real_time_factor: expected a number in (0, {MAX_REAL_TIME_FACTOR:g}]"
                f" (1 = real time) or none, got {f!r}"
            )
        if f is not None:
            object.__setattr__(self, "real_time_factor", float(f))

    @property
    def step_ns(self) -> int:
        """Base step in integer nanoseconds."""
        return seconds_to_ns(self.step_size_s, "simulation.step_size_s")

    @property
    def n_steps(self) -> int:
        """Number of base steps from 0 to the stop time."""
        return seconds_to_ns(self.stop_time_s, "simulation.stop_time_s") // self.step_ns


@dataclass(frozen=True)
class ComponentConfig:
    """One ``[components.NAME]`` table.

    Attributes
    ----------
    name : str
        Instance name (no dots).
    fmu_path : Path
        Absolute path of the ``.fmu`` file.
    step_multiple : int
        Communication step of this component as a multiple of the base step (>= 1).
    start : Mapping[str, float | int | bool | str]
        Start values and parameters by variable name.
    interface : {"co-simulation", "model-exchange"} or None
        Which FMI interface of the FMU to use; None: co-simulation when the FMU has it, else
        model exchange (integrated by the master, :mod:`cosim.model_exchange`).
    relative_tolerance : float or None
        Model exchange only: the integrator's relative tolerance (None:
        :data:`cosim.model_exchange.DEFAULT_RELATIVE_TOLERANCE`).
    input_interpolation : {"hold", "linear"}
        Hold each connected continuous Real input over a step, or give it a line
        (:data:`INPUT_INTERPOLATIONS`, :mod:`cosim.input_lines`).
    """

    name: str
    fmu_path: Path
    step_multiple: int = 1
    start: Mapping[str, StartValue] = field(default_factory=dict)
    interface: str | None = None
    relative_tolerance: float | None = None
    input_interpolation: str = "hold"

    def __post_init__(self) -> None:
        if not self.name or "." in self.name:
            raise CosimValueError(f"components: invalid component name {self.name!r} (no dots)")
        if isinstance(self.step_multiple, bool) or not isinstance(self.step_multiple, int):
            raise CosimValueError(
                f"components.{self.name}.step_multiple: expected an int, got "
                f"{self.step_multiple!r}"
            )
        if self.step_multiple < 1:
            raise CosimValueError(
                f"components.{self.name}: step multiple must be >= 1, got {self.step_multiple}"
            )
        for key, value in dict(self.start).items():
            if not isinstance(value, (bool, int, float, str)):
                raise CosimValueError(
                    f"components.{self.name}.start.{key}: expected a number, bool or string, "
                    f"got {value!r}"
                )
        if self.interface not in INTERFACES + (None,):
            raise CosimValueError(f"components.{self.name}.interface: expected one of "
                                  f"{list(INTERFACES)}, got {self.interface!r}")
        tol = _relative_tolerance(self.relative_tolerance,
                                  f"components.{self.name}.relative_tolerance")
        if tol is not None:
            if self.interface == "co-simulation":
                raise CosimValueError(
                    f"components.{self.name}.relative_tolerance: only a model-exchange "
                    f"component is integrated by the master (interface is 'co-simulation')")
            object.__setattr__(self, "relative_tolerance", float(tol))
        if self.input_interpolation not in INPUT_INTERPOLATIONS:
            raise CosimValueError(f"components.{self.name}.input_interpolation: expected one of "
                                  f"{list(INPUT_INTERPOLATIONS)}, got {self.input_interpolation!r}")
        object.__setattr__(self, "start", _frozen_mapping(self.start))
        object.__setattr__(self, "fmu_path", Path(self.fmu_path))


@dataclass(frozen=True)
class GroupConfig:
    """One ``[groups.NAME]`` table: model-exchange components integrated together.

    Their states are one system for one CVode, and their connections to each other are
    passed wherever the integrator evaluates them, with no communication step between them
    (strong coupling); connections to the rest of the system are passed at the group's
    communication points as any other (:mod:`cosim.model_exchange`).

    Attributes
    ----------
    name : str
        Group name (no dots, not a component's name).
    components : tuple of str
        Its components (at least two; each in one group at most), all run as model exchange
        at one communication step.
    relative_tolerance : float or None
        The integrator's relative tolerance (None:
        :data:`cosim.model_exchange.DEFAULT_RELATIVE_TOLERANCE`).
    """

    name: str
    components: tuple[str, ...]
    relative_tolerance: float | None = None

    def __post_init__(self) -> None:
        what = f"groups.{self.name}"
        if not self.name or "." in self.name:
            raise CosimValueError(f"groups: invalid group name {self.name!r} (no dots)")
        members = self.components
        if (isinstance(members, str) or not all(isinstance(m, str) for m in members)):
            raise CosimValueError(f"{what}.components: expected a list of component names, "
                                  f"got {members!r}")
        members = tuple(members)
        if len(members) < 2 or len(set(members)) != len(members):
            raise CosimValueError(f"{what}.components: expected two or more different "
                                  f"components, got {list(members)}")
        object.__setattr__(self, "components", members)
        object.__setattr__(self, "relative_tolerance", _relative_tolerance(
            self.relative_tolerance, f"{what}.relative_tolerance"))


@dataclass(frozen=True)
class ConnectionConfig:
    """One ``[[connections]]`` entry: ``source`` output feeds ``target`` input."""

    source: str
    target: str

    def __post_init__(self) -> None:
        split_signal(self.source, "connections.from")
        split_signal(self.target, "connections.to")

    @property
    def source_component(self) -> str:
        return split_signal(self.source, "connections.from")[0]

    @property
    def source_variable(self) -> str:
        return split_signal(self.source, "connections.from")[1]

    @property
    def target_component(self) -> str:
        return split_signal(self.target, "connections.to")[0]

    @property
    def target_variable(self) -> str:
        return split_signal(self.target, "connections.to")[1]


@dataclass(frozen=True)
class RecordConfig:
    """The ``[record]`` table.

    Attributes
    ----------
    signals : tuple of str or None
        Signals ``component.variable`` to record; ``None`` records every output of every
        component that the master can record (Real, Integer, Boolean scalars).
    interval_multiple : int
        Record every this many base steps (``interval_s`` in the file; default every step).
    """

    signals: tuple[str, ...] | None = None
    interval_multiple: int = 1

    def __post_init__(self) -> None:
        if self.signals is not None:
            object.__setattr__(self, "signals", tuple(self.signals))
            for s in self.signals:
                split_signal(s, "record.signals")
            if len(set(self.signals)) != len(self.signals):
                raise CosimValueError("record.signals: a signal is listed twice")
        if self.interval_multiple < 1:
            raise CosimValueError(
                f"record.interval_s: expected >= one base step, got multiple "
                f"{self.interval_multiple}"
            )


def _check_metric_start(name: str, start_s: Any) -> None:
    if (isinstance(start_s, bool) or not isinstance(start_s, (int, float))
            or not math.isfinite(start_s) or start_s < 0):
        raise CosimValueError(f"metrics.{name}.start_s: expected a finite number of seconds "
                              f">= 0, got {start_s!r}")


@dataclass(frozen=True)
class TrackingMetric:
    """``kind = "tracking"``: RMSE, MAE and max |actual - reference| from ``start_s`` on."""

    name: str
    actual: str
    reference: str
    start_s: float = 0.0

    def __post_init__(self) -> None:
        split_signal(self.actual, f"metrics.{self.name}.actual")
        split_signal(self.reference, f"metrics.{self.name}.reference")
        _check_metric_start(self.name, self.start_s)

    @property
    def signals(self) -> tuple[str, ...]:
        return (self.actual, self.reference)


@dataclass(frozen=True)
class LatencyMetric:
    """``kind = "latency"``: time from the first step change of ``input`` to the first response
    of ``output``; both are changes by more than ``threshold`` from the value at ``start_s``."""

    name: str
    input: str
    output: str
    threshold: float = 1e-9
    start_s: float = 0.0

    def __post_init__(self) -> None:
        split_signal(self.input, f"metrics.{self.name}.input")
        split_signal(self.output, f"metrics.{self.name}.output")
        if not (isinstance(self.threshold, (int, float)) and self.threshold > 0):
            raise CosimValueError(f"metrics.{self.name}.threshold: expected > 0, got "
                                  f"{self.threshold!r}")
        _check_metric_start(self.name, self.start_s)

    @property
    def signals(self) -> tuple[str, ...]:
        return (self.input, self.output)


MetricConfig = TrackingMetric | LatencyMetric


def empty_metrics(system: SystemConfig) -> list[str]:
    """Messages for the metrics that start at or after the stop time (so have no samples).

    A system file with such a metric is refused (:func:`parse_system`); a shorter stop time
    given later (``pipcosim run --stop-time``, :meth:`SystemConfig.with_stop_time`) can make
    a metric empty, which the master reports as a note and a warning instead: the run itself
    is fine, only that metric's values are null.
    """
    stop = system.simulation.stop_time_s
    return [f"metrics.{m.name}: start_s = {m.start_s:g} s is at or after the stop time "
            f"{stop:g} s, so the metric has no samples (its values are null)"
            for m in system.metrics if m.start_s >= stop]


@dataclass(frozen=True)
class FaultConfig:
    """One ``[[faults]]`` entry, kept generic: the fault-injection module interprets ``kind``
    and ``settings`` (see :mod:`cosim.master` for the extension point).

    Attributes
    ----------
    signal : str
        ``component.variable`` of an output, or a bare component name for CAN-link faults.
    kind : str
        Fault kind (``dropout``, ``bias``, ..., ``can_latency``, ...).
    start_s, end_s : float
        Active window; ``end_s = inf`` when not given.
    settings : Mapping[str, Any]
        Every other key of the entry (``mode``, ``offset``, ``seed``, ...).
    """

    signal: str
    kind: str
    start_s: float = 0.0
    end_s: float = math.inf
    settings: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.signal, str) or not self.signal:
            raise CosimValueError(f"faults.signal: expected a signal name, got {self.signal!r}")
        if not isinstance(self.kind, str) or not self.kind:
            raise CosimValueError(f"faults.kind: expected a fault kind, got {self.kind!r}")
        if not self.start_s <= self.end_s:
            raise CosimValueError(
                f"faults ({self.signal}): start_s {self.start_s} is after end_s {self.end_s}"
            )
        object.__setattr__(self, "settings", _frozen_mapping(self.settings))


@dataclass(frozen=True)
class SystemConfig:
    """A whole system file.

    Attributes
    ----------
    simulation : SimulationConfig
    components : tuple of ComponentConfig
        In file order.
    connections : tuple of ConnectionConfig
    record : RecordConfig
    metrics : tuple of TrackingMetric | LatencyMetric
    faults : tuple of FaultConfig
    path : Path or None
        The file it came from.
    """

    simulation: SimulationConfig
    components: tuple[ComponentConfig, ...]
    connections: tuple[ConnectionConfig, ...] = ()
    record: RecordConfig = field(default_factory=RecordConfig)
    metrics: tuple[MetricConfig, ...] = ()
    faults: tuple[FaultConfig, ...] = ()
    path: Path | None = None
    groups: tuple[GroupConfig, ...] = ()

    def __post_init__(self) -> None:
        for name in ("components", "connections", "metrics", "faults", "groups"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.components:
            raise CosimValueError("components: the system has no components")
        names = [c.name for c in self.components]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise CosimValueError(f"components: duplicate component names {dupes}")
        known = set(names)

        def check(signal: str, what: str) -> None:
            comp = split_signal(signal, what)[0]
            if comp not in known:
                raise CosimValueError(
                    f"{what}: unknown component {comp!r} in {signal!r}; components are "
                    f"{sorted(known)}"
                )

        targets: dict[str, str] = {}
        for c in self.connections:
            check(c.source, "connections.from")
            check(c.target, "connections.to")
            if c.target in targets:
                raise CosimValueError(
                    f"connections: input {c.target!r} is fed twice (from {targets[c.target]!r} "
                    f"and {c.source!r})"
                )
            targets[c.target] = c.source
        in_group: dict[str, str] = {}
        for g in self.groups:
            what = f"groups.{g.name}"
            if g.name in known or g.name in in_group.values():
                raise CosimValueError(f"{what}: the name is taken by a component or another "
                                      f"group")
            for m in g.components:
                if m not in known:
                    raise CosimValueError(f"{what}.components: unknown component {m!r}; "
                                          f"components are {sorted(known)}")
                if m in in_group:
                    raise CosimValueError(f"{what}.components: {m!r} is in group "
                                          f"{in_group[m]!r} already (a component is in one "
                                          f"group at most)")
                in_group[m] = g.name
                comp = self.component(m)
                if comp.relative_tolerance is not None:
                    raise CosimValueError(
                        f"components.{m}.relative_tolerance: {m!r} is integrated by group "
                        f"{g.name!r}; give the tolerance as groups.{g.name}.relative_tolerance")
                if comp.interface == "co-simulation":
                    raise CosimValueError(
                        f"{what}.components: {m!r} is run as co-simulation (its interface), "
                        f"but a group integrates model-exchange components")
            multiples = {self.component(m).step_multiple for m in g.components}
            if len(multiples) > 1:
                raise CosimValueError(f"{what}: its components have different communication "
                                      f"steps; a group steps as one")
        for s in self.record.signals or ():
            check(s, "record.signals")
        for m in self.metrics:
            for s in m.signals:
                check(s, f"metrics.{m.name}")

    def group_of(self, name: str) -> GroupConfig | None:
        """The group component ``name`` is in, or None."""
        for g in self.groups:
            if name in g.components:
                return g
        return None

    def component(self, name: str) -> ComponentConfig:
        """The component called ``name`` (CosimValueError listing the names otherwise)."""
        for c in self.components:
            if c.name == name:
                return c
        raise CosimValueError(
            f"unknown component {name!r}; components are {[c.name for c in self.components]}"
        )

    def with_stop_time(self, stop_time_s: float) -> SystemConfig:
        """A copy with another stop time (validated like the file's)."""
        return _replace(self, simulation=_replace(self.simulation, stop_time_s=stop_time_s))

    def with_algorithm(self, algorithm: str) -> SystemConfig:
        """A copy run with another master algorithm (``gauss-seidel`` or ``jacobi``)."""
        return _replace(self, simulation=_replace(self.simulation, algorithm=algorithm))

    def with_real_time_factor(self, factor: float | None) -> SystemConfig:
        """A copy paced at ``factor`` x real time (None: as fast as possible)."""
        return _replace(self, simulation=_replace(self.simulation, real_time_factor=factor))


def _replace(config: Any, **changes: Any) -> Any:
    """A copy of a frozen config with some fields changed (validated again)."""
    from dataclasses import replace

    return replace(config, **changes)


# --------------------------------------------------------------------------- parsing

_TOP_KEYS = {"simulation", "components", "connections", "record", "metrics", "faults",
             "groups"}


def _table(value: Any, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise CosimValueError(f"{what}: expected a table, got {type(value).__name__}")
    return value


def _reject_unknown(table: Mapping[str, Any], allowed: set[str], what: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise CosimValueError(f"{what}: unknown keys {unknown}; allowed are {sorted(allowed)}")


def _number(table: Mapping[str, Any], key: str, what: str, default: Any = None) -> Any:
    if key not in table:
        if default is None:
            raise CosimValueError(f"{what}.{key}: missing")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CosimValueError(f"{what}.{key}: expected a number, got {value!r}")
    return float(value)


def _multiple(value_s: float, step_ns: int, what: str) -> int:
    ns = seconds_to_ns(value_s, what)
    if ns <= 0 or ns % step_ns:
        raise CosimValueError(
            f"{what}: {value_s!r} s is not a positive integer multiple of the base step "
            f"({step_ns / 1e9!r} s)"
        )
    return ns // step_ns


def parse_system(data: Mapping[str, Any], base_dir: Path | str = ".",
                 path: Path | None = None) -> SystemConfig:
    """Build a :class:`SystemConfig` from an already-parsed TOML document.

    Parameters
    ----------
    data : Mapping
        The TOML document.
    base_dir : Path or str
        Directory that relative FMU paths are relative to.
    path : Path or None
        Recorded as :attr:`SystemConfig.path`.
    """
    base_dir = Path(base_dir)
    _reject_unknown(data, _TOP_KEYS, "system file")
    sim_t = _table(data.get("simulation", None) or {}, "simulation")
    if not sim_t:
        raise CosimValueError("simulation: missing table [simulation]")
    _reject_unknown(sim_t, {"step_size_s", "stop_time_s", "algorithm", "real_time_factor"},
                    "simulation")
    sim = SimulationConfig(
        step_size_s=_number(sim_t, "step_size_s", "simulation"),
        stop_time_s=_number(sim_t, "stop_time_s", "simulation"),
        algorithm=str(sim_t.get("algorithm", "gauss-seidel")).lower().replace("_", "-"),
        real_time_factor=sim_t.get("real_time_factor"),
    )
    step_ns = sim.step_ns

    comps = []
    for name, ct in _table(data.get("components", {}), "components").items():
        what = f"components.{name}"
        ct = _table(ct, what)
        _reject_unknown(ct, {"fmu", "step_size_s", "start", "interface", "relative_tolerance",
                             "input_interpolation"}, what)
        if not isinstance(ct.get("fmu"), str):
            raise CosimValueError(f"{what}.fmu: expected the path of an .fmu file")
        fmu_path = Path(ct["fmu"])
        if not fmu_path.is_absolute():
            fmu_path = (base_dir / fmu_path).resolve()
        multiple = 1
        if "step_size_s" in ct:
            multiple = _multiple(_number(ct, "step_size_s", what), step_ns, f"{what}.step_size_s")
        comps.append(ComponentConfig(name=name, fmu_path=fmu_path, step_multiple=multiple,
                                     start=_table(ct.get("start", {}), f"{what}.start"),
                                     interface=ct.get("interface"),
                                     relative_tolerance=ct.get("relative_tolerance"),
                                     input_interpolation=ct.get("input_interpolation", "hold")))

    conns = []
    raw_conns = data.get("connections", [])
    if not isinstance(raw_conns, list):
        raise CosimValueError("connections: expected an array of tables [[connections]]")
    for i, c in enumerate(raw_conns):
        c = _table(c, f"connections[{i}]")
        _reject_unknown(c, {"from", "to"}, f"connections[{i}]")
        if "from" not in c or "to" not in c:
            raise CosimValueError(f"connections[{i}]: needs both 'from' and 'to'")
        conns.append(ConnectionConfig(source=c["from"], target=c["to"]))

    rec_t = _table(data.get("record", {}), "record")
    _reject_unknown(rec_t, {"signals", "interval_s"}, "record")
    signals = rec_t.get("signals")
    if signals is not None and not (isinstance(signals, list)
                                    and all(isinstance(s, str) for s in signals)):
        raise CosimValueError("record.signals: expected a list of 'component.variable' strings")
    rec_multiple = 1
    if "interval_s" in rec_t:
        rec_multiple = _multiple(_number(rec_t, "interval_s", "record"), step_ns,
                                 "record.interval_s")
    record = RecordConfig(signals=tuple(signals) if signals is not None else None,
                          interval_multiple=rec_multiple)

    metrics: list[MetricConfig] = []
    for name, mt in _table(data.get("metrics", {}), "metrics").items():
        what = f"metrics.{name}"
        mt = _table(mt, what)
        kind = mt.get("kind")
        if kind == "tracking":
            _reject_unknown(mt, {"kind", "actual", "reference", "start_s"}, what)
            for key in ("actual", "reference"):
                if key not in mt:
                    raise CosimValueError(f"{what}.{key}: missing")
            metrics.append(TrackingMetric(name=name, actual=mt["actual"],
                                          reference=mt["reference"],
                                          start_s=_number(mt, "start_s", what, 0.0)))
        elif kind == "latency":
            _reject_unknown(mt, {"kind", "input", "output", "threshold", "start_s"}, what)
            for key in ("input", "output"):
                if key not in mt:
                    raise CosimValueError(f"{what}.{key}: missing")
            metrics.append(LatencyMetric(name=name, input=mt["input"], output=mt["output"],
                                         threshold=_number(mt, "threshold", what, 1e-9),
                                         start_s=_number(mt, "start_s", what, 0.0)))
        else:
            raise CosimValueError(f"{what}.kind: expected one of {METRIC_KINDS}, got {kind!r}")

    faults = []
    raw_faults = data.get("faults", [])
    if not isinstance(raw_faults, list):
        raise CosimValueError("faults: expected an array of tables [[faults]]")
    for i, f in enumerate(raw_faults):
        f = dict(_table(f, f"faults[{i}]"))
        for key in ("signal", "kind"):
            if key not in f:
                raise CosimValueError(f"faults[{i}].{key}: missing")
        signal, kind = f.pop("signal"), f.pop("kind")
        start_s = _number(f, "start_s", f"faults[{i}]", 0.0)
        end_s = _number(f, "end_s", f"faults[{i}]", math.inf)
        f.pop("start_s", None)
        f.pop("end_s", None)
        faults.append(FaultConfig(signal=signal, kind=kind, start_s=start_s, end_s=end_s,
                                  settings=f))

    groups = []
    for name, gt in _table(data.get("groups", {}), "groups").items():
        what = f"groups.{name}"
        gt = _table(gt, what)
        _reject_unknown(gt, {"components", "relative_tolerance"}, what)
        if "components" not in gt:
            raise CosimValueError(f"{what}.components: missing")
        if not isinstance(gt["components"], list):
            raise CosimValueError(f"{what}.components: expected a list of component names, "
                                  f"got {gt['components']!r}")
        groups.append(GroupConfig(name=name, components=tuple(gt["components"]),
                                  relative_tolerance=gt.get("relative_tolerance")))

    system = SystemConfig(simulation=sim, components=tuple(comps), connections=tuple(conns),
                          record=record, metrics=tuple(metrics), faults=tuple(faults),
                          path=path, groups=tuple(groups))
    empty = empty_metrics(system)
    if empty:  # in the file itself: a mistake (a shorter --stop-time later is only warned)
        raise CosimValueError(f"{empty[0]}; give a start_s before simulation.stop_time_s")
    return system


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; CosimValueError naming the file if it is not UTF-8 or not TOML."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise CosimValueError(f"{path}: not UTF-8 text (TOML files are UTF-8): byte "
                              f"{exc.object[exc.start]:#04x} at position {exc.start}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CosimValueError(f"{path}: not valid TOML: {exc}") from exc


def is_ssp_path(path: Path | str) -> bool:
    """Whether ``path`` names an SSP: a ``.ssp`` file or a folder with ``SystemStructure.ssd``."""
    path = Path(path)
    return path.suffix.lower() == ".ssp" or (path.is_dir()
                                             and (path / "SystemStructure.ssd").is_file())


def system_document(path: Path | str) -> tuple[dict[str, Any], Path]:
    """The document of a system file (its TOML data) or of an SSP (:mod:`cosim.ssp`, the
    archive extracted once into its cache), and the folder relative FMU paths are relative
    to: what :func:`parse_system` reads.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    CosimValueError
        The file is not valid TOML, or not a valid SSP.
    """
    path = Path(path)
    if is_ssp_path(path):
        from cosim.ssp import cached_ssp_document  # cosim.ssp builds on this module

        return cached_ssp_document(path)
    if not path.is_file():
        raise FileNotFoundError(f"system file not found: {path}")
    return read_toml(path), path.resolve().parent


def load_system(path: Path | str) -> SystemConfig:
    """Read and validate a system file or an SSP (with its own step size and stop time);
    relative FMU paths are relative to the file.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    CosimValueError
        The file is not valid TOML or not a valid system.
    """
    path = Path(path)
    data, base_dir = system_document(path)
    try:
        return parse_system(data, base_dir=base_dir, path=path.resolve())
    except CosimValueError as exc:
        raise CosimValueError(f"{path}: {exc}") from exc
