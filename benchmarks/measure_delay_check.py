"""The delayed-input check offline: false alarms on live sensors, and what it saves on late ones.

A trained model file (default: the demo's, ``out/demo/model.npz``) streams walks at 100 Hz
through the online estimator, once per threshold of ``delayed_input_s`` (0 = the check off):

- ``fault_free``: 12 unseen subjects (seeds 2000-2011) x 3 walks (60 s ramp 0.6 -> 1.3 m/s,
  30 s at 0.8 and at 1.2 m/s): ankle RMSE from 3 s, over walks (RMS), and the seconds a live
  channel was flagged (a false alarm);
- ``delayed``: the sensor-fault campaign's 2 subjects (1001, 1002) at 1.1 m/s for 20 s, each
  observed channel 20 / 50 / 100 ms late from 10 s (the walker's own samples, shifted): ankle
  RMSE from 5 s and the seconds flagged.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_delay_check.py \\
        --model out/demo/model.npz --thresholds 0 0.03 0.04 --out out/bench/delay_check.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pip_model.online import Status  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subject  # noqa: E402

SAMPLE_RATE_HZ = 100.0
FREE_SUBJECTS = tuple(range(2000, 2012))
FREE_WALKS = (
    ("ramp 0.6-1.3 m/s, 60 s", lambda: SpeedProfile.ramp(0.6, 1.3, 0.0, 60.0), 60.0, 9),
    ("0.8 m/s, 30 s", lambda: SpeedProfile.constant(0.8), 30.0, 3),
    ("1.2 m/s, 30 s", lambda: SpeedProfile.constant(1.2), 30.0, 4),
)
DELAY_SUBJECTS = (1001, 1002)
DELAYS_SAMPLES = (2, 5, 10)
FAULT_START_S = 10.0


def stream(model, x: np.ndarray, threshold_s: float) -> tuple[np.ndarray, float]:
    """Ankle estimate per sample and the seconds with DELAYED_INPUT set."""
    est = model.start_estimator(sample_period_s=1.0 / SAMPLE_RATE_HZ,
                                delayed_input_s=threshold_s)
    ia = model.channel_names.index("ankle_angle_deg")
    ankle, flagged = np.empty(len(x)), 0
    for k, row in enumerate(x):
        r = est.step(row)
        ankle[k] = r.mean[ia]
        flagged += bool(r.status & Status.DELAYED_INPUT)
    return ankle, flagged / SAMPLE_RATE_HZ


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=Path("out/demo/model.npz"))
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.0, 0.03, 0.04],
                    help="delayed_input_s values to compare (0 = off)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/delay_check.json"))
    args = ap.parse_args(argv)
    model = PeriodicInteractionPrimitive.load(args.model)
    obs = list(model.observed_names)
    t0 = time.perf_counter()
    out: dict = {"model": str(args.model), "thresholds_s": args.thresholds,
                 "sample_rate_hz": SAMPLE_RATE_HZ, "fault_free": {}, "delayed": {}}
    errs = {t: [] for t in args.thresholds}
    flagged = {t: 0.0 for t in args.thresholds}
    total_s = 0.0
    for sid in FREE_SUBJECTS:
        for name, profile, duration_s, seed in FREE_WALKS:
            rec = simulate_walk(draw_subject(sid), profile(), duration_s, SAMPLE_RATE_HZ,
                                seed=seed)
            x, truth = rec.select(obs), rec.data[:, rec.channel_names.index("ankle_angle_deg")]
            k0 = round(3.0 * SAMPLE_RATE_HZ)
            total_s += duration_s
            for t in args.thresholds:
                ankle, f = stream(model, x, t)
                errs[t].append(rmse(ankle[k0:], truth[k0:]))
                flagged[t] += f
                if f:
                    out["fault_free"].setdefault("walks_flagged", []).append(
                        {"subject": sid, "walk": name, "threshold_s": t, "flagged_s": f})
        print(f"fault-free subject {sid} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    out["fault_free"]["walking_s"] = total_s
    out["fault_free"]["per_threshold"] = {
        str(t): {"ankle_rmse_deg": float(np.sqrt(np.mean(np.square(errs[t])))),
                 "flagged_s": flagged[t]} for t in args.thresholds}
    for sid in DELAY_SUBJECTS:
        rec = simulate_walk(draw_subject(sid), SpeedProfile.constant(1.1), 20.0, SAMPLE_RATE_HZ,
                            seed=5)
        x, truth = rec.select(obs), rec.data[:, rec.channel_names.index("ankle_angle_deg")]
        k0, kf = round(5.0 * SAMPLE_RATE_HZ), round(FAULT_START_S * SAMPLE_RATE_HZ)
        rows = {"fault-free": {str(t): rmse(stream(model, x, t)[0][k0:], truth[k0:])
                               for t in args.thresholds}}
        for j, ch in enumerate(obs):
            for d in DELAYS_SAMPLES:
                late = x.copy()
                late[kf:, j] = x[kf - d:-d, j]
                cell = {}
                for t in args.thresholds:
                    ankle, f = stream(model, late, t)
                    cell[str(t)] = {"ankle_rmse_deg": rmse(ankle[k0:], truth[k0:]),
                                    "flagged_s": f}
                rows[f"{ch} {1000 * d / SAMPLE_RATE_HZ:.0f} ms"] = cell
        out["delayed"][str(sid)] = rows
        print(f"delayed subject {sid} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    out["wall_time_s"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(json.dumps(out["fault_free"]["per_threshold"], indent=1))
    # Mean over the 2 subjects, per channel and delay.
    for ch in obs:
        for d in DELAYS_SAMPLES:
            key = f"{ch} {1000 * d / SAMPLE_RATE_HZ:.0f} ms"
            cells = [out["delayed"][str(s)][key] for s in DELAY_SUBJECTS]
            print(f"{key:28s} " + "  ".join(
                f"{t}: {np.mean([c[str(t)]['ankle_rmse_deg'] for c in cells]):.2f}"
                for t in args.thresholds))
    print(f"wrote {args.out} ({out['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
