"""The fallback phase pair (the thigh IMU) offline: what it saves when the shank IMU is out.

A trained model file with a ``[channels] phase_fallback`` pair (default: the demo's,
``out/demo/model.npz``) streams walks at 100 Hz through the online estimator twice per case:
with the fallback lookup, and with it off (``use_phase_fallback=False``, the tracker as before
it). Each subject (default seeds 3000-3011, a population of its own) walks the demo's 60 s ramp
0.6 -> 1.3 m/s. Cases, each on the IMUs alone (the four pressures missing, ``imu ...``) and
with every sensor (``all ...``):

- ``fault-free``;
- ``shank dead``: the shank IMU missing throughout (dead at power-up);
- ``shank missing 10 s`` / ``shank zeros 10 s`` / ``shank stuck 10 s``: from 20 to 30 s the
  shank's two channels are NaN, 0, or held at their last value (the frozen-input check);
- ``shank 50 ms late``: from 20 s on, the shank's samples 50 ms late (the delayed-input check).

Reported per case and variant, over subjects (RMS): phase RMSE (% of the cycle) and ankle
RMSE (deg), from 3 s; the phase RMSE over 20-30 s (the fault's window); and the share of
samples on which the fallback tracked the phase (status PHASE_FALLBACK).

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_phase_fallback.py \\
        --model out/demo/model.npz --workers 2 --out out/bench/phase_fallback.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pip_model.online import Status  # noqa: E402
from pip_model.phase import phase_difference  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.channels import OBSERVED_CHANNELS  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subject  # noqa: E402

SAMPLE_RATE_HZ = 100.0
FROM_S = 3.0
FAULT_S = (20.0, 30.0)
LATE_SAMPLES = 5
INSOLE = tuple(c for c in OBSERVED_CHANNELS if c.endswith("_pressure_mbar"))
FAULTS = ("fault-free", "shank dead", "shank missing 10 s", "shank zeros 10 s",
          "shank stuck 10 s", "shank 50 ms late")
VARIANTS = {"fallback": True, "off": False}


def apply_fault(x: np.ndarray, time_s: np.ndarray, shank: list[int], fault: str) -> np.ndarray:
    """A copy of ``x`` (n_samples, n_observed) with ``fault`` on the ``shank`` columns."""
    x = x.copy()
    window = (time_s >= FAULT_S[0]) & (time_s < FAULT_S[1])
    k0 = int(np.argmax(window))
    for j in shank:
        if fault == "shank dead":
            x[:, j] = np.nan
        elif fault == "shank missing 10 s":
            x[window, j] = np.nan
        elif fault == "shank zeros 10 s":
            x[window, j] = 0.0
        elif fault == "shank stuck 10 s":
            x[window, j] = x[k0 - 1, j]
        elif fault == "shank 50 ms late":
            x[k0:, j] = x[k0 - LATE_SAMPLES:-LATE_SAMPLES, j]
    return x


def _rmse(err: np.ndarray, keep: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err[keep] ** 2)))


def measure_subject(model_path: Path, subject: int) -> dict:
    """{"imu"/"all": {fault: {variant: {"phase_rmse_pct", "ankle_rmse_deg",
    "phase_rmse_fault_pct", "fallback_share"}}}} of one subject's walk."""
    model = PeriodicInteractionPrimitive.load(model_path)
    obs = list(model.observed_names)
    shank = [obs.index(c) for c in model.config.phase]
    ia = model.channel_names.index("ankle_angle_deg")
    rec = simulate_walk(draw_subject(subject), SpeedProfile.ramp(0.6, 1.3, 0.0, 60.0), 60.0,
                        SAMPLE_RATE_HZ, seed=9)
    t = rec.time_s
    scored, in_fault = t >= FROM_S, (t >= FAULT_S[0]) & (t < FAULT_S[1])
    truth = rec.data[:, rec.index("ankle_angle_deg")]
    out: dict = {}
    for sensors in ("imu", "all"):
        base = rec.select(obs).copy()
        if sensors == "imu":
            base[:, [obs.index(c) for c in INSOLE if c in obs]] = np.nan
        for fault in FAULTS:
            x = apply_fault(base, t, shank, fault)
            for variant, use in VARIANTS.items():
                est = model.start_estimator(sample_period_s=1.0 / SAMPLE_RATE_HZ,
                                            use_phase_fallback=use)
                steps = [est.step(row) for row in x]
                err = phase_difference(np.array([s.phase_pct for s in steps]), rec.phase_pct)
                ankle = np.array([s.mean[ia] for s in steps])
                used = np.array([bool(s.status & Status.PHASE_FALLBACK) for s in steps])
                out.setdefault(sensors, {}).setdefault(fault, {})[variant] = {
                    "phase_rmse_pct": _rmse(err, scored),
                    "ankle_rmse_deg": _rmse(ankle - truth, scored),
                    "phase_rmse_fault_pct": _rmse(err, in_fault),
                    "fallback_share": float(used[scored].mean()),
                }
    return out


def _rms(values) -> float:
    return float(np.sqrt(np.mean(np.asarray(values, dtype=float) ** 2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=Path("out/demo/model.npz"))
    ap.add_argument("--subjects", type=int, nargs="+", default=list(range(3000, 3012)),
                    help="walker subject seeds (default 3000-3011)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/phase_fallback.json"))
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error(f"--workers: expected >= 1, got {args.workers}")
    if not args.model.is_file():
        ap.error(f"--model: {args.model} not found (make demo writes out/demo/model.npz)")
    model = PeriodicInteractionPrimitive.load(args.model)
    if model.fallback_lookup_ is None:
        ap.error(f"--model: {args.model} has no [channels] phase_fallback lookup (retrain it "
                 "with configs/pip.toml)")
    t0 = time.perf_counter()
    per_subject = {}
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {s: pool.submit(measure_subject, args.model, s) for s in args.subjects}
        for s, fut in futures.items():
            per_subject[str(s)] = fut.result()
            print(f"subject {s} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    summary: dict = {}
    print(f"{'sensors':7s} {'fault':20s} {'variant':>8s} {'phase RMSE %':>12s} "
          f"{'20-30 s %':>9s} {'ankle RMSE deg':>14s} {'fallback':>8s}")
    for sensors in ("imu", "all"):
        for fault in FAULTS:
            for variant in VARIANTS:
                v = [per_subject[str(s)][sensors][fault][variant] for s in args.subjects]
                row = {key: _rms([r[key] for r in v])
                       for key in ("phase_rmse_pct", "phase_rmse_fault_pct", "ankle_rmse_deg")}
                row["fallback_share"] = float(np.mean([r["fallback_share"] for r in v]))
                row["phase_rmse_pct_worst"] = max(r["phase_rmse_pct"] for r in v)
                summary.setdefault(sensors, {}).setdefault(fault, {})[variant] = row
                print(f"{sensors:7s} {fault:20s} {variant:>8s} {row['phase_rmse_pct']:12.2f} "
                      f"{row['phase_rmse_fault_pct']:9.2f} {row['ankle_rmse_deg']:14.2f} "
                      f"{100 * row['fallback_share']:7.1f}%")
    out = {"model": str(args.model), "sample_rate_hz": SAMPLE_RATE_HZ, "from_s": FROM_S,
           "fault_window_s": list(FAULT_S), "subjects": args.subjects, "faults": list(FAULTS),
           "summary": summary, "per_subject": per_subject,
           "wall_time_s": time.perf_counter() - t0}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out} ({out['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
