"""The phase tracker's rate gain when no heel strike carries the cadence (heel or insole out).

With the insole, heel strikes measure every stride and carry the cadence; without the heel
sensor (or the whole insole) the cadence is only what the phase lookup's alpha-beta tracker
makes of it: ``[tracker] rate_gain``, and at the start ``acquisition_rate_gain`` decaying to it
with ``acquisition_rate_tau_s``. This benchmark streams walks through the online estimator of a
trained model file (default: the demo's, ``out/demo/model.npz``) at 100 Hz, once per setting
``RATE`` (a fixed gain) or ``RATE,ACQ,TAU`` (the start's gain ACQ decaying to RATE in TAU s),
in three sensor cases:

- ``live``: every sensor (the gain then acts only before the first heel strike and while
  strikes are missing);
- ``heel_out``: the heel pressure missing (NaN) throughout;
- ``insole_out``: all four pressures missing throughout (the IMUs alone).

Walks: each subject (default seeds 3000-3011: a population of its own, neither the demo's
training people nor the 2000-2011 of the closed-loop benchmarks) walks a 60 s ramp 0.6 -> 1.3
m/s (the demo's walk) and 30 s at 0.8 and at 1.2 m/s. Reported per case, walk and gain, over
subjects (RMS): phase RMSE (% of the cycle) and ankle RMSE (deg), both from 3 s; and the
worst subject's phase RMSE; also per window of the walk (3-10, 10-20, 20-30, 30-60 s), where
the start and the steady state part.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_rate_gain.py \\
        --model out/demo/model.npz --settings 0.2 0.5 0.2,1.0,3 --workers 2 \\
        --out out/bench/rate_gain.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pip_model.errors import PIPValueError  # noqa: E402
from pip_model.phase import PhaseTrackerConfig, phase_difference  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.channels import OBSERVED_CHANNELS  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subject  # noqa: E402

SAMPLE_RATE_HZ = 100.0
FROM_S = 3.0
WINDOWS_S = ((3.0, 10.0), (10.0, 20.0), (20.0, 30.0), (30.0, 60.0))
WALKS = {
    "ramp 0.6-1.3 m/s, 60 s": (lambda: SpeedProfile.ramp(0.6, 1.3, 0.0, 60.0), 60.0, 9),
    "0.8 m/s, 30 s": (lambda: SpeedProfile.constant(0.8), 30.0, 3),
    "1.2 m/s, 30 s": (lambda: SpeedProfile.constant(1.2), 30.0, 4),
}
CASES = {
    "live": (),
    "heel_out": ("heel_pressure_mbar",),
    "insole_out": tuple(c for c in OBSERVED_CHANNELS if c.endswith("_pressure_mbar")),
}


def parse_setting(text: str) -> dict[str, float]:
    """``RATE`` or ``RATE,ACQ,TAU`` as tracker fields (ValueError on anything else)."""
    parts = [float(v) for v in text.split(",")]
    if len(parts) == 1:
        return {"rate_gain": parts[0], "acquisition_rate_gain": 0.0}
    if len(parts) == 3:
        return dict(zip(("rate_gain", "acquisition_rate_gain", "acquisition_rate_tau_s"), parts,
                        strict=True))
    raise ValueError(f"expected RATE or RATE,ACQ,TAU, got {text!r}")


def _rmse(err: np.ndarray, time_s: np.ndarray, lo: float, hi: float) -> float:
    w = (time_s >= lo) & (time_s < hi)
    return float(np.sqrt(np.mean(err[w] ** 2))) if w.any() else float("nan")


def measure_subject(model_path: Path, subject: int, settings: list[str]) -> dict:
    """Phase and ankle RMSE of one subject's walks, per case and setting: {walk: {case:
    {setting: {"phase_rmse_pct", "ankle_rmse_deg": from FROM_S; "..._windows": per
    WINDOWS_S}}}}."""
    model = PeriodicInteractionPrimitive.load(model_path)
    obs = list(model.observed_names)
    ia = model.channel_names.index("ankle_angle_deg")
    k0 = round(FROM_S * SAMPLE_RATE_HZ)
    out: dict = {}
    for walk, (profile, duration_s, seed) in WALKS.items():
        rec = simulate_walk(draw_subject(subject), profile(), duration_s, SAMPLE_RATE_HZ,
                            seed=seed)
        truth = rec.data[k0:, rec.index("ankle_angle_deg")]
        time_s = rec.time_s[k0:]
        for case, missing in CASES.items():
            x = rec.select(obs).copy()
            for name in missing:
                if name in obs:
                    x[:, obs.index(name)] = np.nan
            for setting in settings:
                tracker = dataclasses.replace(model.config.tracker, **parse_setting(setting))
                est = model.start_estimator(sample_period_s=1.0 / SAMPLE_RATE_HZ,
                                            tracker=tracker)
                steps = [est.step(row) for row in x]
                phase = np.array([s.phase_pct for s in steps[k0:]])
                ankle = np.array([s.mean[ia] for s in steps[k0:]])
                err = phase_difference(phase, rec.phase_pct[k0:])
                out.setdefault(walk, {}).setdefault(case, {})[setting] = {
                    "phase_rmse_pct": _rmse(err, time_s, FROM_S, np.inf),
                    "ankle_rmse_deg": _rmse(ankle - truth, time_s, FROM_S, np.inf),
                    "phase_rmse_pct_windows": [_rmse(err, time_s, *w) for w in WINDOWS_S],
                    "ankle_rmse_deg_windows": [_rmse(ankle - truth, time_s, *w)
                                               for w in WINDOWS_S],
                }
    return out


def _rms(values) -> float:
    """RMS over the finite values (NaN if none: a window past a walk's end)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=Path("out/demo/model.npz"))
    ap.add_argument("--settings", nargs="+", default=["0.2", "0.5", "0.2,1.0,3"],
                    metavar="RATE[,ACQ,TAU]",
                    help="rate_gain, or rate_gain,acquisition_rate_gain,acquisition_rate_tau_s "
                         "(default: 0.2 0.5 0.2,1.0,3)")
    ap.add_argument("--subjects", type=int, nargs="+", default=list(range(3000, 3012)),
                    help="walker subject seeds (default 3000-3011)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/rate_gain.json"))
    args = ap.parse_args(argv)
    try:
        for setting in args.settings:
            PhaseTrackerConfig(**parse_setting(setting))  # validates
    except (ValueError, PIPValueError) as exc:
        ap.error(f"--settings: {exc}")
    if args.workers < 1:
        ap.error(f"--workers: expected >= 1, got {args.workers}")
    if not args.model.is_file():
        ap.error(f"--model: {args.model} not found (make demo writes out/demo/model.npz)")
    t0 = time.perf_counter()
    per_subject = {}
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {s: pool.submit(measure_subject, args.model, s, args.settings)
                   for s in args.subjects}
        for s, fut in futures.items():
            per_subject[str(s)] = fut.result()
            print(f"subject {s} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    summary: dict = {}
    print(f"{'case':11s} {'walk':24s} {'setting':>11s} {'phase RMSE %':>12s} {'(worst)':>8s} "
          f"{'ankle RMSE deg':>14s}   phase by window %")
    for case in CASES:
        for walk in [*WALKS, "all walks"]:
            for setting in args.settings:
                walks = list(WALKS) if walk == "all walks" else [walk]
                v = [per_subject[str(s)][w][case][setting] for s in args.subjects for w in walks]
                row = {
                    "phase_rmse_pct": _rms([r["phase_rmse_pct"] for r in v]),
                    "phase_rmse_pct_worst": max(r["phase_rmse_pct"] for r in v),
                    "ankle_rmse_deg": _rms([r["ankle_rmse_deg"] for r in v]),
                    "phase_rmse_pct_windows": [_rms([r["phase_rmse_pct_windows"][i] for r in v])
                                               for i in range(len(WINDOWS_S))],
                    "ankle_rmse_deg_windows": [_rms([r["ankle_rmse_deg_windows"][i] for r in v])
                                               for i in range(len(WINDOWS_S))],
                }
                summary.setdefault(case, {}).setdefault(walk, {})[setting] = row
                print(f"{case:11s} {walk:24s} {setting:>11s} {row['phase_rmse_pct']:12.2f} "
                      f"{row['phase_rmse_pct_worst']:8.1f} {row['ankle_rmse_deg']:14.2f}   "
                      + " ".join(f"{p:5.2f}" for p in row["phase_rmse_pct_windows"]))
    out = {"model": str(args.model), "sample_rate_hz": SAMPLE_RATE_HZ, "from_s": FROM_S,
           "subjects": args.subjects, "settings": args.settings,
           "windows_s": [list(w) for w in WINDOWS_S],
           "cases": {k: list(v) for k, v in CASES.items()}, "walks": list(WALKS),
           "summary": summary, "per_subject": per_subject,
           "wall_time_s": time.perf_counter() - t0}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out} ({out['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
