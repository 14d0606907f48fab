"""``pipcosim demo``: data -> PIP training -> FMUs -> co-simulation of PIP vs baseline.

Stages (each prints a header):

1. **data** - ``plant_models.gait.simulate_walk`` for ``n_subjects`` subjects drawn with
   ``draw_subjects(n_subjects, seed)`` at each constant speed (as ``pipcosim data``); CSVs and a
   manifest in ``DIR/data``.
2. **train** - ``PeriodicInteractionPrimitive(PIPConfig.from_toml(configs/pip.toml))`` fitted on
   the recordings of the first ``n_train_subjects`` subjects; ``DIR/model.npz``.
3. **build** - ``fmu_src.build_all.build_all_fmus`` into ``DIR/fmus``.
4. **co-simulate** - an unseen subject (GaitSource ``subject_seed = 1000 + seed``; GaitSource
   draws it with ``draw_subject``, a different random stream from the training population)
   walks ``walk_duration_s`` with the speed ramping linearly ``ramp_mps[0] -> ramp_mps[1]``,
   once with the PIP controller and once with the baseline; actuator CAN latency
   ``can_latency_s`` (no jitter, no loss). System files ``DIR/systems/*.toml``, results in
   ``DIR/runs/<controller>/``.
5. **report** - ``DIR/report.md``, ``DIR/summary.json`` and PNGs (``cosim.demo_plots``).
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import CosimRuntimeError, CosimValueError
from plant_models.channels import OBSERVED_CHANNELS

CONFIG_PATH = Path(__file__).resolve().parents[1] / "configs" / "pip.toml"
SPEEDS_MPS = (0.5, 0.7, 0.9, 1.1, 1.3)
CONTROLLERS = ("pip", "baseline")
_FMU_NAMES = {"pip": "PipController", "baseline": "BaselineController"}
_RECORD = ("gait.ankle_angle_deg", "plant.ankle_angle_deg", "controller.ankle_angle_cmd_deg",
           "controller.phase_pct", "gait.phase_pct", "controller.ankle_angle_deg_est",
           "controller.ankle_angle_deg_sd", "controller.status")
TRACKING_START_S = 3.0


def _stage(title: str, progress: bool) -> None:
    if progress:
        print(f"\n=== {title} ===", flush=True)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    return json.dumps(str(v))


def _inline(d: dict[str, Any]) -> str:
    return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in d.items()) + " }"


def demo_gait_start(subject_seed: int, ramp_mps: tuple[float, float], duration_s: float,
                    noise_seed: int) -> dict[str, Any]:
    """GaitSource start values of the demo's walk: the speed ramps linearly over the walk."""
    return {"subject_seed": int(subject_seed), "speed_mps": float(ramp_mps[0]),
            "speed_start_mps": float(ramp_mps[0]), "speed_end_mps": float(ramp_mps[1]),
            "ramp_start_s": 0.0, "ramp_end_s": float(duration_s), "noise_seed": int(noise_seed)}


def demo_plant_start(can_latency_s: float) -> dict[str, Any]:
    """AnkleActuator start values of the demo: the given CAN latency, no jitter, no loss."""
    return {"can_latency_s": float(can_latency_s), "can_jitter_s": 0.0,
            "can_loss_probability": 0.0, "spring_stiffness_Nm_per_rad": 600.0}


def system_toml(controller: str, fmu_dir_rel: str, gait_start: dict[str, Any],
                controller_start: dict[str, Any], plant_start: dict[str, Any],
                stop_time_s: float, record: Sequence[str], connect_sensors: bool,
                sensors: Sequence[str] | None = None) -> str:
    """Text of one demo system file (FMU paths relative to the file).

    ``connect_sensors`` connects the 8 sensors (``sensors`` instead, if given: an input left
    unconnected stays missing); otherwise only the heel pressure (the baseline's trigger).
    """
    fmu = _FMU_NAMES[controller]
    lines = [
        f"# pipcosim demo: prosthesis with the {controller} controller (generated)",
        "[simulation]", "step_size_s = 0.001", f"stop_time_s = {float(stop_time_s)!r}", "",
        "[components.gait]", f'fmu = "{fmu_dir_rel}/GaitSource.fmu"',
        f"start = {_inline(gait_start)}", "",
        "[components.controller]", f'fmu = "{fmu_dir_rel}/{fmu}.fmu"',
        f"start = {_inline(controller_start)}", "",
        "[components.plant]", f'fmu = "{fmu_dir_rel}/AnkleActuator.fmu"',
        f"start = {_inline(plant_start)}", "",
    ]
    if not connect_sensors:
        sensors = ("heel_pressure_mbar",)
    elif sensors is None:
        sensors = OBSERVED_CHANNELS
    conns = [(f"gait.{s}", f"controller.{s}") for s in sensors]
    conns += [("controller.ankle_angle_cmd_deg", "plant.ankle_angle_cmd_deg"),
              ("gait.load_torque_Nm", "plant.load_torque_Nm")]
    for a, b in conns:
        lines += ["[[connections]]", f'from = "{a}"', f'to = "{b}"', ""]
    lines += ["[record]", "signals = [" + ", ".join(json.dumps(s) for s in record) + "]", "",
              "[metrics.tracking]", 'kind = "tracking"', 'actual = "plant.ankle_angle_deg"',
              'reference = "gait.ankle_angle_deg"', f"start_s = {TRACKING_START_S!r}", ""]
    return "\n".join(lines)


def _available(fmu_path: Path, comp: str, wanted: Sequence[str]) -> list[str]:
    from cosim.master import read_fmu_info

    names = set(read_fmu_info(fmu_path).variables)
    return [s for s in wanted if s.split(".", 1)[0] != comp or s.split(".", 1)[1] in names]


def _phase_error(est: np.ndarray, true: np.ndarray, t: np.ndarray,
                 start_s: float) -> dict[str, float]:
    d = (np.asarray(est) - np.asarray(true) + 50.0) % 100.0 - 50.0
    d = d[(t >= start_s) & np.isfinite(d)]
    if d.size == 0:
        return {"rmse_pct": float("nan"), "mae_pct": float("nan")}
    return {"rmse_pct": float(np.sqrt(np.mean(d * d))), "mae_pct": float(np.mean(np.abs(d)))}


def _first_steps(res) -> dict[str, float]:
    """Prosthesis tracking and phase error before ``TRACKING_START_S`` (the first steps)."""
    t = res.time_s
    w = t < TRACKING_START_S
    e = np.asarray(res["plant.ankle_angle_deg"])[w] - np.asarray(res["gait.ankle_angle_deg"])[w]
    e = e[np.isfinite(e)]
    d = (np.asarray(res["controller.phase_pct"])[w] - np.asarray(res["gait.phase_pct"])[w]
         + 50.0) % 100.0 - 50.0
    d = d[np.isfinite(d)]
    return {"rmse": float(np.sqrt(np.mean(e * e))) if e.size else float("nan"),
            "phase_rmse_pct": float(np.sqrt(np.mean(d * d))) if d.size else float("nan"),
            "until_s": TRACKING_START_S}


def _err(res, actual: str, reference: str) -> dict[str, float]:
    from cosim.metrics import tracking_error

    e = tracking_error(res.time_s, res[actual], res[reference], TRACKING_START_S)
    return {k: e[k] for k in ("rmse", "mae", "max")}


def generate_training_data(out: Path, n_subjects: int, speeds: Sequence[float],
                           duration_s: float, seed: int, progress: bool):
    """The demo's training recordings: ``n_subjects`` people x ``speeds``, CSVs in ``out``.

    Returns
    -------
    subjects : list of Subject
    recs : list of (subject_id, speed_mps, Recording)
    files : list of dict
        The manifest's file entries (also written to ``out/manifest.json``).
    """
    from tqdm import tqdm

    from pip_model.io import write_recording
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subjects
    from plant_models.sensors import SensorConfig

    out.mkdir(parents=True, exist_ok=True)
    subjects = draw_subjects(n_subjects, seed)
    sensors = SensorConfig()
    jobs = [(s, float(v)) for s in subjects for v in speeds]
    recs, files = [], []
    for k, (subj, v) in enumerate(tqdm(jobs, desc="data", disable=not progress)):
        rseed = seed * 100003 + k
        rec = simulate_walk(subj, SpeedProfile.constant(v), duration_s, 100.0, sensors,
                            seed=rseed)
        name = f"subject{subj.subject_id}_speed{v:g}.csv"
        write_recording(out / name, rec)
        recs.append((subj.subject_id, v, rec))
        files.append({"file": name, "subject_id": subj.subject_id, "speed_mps": v,
                      "seed": rseed, "n_samples": rec.n_samples,
                      "n_strides": int(rec.gait_event.sum())})
    manifest = {"generator": "plant_models.gait.simulate_walk", "seed": seed,
                "sample_rate_hz": 100.0, "duration_s": duration_s, "speeds_mps": list(speeds),
                "sensor_config": sensors.to_dict(),
                "subjects": [s.to_dict() for s in subjects], "files": files}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return subjects, recs, files


def run_demo(out_dir: Path | str, duration_s: float = 60.0, seed: int = 0,
             progress: bool = True, *, walk_duration_s: float = 60.0,
             speeds: Sequence[float] = SPEEDS_MPS, n_subjects: int = 22,
             n_train_subjects: int = 20, ramp_mps: tuple[float, float] = (0.6, 1.3),
             can_latency_s: float = 0.001, config_path: Path | str | None = None,
             plots: bool = True) -> dict[str, Any]:
    """Run the whole demo; returns the summary (also written to ``DIR/summary.json``).

    Parameters
    ----------
    out_dir : Path
        Output directory (created).
    duration_s : float
        Length of each training recording (s).
    seed : int
        Population seed of the training subjects; the unseen subject is ``1000 + seed``.
    progress : bool
        Print stage headers, tqdm bars and the final table.
    walk_duration_s : float
        Length of the co-simulated ramp walk (s).
    n_subjects, n_train_subjects : int
        Subjects generated, and how many of them (the first) train the PIP. Between-subject
        covariance is what the PIP conditions on, so it needs many people: on unseen walkers
        the ankle error falls from 8.0 to 7.1 deg RMSE between 3 and 60 training subjects
        (``benchmarks/measure_ankle_floor.py``).
    """
    from pip_model.config import PIPConfig
    from pip_model.primitive import PeriodicInteractionPrimitive

    if not (duration_s > 0) or not (walk_duration_s > TRACKING_START_S):
        raise CosimValueError(f"duration_s must be > 0 and walk_duration_s > {TRACKING_START_S}"
                              f" s; got {duration_s}, {walk_duration_s}")
    if not (1 <= n_train_subjects <= n_subjects):
        raise CosimValueError(f"n_train_subjects must be in 1..n_subjects ({n_subjects}), "
                              f"got {n_train_subjects}")
    cfg_path = Path(config_path) if config_path is not None else CONFIG_PATH
    if not cfg_path.is_file():
        raise CosimRuntimeError(f"PIP config not found: {cfg_path} (the demo reads "
                                "configs/pip.toml of the source checkout)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    stage_s: dict[str, float] = {}

    # 1. data
    _stage(f"1/5 data: {n_subjects} subjects x {len(speeds)} speeds x {duration_s:g} s", progress)
    t0 = time.perf_counter()
    subjects, recs, files = generate_training_data(out / "data", n_subjects, speeds,
                                                   duration_s, seed, progress)
    stage_s["data"] = time.perf_counter() - t0
    train_ids = [s.subject_id for s in subjects[:n_train_subjects]]
    train = [r for sid, _, r in recs if sid in train_ids]

    # 2. train
    _stage(f"2/5 train: PIP on subjects {train_ids} ({len(train)} recordings)", progress)
    t0 = time.perf_counter()
    cfg = PIPConfig.from_toml(cfg_path)
    pip = PeriodicInteractionPrimitive(cfg).fit(train)
    model_path = pip.save(out / "model.npz")
    report_text = pip.report_.format()
    stage_s["train"] = time.perf_counter() - t0
    if progress:
        print(report_text, flush=True)

    # 3. FMUs
    _stage("3/5 build FMUs", progress)
    from fmu_src.build_all import build_all_fmus

    t0 = time.perf_counter()
    fmus = build_all_fmus(model_path, out / "fmus")
    stage_s["build"] = time.perf_counter() - t0
    if progress:
        for name, p in fmus.items():
            print(f"  {name}: {p}", flush=True)

    # 4. co-simulation
    from cosim.master import run_system

    unseen_seed = 1000 + int(seed)
    gait_start = demo_gait_start(unseen_seed, ramp_mps, walk_duration_s, int(seed) + 1)
    plant_start = demo_plant_start(can_latency_s)
    ctrl_start = {
        "pip": {"lookahead_s": 0.02, "cmd_min_deg": -30.0, "cmd_max_deg": 30.0,
                "cmd_max_rate_dps": 400.0},
        "baseline": {"cmd_min_deg": -30.0, "cmd_max_deg": 30.0, "cmd_max_rate_dps": 400.0},
    }
    sys_dir = out / "systems"
    sys_dir.mkdir(exist_ok=True)
    runs: dict[str, dict[str, Any]] = {}
    results = {}
    for i, ctrl in enumerate(CONTROLLERS):
        _stage(f"4/5 co-simulate ({i + 1}/2): {ctrl} controller, subject_seed {unseen_seed}, "
               f"{walk_duration_s:g} s, {ramp_mps[0]:g} -> {ramp_mps[1]:g} m/s, CAN "
               f"{can_latency_s * 1e3:g} ms", progress)
        record = _available(fmus[_FMU_NAMES[ctrl]], "controller", _RECORD)
        record = _available(fmus["GaitSource"], "gait", record)
        text = system_toml(ctrl, "../fmus", gait_start, ctrl_start[ctrl], plant_start,
                           walk_duration_s, record, connect_sensors=(ctrl == "pip"))
        sys_path = sys_dir / f"prosthesis_{ctrl}.toml"
        sys_path.write_text(text, encoding="utf-8")
        t0 = time.perf_counter()
        res = run_system(sys_path, out_dir=out / "runs" / ctrl, progress=progress)
        stage_s[f"cosim_{ctrl}"] = time.perf_counter() - t0
        m = res.metrics
        tr = m["metrics"]["tracking"]
        ds = m["components"]["controller"]["do_step"]
        runs[ctrl] = {
            "system": str(sys_path), "results": str(out / "runs" / ctrl / "results.csv"),
            "tracking": {k: tr[k] for k in ("rmse", "mae", "max", "n")},
            "command_tracking": _err(res, "controller.ankle_angle_cmd_deg",
                                     "gait.ankle_angle_deg"),
            "actuator_tracking": _err(res, "plant.ankle_angle_deg",
                                      "controller.ankle_angle_cmd_deg"),
            "phase_error": _phase_error(res["controller.phase_pct"], res["gait.phase_pct"],
                                        res.time_s, TRACKING_START_S),
            "first_steps": _first_steps(res),
            "real_time_factor": m["real_time_factor"], "wall_time_s": m["wall_time_s"],
            "controller_do_step_us": {k: ds[k] for k in ("mean_us", "p50_us", "p99_us",
                                                          "max_us")},
            "do_step_p99_us": {c: v["do_step"]["p99_us"] for c, v in m["components"].items()},
        }
        results[ctrl] = res
        if ctrl == "pip":  # the closed loop for other tools, FMUs inside (cosim/ssp.py)
            from cosim.ssp import export_ssp

            runs[ctrl]["ssp"] = str(export_ssp(sys_path, sys_dir / f"prosthesis_{ctrl}.ssp"))

    # 5. report
    _stage("5/5 report and plots", progress)
    pngs: dict[str, str] = {}
    if plots:
        from cosim.demo_plots import plot_all

        pngs = {k: p.name for k, p in plot_all(out, results, ramp_mps, walk_duration_s).items()}
    summary = {
        "out_dir": str(out),
        "seed": int(seed),
        "training": {"subject_ids": train_ids, "population_seed": int(seed),
                     "held_out_subject_ids": [s.subject_id for s in subjects[n_train_subjects:]],
                     "speeds_mps": [float(v) for v in speeds], "duration_s": float(duration_s),
                     "n_recordings": len(train), "config": str(cfg_path),
                     "model": str(model_path), "report": pip.report_.to_dict()},
        "walk": {"subject_seed": unseen_seed, "noise_seed": gait_start["noise_seed"],
                 "duration_s": float(walk_duration_s), "speed_start_mps": float(ramp_mps[0]),
                 "speed_end_mps": float(ramp_mps[1]), "can_latency_s": float(can_latency_s),
                 "tracking_start_s": TRACKING_START_S},
        "controllers": runs,
        "plots": pngs,
        "stage_time_s": stage_s,
        "wall_time_s": time.perf_counter() - t_all,
        "host": {"python": platform.python_version(), "machine": platform.machine(),
                 "cpus": os.cpu_count(),
                 "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")},
    }
    table = format_table(runs)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    (out / "report.md").write_text(_report_md(summary, table, report_text, files),
                                   encoding="utf-8")
    if progress:
        print("\n" + table, flush=True)
        print(f"\nwrote {out / 'report.md'}, {out / 'summary.json'}, and the PIP's closed loop "
              f"for other tools: {runs['pip'].get('ssp')} ({summary['wall_time_s']:.0f} s in "
              f"all)", flush=True)
    return summary


def format_table(runs: dict[str, dict[str, Any]]) -> str:
    """Markdown table: tracking error, phase error and timing per controller."""
    head = ("| controller | RMSE (deg) | MAE (deg) | max (deg) | cmd RMSE (deg) "
            "| actuator RMSE (deg) | phase RMSE (%) | first 3 s RMSE (deg) "
            "| first 3 s phase RMSE (%) | RTF | ctrl doStep p50 (us) | ctrl doStep p99 (us) |")
    lines = [head, "|" + "---|" * 12]
    for name, r in runs.items():
        t, d = r["tracking"], r["controller_do_step_us"]
        rtf = r["real_time_factor"]
        cells = [name, f"{t['rmse']:.2f}", f"{t['mae']:.2f}", f"{t['max']:.2f}",
                 f"{r['command_tracking']['rmse']:.2f}", f"{r['actuator_tracking']['rmse']:.2f}",
                 f"{r['phase_error']['rmse_pct']:.1f}",
                 f"{r['first_steps']['rmse']:.2f}", f"{r['first_steps']['phase_rmse_pct']:.1f}",
                 f"{rtf:.2f}" if rtf is not None else "n/a",
                 f"{d['p50_us']:.0f}", f"{d['p99_us']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _report_md(s: dict[str, Any], table: str, training_report: str, files) -> str:
    tr, w = s["training"], s["walk"]
    stages = ", ".join(f"{k} {v:.1f} s" for k, v in s["stage_time_s"].items())
    lines = [
        "# pipcosim demo", "",
        "## What was run", "",
        f"1. **Data**: `plant_models.gait.simulate_walk`, population seed {tr['population_seed']}"
        f" (`draw_subjects(n, {tr['population_seed']})`), subjects "
        f"{tr['subject_ids'] + tr['held_out_subject_ids']} at "
        f"{', '.join(f'{v:g}' for v in tr['speeds_mps'])} m/s, {tr['duration_s']:g} s each, "
        f"100 Hz, default sensor noise; {len(files)} recordings in `data/` "
        "(`data/manifest.json`).",
        f"2. **Training**: PIP (`{tr['config']}`) on subjects {tr['subject_ids']} "
        f"({tr['n_recordings']} recordings); subjects {tr['held_out_subject_ids']} not used. "
        "Model: `model.npz`.",
        "3. **FMUs**: `fmu_src.build_all.build_all_fmus` -> `fmus/`.",
        f"4. **Co-simulation**: unseen subject (GaitSource `subject_seed = {w['subject_seed']}`,"
        f" `noise_seed = {w['noise_seed']}`) walking {w['duration_s']:g} s with the speed "
        f"ramping {w['speed_start_mps']:g} -> {w['speed_end_mps']:g} m/s; 1 kHz "
        f"Gauss-Seidel master (`cosim.master.run_system`); actuator CAN latency "
        f"{w['can_latency_s'] * 1e3:g} ms, no jitter, no loss. System files `systems/`, "
        "results `runs/<controller>/results.csv` and `metrics.json`. The PIP's system with its "
        "FMUs as one SSP archive for other tools: `systems/prosthesis_pip.ssp` "
        "(`pipcosim run --system systems/prosthesis_pip.ssp --out DIR` runs it here).",
        "",
        f"## Results (tracking of the natural ankle angle, from t = {w['tracking_start_s']:g} s)",
        "",
        "Tracking: `plant.ankle_angle_deg` (prosthesis) vs `gait.ankle_angle_deg` (natural "
        "ankle of the simulated subject). cmd RMSE: controller command vs natural ankle "
        "(the controller's own error); actuator RMSE: prosthesis angle vs command (the "
        "actuator's error under the CAN latency and the ankle load). Phase RMSE: "
        "circular error of `controller.phase_pct` vs `gait.phase_pct`. First 3 s: the "
        "same errors before the scored window (the controller's first steps, from a cold "
        "start at the walk's first sample). RTF: simulated / "
        "wall time of the stepping loop. Timing on "
        f"{s['host']['machine']} with {s['host']['cpus']} CPUs, Python {s['host']['python']}.",
        "", table, "",
        f"Wall time of the whole demo: {s['wall_time_s']:.0f} s ({stages}).", "",
    ]
    if s["plots"]:
        lines += ["## Plots", ""]
        captions = {"ankle": "Prosthesis ankle angle vs natural, a few strides at the start "
                             "and at the end of the ramp (cf. Fig. 6 of the paper)",
                    "phase": "Gait phase: controller estimate vs true",
                    "commands": "Ankle commands of both controllers (PIP: with posterior "
                                "mean +- 2 SD)"}
        for k, name in s["plots"].items():
            lines += [f"- {captions.get(k, k)}: [{name}]({name})", "", f"![{k}]({name})", ""]
    lines += ["## Training report", "", "```", training_report, "```", ""]
    return "\n".join(lines)
