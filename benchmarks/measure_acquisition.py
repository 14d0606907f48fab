"""A controller's first steps: phase and ankle error after a cold start, with each acquisition aid.

The estimator starts at an arbitrary point of a walk, knowing nothing of the person: its
phase comes from the lookup (ambiguous where stance and late swing overlap), its cadence from
the prior's mean (35 % too fast at 0.5 m/s), until heel strikes have measured a stride. Five
aids act in that time (``pip_model.phase.PhaseTrackerConfig``, ``pip_model.config.FilterConfig``):

- ``start_match``: the first phase from all sensors matched against the prior's curves;
- ``unload_cadence``: the heel unload after the first strike sets cadence and phase;
- ``toe_off_cadence``: toe-off after the first strike sets them again, more precisely;
- ``acquisition_phase_gain``: a raised lookup gain until the first strike;
- ``acquisition_noise_scale``: observation noise x100 until the first strike, so the weights
  are not conditioned on the wrong part of the cycle.

Each variant switches one aid off (``none``: all five off, the behaviour before them). The
model is the demo's (``make demo`` writes it), the walkers are unseen subjects
``draw_subject(3000 + i)`` (no other script of the project uses them; the aids were tuned on
subjects 2000-2007): constant speeds 0.5-1.3 m/s, 10 s at 100 Hz, default sensors, and four
starts per walk (0, 0.3, 0.6, 0.9 s into it). Scored: the current-phase ankle estimate
(``StepResult.mean``) against the natural ankle, and the phase, as RMSE over windows of time
since the start; ``lock_s`` is the time after which the phase error stays below 5 % (median
over starts). Writes JSON and a PNG of the RMS errors against time since the start.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_acquisition.py --model out/demo/model.npz
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pip_model.errors import PIPFileError  # noqa: E402
from pip_model.model_file import load_model  # noqa: E402
from pip_model.phase import phase_difference  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subject  # noqa: E402

SPEEDS_MPS = (0.5, 0.7, 0.9, 1.1, 1.3)
START_OFFSETS_S = (0.0, 0.3, 0.6, 0.9)
WALK_S = 10.0
RATE_HZ = 100.0
SCORED_S = 8.0  # of each start: 0 .. 8 s after it
WINDOWS_S = ((0.0, 0.5), (0.5, 1.5), (1.5, 3.0), (5.0, SCORED_S))
LOCK_PCT = 5.0
VARIANTS = {
    # name: (start_match, unload_cadence, toe_off_cadence, acquisition_phase_gain,
    # acquisition_noise_scale); None = the model's setting
    "default": None,
    "no_start_match": (False, None, None, None, None),
    "no_unload_cadence": (None, False, None, None, None),
    "no_toe_off_cadence": (None, None, False, None, None),
    "no_acquisition_gain": (None, None, None, 0.0, None),
    "no_acquisition_noise": (None, None, None, None, 1.0),
    "none": (False, False, False, 0.0, 1.0),
}


def _estimator(model, variant):
    tracker, noise = model.config.tracker, None
    spec = VARIANTS[variant]
    if spec is not None:
        match, unload, toe_off, gain, noise = spec
        changes = {}
        if match is not None:
            changes["start_match"] = match
        if unload is not None:
            changes["unload_cadence"] = unload
        if toe_off is not None:
            changes["toe_off_cadence"] = toe_off
        if gain is not None:
            changes["acquisition_phase_gain"] = gain
        tracker = dataclasses.replace(tracker, **changes)
    return model.start_estimator(sample_period_s=1.0 / RATE_HZ, tracker=tracker,
                                 acquisition_noise_scale=noise)


def _lock_time(phase_err: np.ndarray) -> float:
    """Seconds after which |phase error| stays below LOCK_PCT (inf if never)."""
    bad = np.flatnonzero(np.abs(phase_err) >= LOCK_PCT)
    if bad.size == 0:
        return 0.0
    if bad[-1] == phase_err.size - 1:
        return float("inf")
    return float((bad[-1] + 1) / RATE_HZ)


def _rmse(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e * e)))


def measure(model_path: Path, n_subjects: int, progress: bool = True) -> dict:
    from tqdm import tqdm

    model = load_model(model_path)
    j = model.channel_names.index("ankle_angle_deg")
    n_scored = int(round(SCORED_S * RATE_HZ))
    runs = [(i, v, o) for i in range(n_subjects) for v in SPEEDS_MPS for o in START_OFFSETS_S]
    phase_err = {k: np.empty((len(runs), n_scored)) for k in VARIANTS}
    ankle_err = {k: np.empty((len(runs), n_scored)) for k in VARIANTS}
    t0 = time.perf_counter()
    recs = {}
    for r, (i, v, off) in enumerate(tqdm(runs, desc="starts", disable=not progress)):
        if (i, v) not in recs:
            recs = {(i, v): simulate_walk(draw_subject(3000 + i), SpeedProfile.constant(v),
                                          WALK_S, RATE_HZ, seed=1 + i)}
        rec = recs[(i, v)]
        k0 = int(round(off * RATE_HZ))
        x = rec.select(model.observed_names)[k0 : k0 + n_scored]
        truth_phase = rec.phase_pct[k0 : k0 + n_scored]
        truth_ankle = rec.channel("ankle_angle_deg")[k0 : k0 + n_scored]
        for name in VARIANTS:
            est = _estimator(model, name)
            out = [est.step(row) for row in x]
            phase = np.array([s.phase_pct for s in out])
            phase_err[name][r] = phase_difference(phase, truth_phase)
            ankle_err[name][r] = np.array([s.mean[j] for s in out]) - truth_ankle
    elapsed = time.perf_counter() - t0
    speeds = np.array([v for _, v, _ in runs])
    results = {}
    for name in VARIANTS:
        res = {"windows": {}, "by_speed": {}}
        for lo, hi in WINDOWS_S:
            w = slice(int(lo * RATE_HZ), int(hi * RATE_HZ))
            res["windows"][f"{lo:g}-{hi:g} s"] = {
                "phase_rmse_pct": _rmse(phase_err[name][:, w]),
                "ankle_rmse_deg": _rmse(ankle_err[name][:, w]),
            }
        first = slice(0, int(3.0 * RATE_HZ))
        for v in SPEEDS_MPS:
            m = speeds == v
            locks = [_lock_time(e) for e in phase_err[name][m]]
            res["by_speed"][f"{v:g} m/s"] = {
                "phase_rmse_0_3s_pct": _rmse(phase_err[name][m][:, first]),
                "ankle_rmse_0_3s_deg": _rmse(ankle_err[name][m][:, first]),
                "lock_s_median": float(np.median(locks)),
            }
        locks = [_lock_time(e) for e in phase_err[name]]
        res["lock_s_median"] = float(np.median(locks))
        res["lock_s_p90"] = float(np.percentile(locks, 90))
        res["never_locked"] = int(np.sum(~np.isfinite(locks)))
        res["rms_curve_phase_pct"] = np.sqrt(np.mean(phase_err[name] ** 2, axis=0)).tolist()
        res["rms_curve_ankle_deg"] = np.sqrt(np.mean(ankle_err[name] ** 2, axis=0)).tolist()
        results[name] = res
    return {
        "question": "phase and ankle error of a cold-started estimator, with each acquisition "
                    "aid switched off in turn",
        "model": str(model_path),
        "protocol": {
            "subjects": [3000 + i for i in range(n_subjects)], "speeds_mps": list(SPEEDS_MPS),
            "start_offsets_s": list(START_OFFSETS_S), "walk_s": WALK_S, "rate_hz": RATE_HZ,
            "scored_s": SCORED_S, "lock_threshold_pct": LOCK_PCT, "n_starts": len(runs),
            "variants": {k: v for k, v in VARIANTS.items()},
        },
        "results": results,
        "elapsed_s": elapsed,
        "platform": {"python": platform.python_version(), "numpy": np.__version__},
    }


def format_table(data: dict) -> str:
    lines = []
    windows = [f"{lo:g}-{hi:g} s" for lo, hi in WINDOWS_S]
    head = "variant                 " + "".join(f"{w:>16}" for w in windows) + "  lock median/p90"
    lines += ["phase RMSE (%) | ankle RMSE (deg) by time since the start", head]
    for name, res in data["results"].items():
        cells = "".join(
            f"{c['phase_rmse_pct']:7.2f} |{c['ankle_rmse_deg']:6.2f} "
            for c in (res["windows"][w] for w in windows)
        )
        lines.append(f"{name:24}{cells}  {res['lock_s_median']:.2f} / {res['lock_s_p90']:.2f} s")
    lines += ["", "by speed (default | none): phase RMSE 0-3 s, ankle RMSE 0-3 s, lock median"]
    d, n = data["results"]["default"]["by_speed"], data["results"]["none"]["by_speed"]
    for v in d:
        lines.append(
            f"  {v:8} {d[v]['phase_rmse_0_3s_pct']:6.2f} | {n[v]['phase_rmse_0_3s_pct']:6.2f} %"
            f"   {d[v]['ankle_rmse_0_3s_deg']:5.2f} | {n[v]['ankle_rmse_0_3s_deg']:5.2f} deg"
            f"   {d[v]['lock_s_median']:.2f} | {n[v]['lock_s_median']:.2f} s"
        )
    return "\n".join(lines)


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    t = np.arange(int(round(SCORED_S * RATE_HZ))) / RATE_HZ
    for name, res in data["results"].items():
        style = {"lw": 2.0} if name in ("default", "none") else {"lw": 1.0, "alpha": 0.8}
        axes[0].plot(t, res["rms_curve_phase_pct"], label=name, **style)
        axes[1].plot(t, res["rms_curve_ankle_deg"], label=name, **style)
    axes[0].set_ylabel("phase RMSE over starts (%)")
    axes[1].set_ylabel("ankle RMSE over starts (deg)")
    axes[1].set_xlabel("time since the estimator's start (s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Cold starts: {data['protocol']['n_starts']} starts, unseen subjects, "
                      f"0.5-1.3 m/s")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", type=Path, default=Path("out/demo/model.npz"),
                        help="model file (default: the demo's; run `make demo` first)")
    parser.add_argument("--subjects", type=int, default=12, help="unseen subjects (default 12)")
    parser.add_argument("--out", type=Path, default=Path("out/bench/acquisition.json"))
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args()
    if args.subjects < 1:
        parser.error("--subjects: expected >= 1")
    if not args.model.is_file():
        parser.error(f"--model: {args.model} not found (run `make demo` first, or pass one)")
    try:
        data = measure(args.model, args.subjects, progress=not args.no_progress)
    except PIPFileError as exc:
        parser.error(str(exc))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    png = args.out.with_suffix(".png")
    plot(data, png)
    print(format_table(data))
    print(f"written to {args.out} and {png} ({data['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
