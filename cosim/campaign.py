"""Fault-injection campaigns: a grid of co-simulation scenarios run on dask.distributed.

Campaign spec (TOML; relative paths are relative to the spec file)::

    system = "../systems/prosthesis.toml"  # base system, a system file or an SSP archive
                                           # (unless [grid] controllers is given)
    stop_time_s = 10.0                     # overrides the system's stop time (optional)
    gait_component = "gait"                # component that subjects/speeds_mps apply to
    include_nominal = true                 # one fault-free scenario per grid point
    [grid]
    subjects = [1001, 1002]                # -> start value gait.subject_seed
    speeds_mps = [1.1]                     # -> gait.speed_mps (and speed_start/end_mps if set)
    controllers = { pip = "../systems/prosthesis.toml", baseline = "..." }  # or a list of files
    severities = [0.5, 1.0, 2.0]           # multiplier of each fault's magnitude
    faults = [ { signal = "gait.heel_pressure_mbar", kind = "bias", offset = 200.0,
                 start_s = 2.0 }, ... ]    # a fault may give `signals = [...]` instead of
                                           # `signal`: one fault per signal; or `group =
                                           # [...]` (and a `label`): one fault on all of
                                           # them at once, as when a device or its link
                                           # fails (its settings apply to each signal)
    [grid.parameters]                      # any other start value axis, "comp.var" = [...]
    "controller.lookahead_s" = [0.0, 0.02]

Scenarios are the product controllers x subjects x speeds x parameters x (nominal + faults x
severities). Each has a stable id: the first 12 hex digits of the SHA-1 of its parameters as
canonical JSON (controller name and the system path as written in the spec, start values, the
scaled fault, severity, stop time), so ids survive moving the campaign directory.

Severity mapping (the fault setting multiplied by the severity ``s``):

==============  ===========================================================================
bias            ``offset * s``
drift           ``rate_per_s * s``
gain            ``factor -> 1 + (factor - 1) * s``  (the deviation from 1 scales)
noise           ``sd * s``
spikes          ``amplitude * s`` (``rate_hz`` unchanged)
delay           ``delay_s * s``, rounded to a whole number of base steps
quantize        ``step * s``
dropout, stuck  the window duration ``end_s - start_s`` scales (needs a finite ``end_s``)
can_latency     ``latency_s * s``
can_jitter      ``jitter_s * s``
can_loss        ``probability * s`` (capped at 0.999) and ``burst_s * s``
==============  ===========================================================================

Outputs in DIR: ``scenarios/<id>.json`` (one per scenario, written atomically as it finishes;
a re-run skips scenarios with a result file), ``scenarios.csv``, ``summary.md``,
``plots/degradation_<kind>.png`` (error against severity per fault kind, severity 0 = nominal)
and ``campaign.json`` (counts and timing).

Any system works: the columns are the scenario parameters, every configured metric of the
system (``<metric>_rmse``, ``_mae``, ``_max`` for tracking, ``<metric>_latency_s`` for
latency), and, when those signals are recorded, the prosthesis columns ``est_mae_deg`` (MAE of
``controller.ankle_angle_deg_est`` against ``gait.ankle_angle_deg``), ``est_sd_mean_deg``
(mean of ``controller.ankle_angle_deg_sd``) and ``cmd_nan_count`` (NaN samples of
``controller.ankle_angle_cmd_deg``), all from the first tracking metric's ``start_s`` on.
"""

from __future__ import annotations

import atexit
import csv
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import threading
import time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import CosimValueError
from cosim.faults import CAN_KINDS, FAULT_KINDS
from cosim.outpaths import check_output_dir
from cosim.results import write_json_atomic
from cosim.shipping import (
    check_project,
    file_sha256,
    forget_uploads,
    pack_system,
    project_fingerprint,
    unpack_system,
    upload,
    worker_directory,
)
from cosim.system import FaultConfig, SystemConfig, load_system, read_toml, system_document

EST_SIGNAL = "controller.ankle_angle_deg_est"
TRUTH_SIGNAL = "gait.ankle_angle_deg"
SD_SIGNAL = "controller.ankle_angle_deg_sd"
CMD_SIGNAL = "controller.ankle_angle_cmd_deg"

_TOP_KEYS = {"system", "stop_time_s", "gait_component", "include_nominal", "grid"}
_GRID_KEYS = {"subjects", "speeds_mps", "controllers", "severities", "faults", "parameters",
              "stop_time_s"}
_FAULT_BASE_KEYS = {"signal", "signals", "group", "label", "kind", "start_s", "end_s"}
#: fault kind -> settings multiplied by the severity
SEVERITY_SETTINGS: Mapping[str, tuple[str, ...]] = {
    "bias": ("offset",), "drift": ("rate_per_s",), "gain": ("factor",), "noise": ("sd",),
    "spikes": ("amplitude",), "delay": ("delay_s",), "quantize": ("step",),
    "dropout": (), "stuck": (), "can_latency": ("latency_s",), "can_jitter": ("jitter_s",),
    "can_loss": ("probability", "burst_s"),
}


# --------------------------------------------------------------------------- spec


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """A parsed campaign spec (see the module docstring).

    Attributes
    ----------
    path : Path or None
    controllers : tuple of (name, system path as written, resolved Path)
    subjects, speeds_mps : tuple
        Empty: the system's own start values.
    parameters : tuple of (``"comp.var"``, tuple of values)
    faults : tuple of dict
        Fault tables (``signal``, ``kind``, ``start_s``, ``end_s``, settings), one per signal,
        or, for a fault on several signals at once, ``group`` (list of signals) and ``label``
        instead of ``signal``.
    severities : tuple of float
    stop_time_s : float or None
    gait_component : str
    include_nominal : bool
    """

    controllers: tuple[tuple[str, str, Path], ...]
    subjects: tuple[Any, ...] = ()
    speeds_mps: tuple[float, ...] = ()
    parameters: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    faults: tuple[Mapping[str, Any], ...] = ()
    severities: tuple[float, ...] = (1.0,)
    stop_time_s: float | None = None
    gait_component: str = "gait"
    include_nominal: bool = True
    path: Path | None = None

    def __post_init__(self) -> None:
        if not self.controllers:
            raise CosimValueError("campaign: no system: give 'system' or [grid] controllers")
        for s in self.severities:
            if (isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s)
                    or not s >= 0):
                raise CosimValueError(f"campaign grid.severities: expected finite numbers >= "
                                      f"0, got {s!r}")
        if not self.faults and not self.include_nominal:
            raise CosimValueError("campaign: no faults and include_nominal = false: nothing "
                                  "to run")
        stop = self.stop_time_s
        if stop is not None and (isinstance(stop, bool) or not isinstance(stop, (int, float))
                                 or not math.isfinite(stop) or not stop > 0):
            raise CosimValueError(f"campaign stop_time_s: expected a finite number of seconds "
                                  f"> 0, got {stop!r}")
        for v in self.speeds_mps:
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                    or not v > 0):
                raise CosimValueError(f"campaign grid.speeds_mps: expected finite walking "
                                      f"speeds > 0 m/s, got {v!r}")
        if not isinstance(self.include_nominal, bool):
            raise CosimValueError(f"campaign include_nominal: expected true or false, got "
                                  f"{self.include_nominal!r}")
        if not isinstance(self.gait_component, str) or not self.gait_component:
            raise CosimValueError(f"campaign gait_component: expected a component name, got "
                                  f"{self.gait_component!r}")


def _list(value: Any, what: str) -> tuple[Any, ...]:
    """A non-empty list as a tuple (an empty axis would drop the whole grid, or silently
    mean "none": the key is left out for that)."""
    if not isinstance(value, list):
        raise CosimValueError(f"campaign {what}: expected a list, got {value!r}")
    if not value:
        raise CosimValueError(f"campaign {what}: expected a non-empty list, got [] (an empty "
                              "axis leaves no scenarios or is ignored; leave the key out "
                              "instead)")
    return tuple(value)


def parse_campaign(data: Mapping[str, Any], base_dir: Path | str = ".",
                   path: Path | None = None) -> CampaignSpec:
    """Build a :class:`CampaignSpec` from a parsed TOML document."""
    base_dir = Path(base_dir)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise CosimValueError(f"campaign: unknown keys {unknown}; allowed are "
                              f"{sorted(_TOP_KEYS)}")
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise CosimValueError("campaign grid: expected a table [grid]")
    unknown = sorted(set(grid) - _GRID_KEYS)
    if unknown:
        raise CosimValueError(f"campaign grid: unknown keys {unknown}; allowed are "
                              f"{sorted(_GRID_KEYS)}")

    def resolve(p: str) -> Path:
        q = Path(p)
        return q if q.is_absolute() else (base_dir / q).resolve()

    controllers: list[tuple[str, str, Path]] = []
    ctl = grid.get("controllers")
    if ctl is None:
        if not isinstance(data.get("system"), str):
            raise CosimValueError("campaign system: expected the path of a system file")
        controllers.append(("base", data["system"], resolve(data["system"])))
    elif isinstance(ctl, dict):
        for name, p in ctl.items():
            if not isinstance(p, str):
                raise CosimValueError(f"campaign grid.controllers.{name}: expected a path, "
                                      f"got {p!r}")
            controllers.append((name, p, resolve(p)))
    elif isinstance(ctl, list) and all(isinstance(p, str) for p in ctl):
        for p in ctl:
            controllers.append((Path(p).stem, p, resolve(p)))
    else:
        raise CosimValueError(f"campaign grid.controllers: expected a table name = path or a "
                              f"list of paths, got {ctl!r}")
    names = [c[0] for c in controllers]
    if len(set(names)) != len(names):
        raise CosimValueError(f"campaign grid.controllers: duplicate names {names}")

    params = grid.get("parameters", {})
    if not isinstance(params, dict):
        raise CosimValueError("campaign grid.parameters: expected a table \"comp.var\" = [...]")
    parameters = []
    for key, values in params.items():
        if "." not in key:
            raise CosimValueError(f"campaign grid.parameters: expected 'component.variable', "
                                  f"got {key!r}")
        parameters.append((key, _list(values, f"grid.parameters.{key}")))

    faults: list[dict[str, Any]] = []
    raw_faults = _list(grid["faults"], "grid.faults") if "faults" in grid else ()
    for i, f in enumerate(raw_faults):
        if not isinstance(f, dict):
            raise CosimValueError(f"campaign grid.faults[{i}]: expected a table, got {f!r}")
        if "kind" not in f:
            raise CosimValueError(f"campaign grid.faults[{i}].kind: missing")
        if f["kind"] not in FAULT_KINDS:
            raise CosimValueError(f"campaign grid.faults[{i}].kind: unknown fault kind "
                                  f"{f['kind']!r}; valid kinds are {list(FAULT_KINDS)}")
        if sum(k in f for k in ("signal", "signals", "group")) != 1:
            raise CosimValueError(f"campaign grid.faults[{i}]: give exactly one of 'signal', "
                                  "'signals' and 'group'")
        if "group" in f:
            faults.append(_group_fault(f, i))
            continue
        if "label" in f:
            raise CosimValueError(f"campaign grid.faults[{i}].label: only a 'group' fault "
                                  "has a label")
        signals = [f["signal"]] if "signal" in f else list(_list(f["signals"],
                                                                 f"grid.faults[{i}].signals"))
        for s in signals:
            g = {k: v for k, v in f.items() if k != "signals"}
            g["signal"] = s
            faults.append(g)

    stop = data.get("stop_time_s", grid.get("stop_time_s"))
    return CampaignSpec(
        controllers=tuple(controllers),
        subjects=_list(grid["subjects"], "grid.subjects") if "subjects" in grid else (),
        speeds_mps=_list(grid["speeds_mps"], "grid.speeds_mps") if "speeds_mps" in grid
        else (),
        parameters=tuple(parameters),
        faults=tuple(faults),
        severities=_list(grid["severities"], "grid.severities") if "severities" in grid
        else (1.0,),
        stop_time_s=stop,
        gait_component=data.get("gait_component", "gait"),
        include_nominal=data.get("include_nominal", True),
        path=path,
    )


def _group_fault(f: Mapping[str, Any], i: int) -> dict[str, Any]:
    """A fault on several signals at once, checked: ``group`` and ``label`` set."""
    what = f"campaign grid.faults[{i}]"
    group = list(_list(f["group"], f"grid.faults[{i}].group"))
    if len(group) < 2 or not all(isinstance(s, str) for s in group):
        raise CosimValueError(f"{what}.group: expected two or more signal names, got {group!r}")
    if len(set(group)) != len(group):
        raise CosimValueError(f"{what}.group: {group} names a signal twice")
    if f["kind"] in CAN_KINDS:
        raise CosimValueError(f"{what}: a {f['kind']} fault applies to a link, not to a group "
                              "of signals")
    label = f.get("label", "+".join(group))
    if not isinstance(label, str) or not label:
        raise CosimValueError(f"{what}.label: expected a name, got {label!r}")
    return {**f, "group": group, "label": label}


def fault_target(fault: Mapping[str, Any]) -> str:
    """What a scenario's fault applies to: its signal, or a group's label."""
    return fault["label"] if "group" in fault else fault["signal"]


def load_campaign(path: Path | str) -> CampaignSpec:
    """Read a campaign spec file (FileNotFoundError, CosimValueError)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"campaign spec not found: {path}")
    data = read_toml(path)
    try:
        return parse_campaign(data, base_dir=path.resolve().parent, path=path.resolve())
    except CosimValueError as exc:
        raise CosimValueError(f"{path}: {exc}") from exc


# --------------------------------------------------------------------------- scenarios


def scale_fault(fault: Mapping[str, Any], severity: float, step_size_s: float
                ) -> dict[str, Any]:
    """The fault with its magnitude multiplied by ``severity`` (see the module docstring)."""
    f = dict(fault)
    kind = f["kind"]
    s = float(severity)
    if kind in ("dropout", "stuck"):
        end = f.get("end_s", math.inf)
        if not math.isfinite(end):
            raise CosimValueError(f"campaign fault {kind} on {fault_target(f)}: severity "
                                  "scales the window duration, which needs a finite end_s")
        f["end_s"] = f.get("start_s", 0.0) + s * (end - f.get("start_s", 0.0))
        return f
    for key in SEVERITY_SETTINGS[kind]:
        if key not in f:
            continue
        v = f[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue  # left for the fault validation to report
        if kind == "gain":
            f[key] = 1.0 + (v - 1.0) * s
        elif kind == "delay":
            f[key] = round(v * s / step_size_s) * step_size_s
        elif kind == "can_loss" and key == "probability":
            f[key] = min(v * s, 0.999)
        else:
            f[key] = v * s
    return f


def scenario_id(params: Mapping[str, Any]) -> str:
    """First 12 hex digits of the SHA-1 of the parameters as canonical JSON."""
    text = json.dumps(params, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def expand(spec: CampaignSpec) -> list[dict[str, Any]]:
    """All scenarios of a campaign, in a deterministic order.

    Returns
    -------
    list of dict
        Each with ``id``, ``controller``, ``system`` (as written), ``system_path``
        (resolved), ``start`` ({component: {variable: value}}), ``subject``, ``speed_mps``,
        ``parameters`` ({"comp.var": value}), ``fault`` (dict or None), ``fault_kind``,
        ``fault_signal``, ``severity`` (0 for nominal), ``stop_time_s``.
    """
    scenarios: list[dict[str, Any]] = []
    seen: set[str] = set()
    for name, written, resolved in spec.controllers:
        system = load_system(resolved)
        step = system.simulation.step_size_s
        gait_start = {}
        if spec.subjects or spec.speeds_mps:
            gait_start = dict(system.component(spec.gait_component).start)
        fault_cases: list[tuple[dict[str, Any] | None, float]] = []
        if spec.include_nominal:
            fault_cases.append((None, 0.0))
        for f in spec.faults:
            for sev in spec.severities:
                fault_cases.append((scale_fault(f, sev, step), float(sev)))
        axes = [spec.subjects or (None,), spec.speeds_mps or (None,),
                *[values for _, values in spec.parameters]]
        for combo in itertools.product(*axes):
            subject, speed, *pvals = combo
            start: dict[str, dict[str, Any]] = {}
            if subject is not None:
                start.setdefault(spec.gait_component, {})["subject_seed"] = subject
            if speed is not None:
                g = start.setdefault(spec.gait_component, {})
                g["speed_mps"] = speed
                for key in ("speed_start_mps", "speed_end_mps"):
                    if key in gait_start:
                        g[key] = speed
            params = {}
            for (key, _), value in zip(spec.parameters, pvals, strict=True):
                comp, var = key.split(".", 1)
                start.setdefault(comp, {})[var] = value
                params[key] = value
            for fault, sev in fault_cases:
                ident = {"controller": name, "system": written, "start": start, "fault": fault,
                         "severity": sev, "stop_time_s": spec.stop_time_s}
                sid = scenario_id(ident)
                if sid in seen:
                    continue
                seen.add(sid)
                scenarios.append({
                    "id": sid, "controller": name, "system": written,
                    "system_path": str(resolved), "start": start, "subject": subject,
                    "speed_mps": speed, "parameters": params, "fault": fault,
                    "fault_kind": fault["kind"] if fault else "none",
                    "fault_signal": fault_target(fault) if fault else "",
                    "severity": sev, "stop_time_s": spec.stop_time_s,
                })
    return scenarios


def _with_scenario(system: SystemConfig, sc: Mapping[str, Any]) -> SystemConfig:
    start = sc.get("start", {})
    names = [c.name for c in system.components]
    unknown = sorted(set(start) - set(names))
    if unknown:
        raise CosimValueError(f"scenario start values name unknown components {unknown}; "
                              f"components are {names}")
    comps = tuple(dataclasses.replace(c, start={**dict(c.start), **start.get(c.name, {})})
                  for c in system.components)
    faults = system.faults
    if sc.get("fault"):
        f = dict(sc["fault"])
        signals = f.pop("group") if "group" in f else [f.pop("signal")]
        f.pop("label", None)
        kind = f.pop("kind")
        start_s = float(f.pop("start_s", 0.0))
        end_s = float(f.pop("end_s", math.inf))
        faults = (*faults, *(FaultConfig(signal=signal, kind=kind, start_s=start_s,
                                         end_s=end_s, settings=dict(f)) for signal in signals))
    return dataclasses.replace(system, components=comps, faults=faults)


def _describe(sc: Mapping[str, Any]) -> str:
    parts = [sc["controller"]]
    if sc.get("subject") is not None:
        parts.append(f"subject={sc['subject']!r}")
    if sc.get("speed_mps") is not None:
        parts.append(f"speed={sc['speed_mps']!r}")
    parts += [f"{k}={v!r}" for k, v in sc.get("parameters", {}).items()]
    if sc.get("fault"):
        parts.append(f"{sc['fault_kind']} on {sc['fault_signal']} x{sc['severity']:g}")
    return ", ".join(parts)


def check_scenarios(scenarios: Sequence[Mapping[str, Any]], spec: CampaignSpec | None = None,
                    missing_fmus_ok: bool = False) -> None:
    """Check every scenario as the master checks a system before its run, on this machine.

    Each scenario's system (its start values, fault and stop time applied) goes through the
    fault validation (:mod:`cosim.faults`), :func:`cosim.master.check_system` and
    :func:`cosim.master.check_transformed` (faults inside a group, on a line from a coarser
    source) against the FMUs' model descriptions (each parsed once); a metric that would
    start at or after the campaign's stop time is refused too (its column would be empty in
    every scenario).

    Parameters
    ----------
    scenarios : sequence of mapping
        Of :func:`expand`.
    spec : CampaignSpec, optional
        Names its file in the message.
    missing_fmus_ok : bool
        Skip the FMU checks of a system whose FMUs are not on this machine (a scheduler's
        workers that read their own files).

    Raises
    ------
    CosimValueError
        The first scenario that would fail, named by id and parameters.
    FileNotFoundError
        An FMU is missing (unless ``missing_fmus_ok``).
    """
    from cosim.master import _fault_plan, check_system, check_transformed, read_fmu_info
    from cosim.system import empty_metrics

    systems: dict[str, SystemConfig] = {}
    where = f"{spec.path}: " if spec is not None and spec.path else ""
    for sc in scenarios:
        path = sc["system_path"]
        if path not in systems:
            systems[path] = load_system(path)
        try:
            system = _with_scenario(systems[path], sc)
            if sc.get("stop_time_s") is not None:
                system = system.with_stop_time(sc["stop_time_s"])
            empty = empty_metrics(system)
            if empty:
                raise CosimValueError(f"campaign stop_time_s: {empty[0]}")
            try:
                infos = {c.name: read_fmu_info(c.fmu_path) for c in system.components}
            except FileNotFoundError:
                if missing_fmus_ok:
                    continue
                raise
            fault_transforms, overrides = _fault_plan(system)
            plan = check_system(system, infos, overrides)
            check_transformed(system, infos, plan, set(fault_transforms))
        except CosimValueError as exc:
            raise CosimValueError(f"{where}scenario {sc['id']} ({_describe(sc)}): {exc}"
                                  ) from None


def scenario_metrics(result: Any, system: SystemConfig) -> dict[str, Any]:
    """Flat metrics of one run: configured metrics plus the prosthesis columns if recorded."""
    out: dict[str, Any] = {}
    warmup = 0.0
    for name, m in result.metrics["metrics"].items():
        if m["kind"] == "tracking":
            for key in ("rmse", "mae", "max"):
                out[f"{name}_{key}"] = m[key]
        else:
            out[f"{name}_latency_s"] = m["latency_s"]
    for m in system.metrics:
        if hasattr(m, "reference"):
            warmup = float(m.start_s)
            break
    keep = result.time_s >= warmup - 1e-12
    signals = set(result.signals)
    if EST_SIGNAL in signals and TRUTH_SIGNAL in signals:
        e = np.abs(result[EST_SIGNAL][keep] - result[TRUTH_SIGNAL][keep])
        e = e[np.isfinite(e)]
        out["est_mae_deg"] = float(e.mean()) if e.size else math.nan
    if SD_SIGNAL in signals:
        sd = result[SD_SIGNAL][keep]
        sd = sd[np.isfinite(sd)]
        out["est_sd_mean_deg"] = float(sd.mean()) if sd.size else math.nan
    if CMD_SIGNAL in signals:
        out["cmd_nan_count"] = int(np.isnan(result[CMD_SIGNAL][keep]).sum())
    out["wall_time_s"] = result.metrics["wall_time_s"]
    out["real_time_factor"] = result.metrics["real_time_factor"]
    ended = result.metrics.get("terminated")
    if ended:  # an FMU ended the simulation: the metrics cover a shorter run (a column only then)
        out["ended_early_by"] = ended["component"]
        out["ended_early_at_s"] = ended["time_s"]
    return out


_FINALIZATION_GUARD: list[bool] = []


def _exit_without_finalization() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _guard_worker_exit() -> None:
    """Skip interpreter finalization in a worker that ran pythonfmu FMUs off the main thread.

    Measured: a pythonfmu FMU stepped from any non-main thread (dask runs tasks in a thread
    pool) made the process abort at interpreter exit with "free(): corrupted unsorted chunks",
    after all results are delivered. The cause was scipy's libgfortran loaded for the first time
    inside the FMU's call; :mod:`cosim.master` now loads it first, which cured it in every run
    measured. This guard stays for FMUs of other makers whose code loads such libraries
    itself. The worker's results are sent and written by then, so its process exits directly
    instead. Only in a worker *child
    process*: in the user's own process (threaded local cluster, tests) exiting this way would
    skip their exit handlers and override their exit status.
    """
    import multiprocessing

    if (
        not _FINALIZATION_GUARD
        and multiprocessing.parent_process() is not None
        and threading.current_thread() is not threading.main_thread()
    ):
        atexit.register(_exit_without_finalization)
        _FINALIZATION_GUARD.append(True)


def system_digest(document: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of a system document (a system file's TOML data, or an SSP's) without
    its FMU paths: what a scenario ran besides its FMUs, whose own hashes the records keep.
    The same for a system run from the client's file and shipped to a cluster worker (whose
    document names the FMUs by their shipped names)."""
    doc = json.loads(json.dumps(document, default=str))  # a deep copy of plain data
    for comp in (doc.get("components") or {}).values():
        if isinstance(comp, dict):
            comp.pop("fmu", None)
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def run_scenario(sc: Mapping[str, Any],
                 shipped: Mapping[str, Mapping[str, Any]] | None = None,
                 project: str | None = None) -> dict[str, Any]:
    """Run one scenario (in a dask worker); never raises: failures come back as records with
    ``status = "error"`` and the error message.

    Parameters
    ----------
    sc : mapping
        One scenario of :func:`expand`.
    shipped : mapping, optional
        ``{system path: cosim.shipping.pack_system entry}``: run the shipped system against
        the FMUs uploaded to this worker instead of reading the client's files.
    project : str, optional
        The client's :func:`cosim.shipping.project_fingerprint`: the scenario fails, saying
        so, on a worker that runs other project sources.

    The record names every FMU the scenario ran (``fmus``: component -> path and SHA-256),
    the system document (``system``: path and the first 16 hex digits of
    :func:`system_digest`) and the project sources that ran them (``project``, the
    fingerprint's first 16 hex digits).
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from cosim.master import run_system

    _guard_worker_exit()

    t0 = time.perf_counter()
    record: dict[str, Any] = {"id": sc["id"], "scenario": dict(sc), "status": "ok",
                              "error": None, "metrics": {}, "host": os.uname().nodename,
                              "pid": os.getpid()}
    try:
        record["project"] = project_fingerprint()[:16]
        check_project(project)
        if shipped is not None:
            entry = shipped[sc["system_path"]]
            document = entry["data"]
            base = unpack_system(entry, worker_directory(), sc["system_path"])
        else:
            document = system_document(sc["system_path"])[0]
            base = load_system(sc["system_path"])
        record["system"] = {"path": str(sc["system_path"]),
                            "sha256": system_digest(document)[:16]}
        system = _with_scenario(base, sc)
        record["fmus"] = {c.name: {"path": str(c.fmu_path), "sha256": file_sha256(c.fmu_path)}
                          for c in system.components}
        result = run_system(system, stop_time_s=sc.get("stop_time_s"), progress=False)
        record["metrics"] = scenario_metrics(result, system)
    except Exception as exc:  # a failing scenario is recorded and the campaign continues
        record["status"] = "error"
        record["error"] = f"{type(exc).__name__}: {exc}"
        record["traceback"] = traceback.format_exc(limit=5)
    record["elapsed_s"] = time.perf_counter() - t0
    return record


# --------------------------------------------------------------------------- running


@dataclasses.dataclass
class CampaignResult:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    records : list of dict
        Every scenario's record (finished earlier or now), in scenario order.
    n_executed, n_skipped, n_error : int
        Scenarios run in this call, skipped (result file present), failed (of all).
    wall_time_s : float
        Time spent running scenarios in this call (cluster start excluded).
    cluster_start_s : float
    out_dir : Path
    """

    records: list[dict[str, Any]]
    n_executed: int
    n_skipped: int
    n_error: int
    wall_time_s: float
    cluster_start_s: float
    out_dir: Path


def _read_record(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None  # missing or half-written by a crashed older version: run it again


def _refuse_once_per_process(scenarios: Sequence[Mapping[str, Any]]) -> None:
    """Worker threads share one process: refuse FMUs that declare
    ``canBeInstantiatedOnlyOncePerProcess`` (two scenarios would run them at once)."""
    from cosim.master import once_per_process, read_fmu_info

    for path in sorted({sc["system_path"] for sc in scenarios}):
        for comp in load_system(path).components:
            if once_per_process(comp, read_fmu_info(comp.fmu_path)):
                raise CosimValueError(
                    f"campaign: {comp.fmu_path.name} (component {comp.name!r}) declares "
                    f"canBeInstantiatedOnlyOncePerProcess, and worker threads share one "
                    f"process: run the workers as processes, or one worker")


def run_campaign(spec: CampaignSpec | Path | str, out_dir: Path | str, *,
                 scheduler: str | None = None, workers: int | None = None,
                 processes: bool = True, progress: bool = True, retry_errors: bool = False,
                 client: Any = None, ship_files: bool | None = None,
                 connect_timeout_s: float = 10.0) -> CampaignResult:
    """Run every scenario not finished yet, then write scenarios.csv, summary.md and plots.

    Parameters
    ----------
    spec : CampaignSpec or path of a spec file
    out_dir : path
    scheduler : str or None
        Address of a running dask scheduler (its workers need this project installed; the
        system files and FMUs are shipped to them, see ``ship_files``; a scenario fails,
        saying so, on a worker whose project sources differ from this process's); default: a
        ``LocalCluster``.
    workers : int or None
        Workers of the local cluster (default 2), one thread each.
    processes : bool
        Worker processes (default) or threads of this process (faster start, for tests).
    retry_errors : bool
        Run scenarios whose earlier result has ``status = "error"`` again.
    client : distributed.Client or None
        Use this client (neither cluster nor client is created or closed).
    ship_files : bool or None
        Upload the systems' FMUs to the workers and run the scenarios on those copies
        (:mod:`cosim.shipping`), so the workers need not see the client's files. Default:
        with a ``scheduler`` or a ``client``; a local cluster reads the files directly.
    connect_timeout_s : float
        How long to try to reach the ``scheduler`` before giving up (default 10 s; dask's
        own default is 30 s). Nothing is written to ``out_dir`` before it is reached.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise CosimValueError(f"campaign workers: expected an integer >= 1, got {workers!r}")
    if (isinstance(connect_timeout_s, bool) or not isinstance(connect_timeout_s, (int, float))
            or not 0.0 < connect_timeout_s < math.inf):
        raise CosimValueError(f"campaign connect_timeout_s: expected a finite number of seconds "
                              f"> 0, got {connect_timeout_s!r}")
    if not isinstance(spec, CampaignSpec):
        spec = load_campaign(spec)
    out = check_output_dir(out_dir, "campaign out_dir")
    scenarios = expand(spec)
    remote = bool(scheduler or client is not None)  # workers that may run other sources
    ship = remote if ship_files is None else bool(ship_files)
    # every scenario checked as the master would before its run: a bad spec fails here, at
    # once, not on every worker; without shipping, a scheduler's workers may see FMUs that
    # this machine does not
    check_scenarios(scenarios, spec, missing_fmus_ok=remote and not ship)
    if not processes and (workers or 2) > 1 and not remote:
        _refuse_once_per_process(scenarios)
    done: dict[str, dict[str, Any]] = {}
    todo = []
    for sc in scenarios:
        rec = _read_record(out / "scenarios" / f"{sc['id']}.json")
        if rec is not None and (rec.get("status") == "ok" or not retry_errors):
            done[sc["id"]] = rec
        else:
            todo.append(sc)

    n_workers = 2 if workers is None else workers
    t_cluster = 0.0
    t_run = 0.0
    if todo and ship:  # packed before any cluster starts: a bad file fails at once
        shipped: dict[str, dict[str, Any]] = {}
        uploads: dict[str, Path] = {}
        for system_path in sorted({sc["system_path"] for sc in todo}):
            shipped[system_path], files = pack_system(system_path)
            uploads.update(files)
    if todo:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        from distributed import Client, LocalCluster, as_completed

        t0 = time.perf_counter()
        cluster = None
        own_client = client is None
        if client is None:
            if scheduler:
                try:
                    client = Client(scheduler, timeout=float(connect_timeout_s))
                except OSError as exc:  # distributed: "Timed out trying to connect to ..."
                    raise OSError(f"campaign: cannot connect to the dask scheduler at "
                                  f"{scheduler!r} within {connect_timeout_s:g} s: {exc}"
                                  ) from exc
            else:
                import logging

                cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                       processes=processes, dashboard_address=None,
                                       silence_logs=logging.ERROR)
                client = Client(cluster)
        t_cluster = time.perf_counter() - t0
        plugins: list[str] = []
        try:
            (out / "scenarios").mkdir(parents=True, exist_ok=True)
            task = run_scenario
            if ship or remote:
                if ship:
                    plugins = upload(client, uploads)
                task = functools.partial(run_scenario, shipped=shipped if ship else None,
                                         project=project_fingerprint() if remote else None)
            t1 = time.perf_counter()
            futures = client.map(task, todo, pure=False)
            by_future = {f.key: sc for f, sc in zip(futures, todo, strict=True)}
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(todo), desc="scenarios", unit="scn")
            for fut in as_completed(futures):
                sc = by_future[fut.key]
                try:
                    rec = fut.result()
                except Exception as exc:  # the worker died or could not unpickle
                    rec = {"id": sc["id"], "scenario": sc, "status": "error", "metrics": {},
                           "error": f"{type(exc).__name__}: {exc}"}
                write_json_atomic(out / "scenarios" / f"{sc['id']}.json", rec)
                done[sc["id"]] = rec
                fut.release()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(errors=sum(r["status"] != "ok" for r in done.values()))
            if bar is not None:
                bar.close()
            t_run = time.perf_counter() - t1
        finally:
            forget_uploads(client, plugins)
            if own_client:
                client.close()
                if cluster is not None:
                    cluster.close()

    records = [done[sc["id"]] for sc in scenarios]
    result = CampaignResult(records=records, n_executed=len(todo),
                            n_skipped=len(scenarios) - len(todo),
                            n_error=sum(r["status"] != "ok" for r in records),
                            wall_time_s=t_run, cluster_start_s=t_cluster, out_dir=out)
    write_reports(spec, result)
    return result


# --------------------------------------------------------------------------- reports

_PARAM_COLUMNS = ["id", "controller", "system", "subject", "speed_mps", "fault_kind",
                  "fault_signal", "severity", "fault_start_s", "fault_end_s", "fault_settings"]


def rows(records: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[dict[str, Any]]]:
    """Columns and rows of scenarios.csv."""
    out = []
    pkeys: list[str] = []
    mkeys: list[str] = []
    for rec in records:
        sc = rec["scenario"]
        f = sc.get("fault") or {}
        row = {"id": sc["id"], "controller": sc["controller"], "system": sc["system"],
               "subject": sc.get("subject"), "speed_mps": sc.get("speed_mps"),
               "fault_kind": sc.get("fault_kind", "none"),
               "fault_signal": sc.get("fault_signal", ""), "severity": sc.get("severity"),
               "fault_start_s": f.get("start_s"), "fault_end_s": f.get("end_s"),
               "fault_settings": json.dumps({k: v for k, v in f.items() if k not in
                                             _FAULT_BASE_KEYS}, sort_keys=True) if f else ""}
        for k, v in sc.get("parameters", {}).items():
            row[k] = v
            if k not in pkeys:
                pkeys.append(k)
        for k, v in rec.get("metrics", {}).items():
            row[k] = v
            if k not in mkeys:
                mkeys.append(k)
        row["status"] = rec["status"]
        row["error"] = rec.get("error") or ""
        out.append(row)
    return _PARAM_COLUMNS + pkeys + mkeys + ["status", "error"], out


def _primary_metric(columns: Sequence[str]) -> str | None:
    for c in columns:
        if c.endswith("_rmse"):
            return c
    return "est_mae_deg" if "est_mae_deg" in columns else None


def versions(records: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, int]]:
    """Which FMUs and project sources the records ran, and how many records each.

    Returns
    -------
    dict
        ``{"<component>: <FMU file name>": {sha256[:16]: n}, "system: <file name>":
        {digest: n}, "project": {fingerprint: n}}`` over the records that name them (a
        record of a version before they were recorded names none). More than one entry
        under a key means a resumed campaign mixes results of different FMUs, system files
        (a start value or a group changed in between) or sources.
    """
    out: dict[str, dict[str, int]] = {}
    for rec in records:
        system = rec.get("system")
        if system:
            by_digest = out.setdefault(f"system: {Path(system['path']).name}", {})
            by_digest[system["sha256"]] = by_digest.get(system["sha256"], 0) + 1
        for comp, fmu in (rec.get("fmus") or {}).items():
            name = Path(fmu["path"]).name
            prefix = fmu["sha256"][:16] + "-"
            key = f"{comp}: {name.removeprefix(prefix)}"
            by_hash = out.setdefault(key, {})
            by_hash[fmu["sha256"][:16]] = by_hash.get(fmu["sha256"][:16], 0) + 1
        if rec.get("project"):
            by_fp = out.setdefault("project", {})
            by_fp[rec["project"]] = by_fp.get(rec["project"], 0) + 1
    return out


def mixed_versions(records: Sequence[Mapping[str, Any]]) -> list[str]:
    """The keys of :func:`versions` with more than one version among the records."""
    return sorted(k for k, v in versions(records).items() if len(v) > 1)


def write_reports(spec: CampaignSpec, result: CampaignResult) -> dict[str, Path]:
    """scenarios.csv, summary.md, campaign.json and the degradation plots."""
    out = result.out_dir
    columns, table = rows(result.records)
    tmp = out / "scenarios.csv.tmp"
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for row in table:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    tmp.replace(out / "scenarios.csv")
    metric = _primary_metric(columns)
    plots = degradation_plots(table, metric, out / "plots") if metric else []
    summary = _summary_md(spec, result, table, metric, plots)
    (out / "summary.md").write_text(summary, encoding="utf-8")
    write_json_atomic(out / "campaign.json", {
        "spec": str(spec.path) if spec.path else None, "n_scenarios": len(table),
        "n_executed": result.n_executed, "n_skipped": result.n_skipped,
        "n_error": result.n_error, "wall_time_s": result.wall_time_s,
        "cluster_start_s": result.cluster_start_s, "primary_metric": metric,
        "plots": [str(p) for p in plots], "versions": versions(result.records),
        "mixed_versions": mixed_versions(result.records)})
    return {"csv": out / "scenarios.csv", "summary": out / "summary.md"}


def _grouped(table, metric):
    """{(fault_kind, fault_signal, controller): {severity: [values]}} plus nominal per ctl
    (a dropout mode other than NaN is named after the signal)."""
    nominal: dict[str, list[float]] = {}
    groups: dict[tuple[str, str, str], dict[float, list[float]]] = {}
    for r in table:
        v = r.get(metric)
        if r["status"] != "ok" or v is None or not np.isfinite(v):
            continue
        if r["fault_kind"] == "none":
            nominal.setdefault(r["controller"], []).append(v)
        else:
            signal = r["fault_signal"]
            mode = json.loads(r.get("fault_settings") or "{}").get("mode", "nan")
            if mode != "nan":  # a dropout's other modes (zeros, held values) apart from NaN
                signal = f"{signal} ({mode})"
            g = groups.setdefault((r["fault_kind"], signal, r["controller"]), {})
            g.setdefault(float(r["severity"]), []).append(v)
    return nominal, groups


def degradation_plots(table: Sequence[Mapping[str, Any]], metric: str, plot_dir: Path
                      ) -> list[Path]:
    """One PNG per fault kind: mean ``metric`` against severity, a line per signal and
    controller; severity 0 is the controller's nominal (fault-free) mean."""
    nominal, groups = _grouped(table, metric)
    kinds = sorted({k for k, _, _ in groups})
    if not kinds:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plot_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind in kinds:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for (k, signal, ctl), by_sev in sorted(groups.items()):
            if k != kind:
                continue
            sev = sorted(by_sev)
            y = [float(np.mean(by_sev[s])) for s in sev]
            if ctl in nominal:
                sev, y = [0.0, *sev], [float(np.mean(nominal[ctl])), *y]
            ax.plot(sev, y, marker="o", label=f"{ctl}: {signal}")
        ax.set_xlabel("severity (multiplier of the fault magnitude)")
        ax.set_ylabel(metric)
        ax.set_title(f"degradation under {kind} faults")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        p = plot_dir / f"degradation_{kind}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths


def _summary_md(spec, result, table, metric, plots) -> str:
    lines = [f"# Campaign {spec.path.name if spec.path else ''}", "",
             f"- scenarios: {len(table)} ({result.n_executed} run now, {result.n_skipped} "
             f"finished before), errors: {result.n_error}",
             f"- run time: {result.wall_time_s:.1f} s (cluster start "
             f"{result.cluster_start_s:.1f} s)",
             f"- primary metric: `{metric}`", ""]
    mixed = mixed_versions(result.records)
    if mixed:
        lines += [f"**Mixed versions**: the results come from more than one version of "
                  f"{', '.join(mixed)} (a campaign resumed after a rebuild, an update or a "
                  f"change of the system file; "
                  f"`campaign.json` lists them; re-run into a new directory to compare like "
                  f"with like).", ""]
    if metric:
        nominal, groups = _grouped(table, metric)
        if nominal:
            lines += ["## Nominal (no fault)", "", "| controller | mean | n |", "|---|---|---|"]
            for ctl, vals in sorted(nominal.items()):
                lines.append(f"| {ctl} | {np.mean(vals):.4g} | {len(vals)} |")
            lines.append("")
        if groups:
            sevs = sorted({s for g in groups.values() for s in g})
            lines += [f"## Mean `{metric}` by fault and severity", "",
                      "| fault | signal | controller | " + " | ".join(f"x{s:g}" for s in sevs)
                      + " |", "|---|---|---|" + "---|" * len(sevs)]
            for (kind, signal, ctl), by_sev in sorted(groups.items()):
                cells = [f"{np.mean(by_sev[s]):.4g}" if s in by_sev else "" for s in sevs]
                lines.append(f"| {kind} | {signal} | {ctl} | " + " | ".join(cells) + " |")
            lines.append("")
    if plots:
        lines += ["## Plots", ""] + [f"![{p.stem}](plots/{p.name})" for p in plots] + [""]
    early = [r for r in table if r.get("ended_early_by") not in (None, "")]
    if early:
        lines += ["## Scenarios that ended early", "",
                  "An FMU ended the simulation (fmi2Terminated) before the stop time; their "
                  "metrics cover the shorter run.", "",
                  "| id | fault | ended by | at (s) |", "|---|---|---|---|"]
        for r in early:
            lines.append(f"| {r['id']} | {r['fault_kind']} {r['fault_signal']} | "
                         f"{r['ended_early_by']} | {r['ended_early_at_s']} |")
        lines.append("")
    errors = [r for r in table if r["status"] != "ok"]
    if errors:
        lines += ["## Failed scenarios", "", "| id | fault | error |", "|---|---|---|"]
        for r in errors:
            msg = str(r["error"]).replace("|", "\\|").replace("\n", " ")[:300]
            lines.append(f"| {r['id']} | {r['fault_kind']} {r['fault_signal']} | {msg} |")
        lines.append("")
    lines += ["Severity mapping: see `cosim/campaign.py` (module docstring).", ""]
    return "\n".join(lines)
