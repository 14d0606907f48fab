"""Velocity channels' observation-noise scale: knee and ankle error on unseen subjects.

The angular velocities are derivatives of angles that are observed too, and their basis-fit
residuals are as smooth as the angles'; counted as independent samples they weigh the same
deviation twice. For each scale ``k`` of ``[filter] channel_noise_scale`` on
``shank_velocity_dps`` and ``thigh_velocity_dps`` (every other setting from the model file),
streams each unseen subject's walk (the demo's 0.6 -> 1.3 m/s ramp over 60 s, 100 Hz) through
the estimator offline and writes the ankle and knee angle RMSE (from t = 3 s) per subject and
the RMS over subjects (JSON, default ``out/bench/channel_noise.json``).

    python benchmarks/measure_channel_noise.py --model out/demo/model.npz \\
        --subjects 2000 ... 2011 --scales 1 3 10 30
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pip_model.evaluation import stream_recording  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subject  # noqa: E402

VELOCITY_CHANNELS = ("shank_velocity_dps", "thigh_velocity_dps")
SCORED_FROM_S = 3.0
SCORED = ("ankle_angle_deg", "knee_angle_deg")


def run(model_path: Path, subjects, scales, duration_s: float = 60.0) -> dict:
    """RMSE of the scored channels per scale and subject."""
    model = PeriodicInteractionPrimitive.load(model_path)
    recs = {s: simulate_walk(draw_subject(s), SpeedProfile.ramp(0.6, 1.3, 0.0, duration_s),
                             duration_s, 100.0, seed=s) for s in subjects}
    idx = [model.channel_names.index(c) for c in SCORED]
    skip = int(SCORED_FROM_S * 100)
    rows = []
    for k in scales:
        t0 = time.perf_counter()
        model.config = replace(model.config, filter=replace(
            model.config.filter, channel_noise_scale={c: k for c in VELOCITY_CHANNELS}))
        per = {c: {} for c in SCORED}
        for s, rec in recs.items():
            res = stream_recording(model, rec, "pip")
            err = (res.mean - res.truth)[skip:, idx]
            for j, c in enumerate(SCORED):
                per[c][str(s)] = float(np.sqrt(np.mean(err[:, j] ** 2)))
        row = {"velocity_noise_scale": float(k), "seconds": time.perf_counter() - t0}
        for c in SCORED:
            v = np.array(list(per[c].values()))
            row[f"{c}_rmse_rms_over_subjects"] = float(np.sqrt(np.mean(v**2)))
            row[f"{c}_rmse_per_subject"] = per[c]
        rows.append(row)
        print(json.dumps({k2: v2 for k2, v2 in row.items() if "per_subject" not in k2}),
              flush=True)
    return {"model": str(model_path), "walk": f"0.6 -> 1.3 m/s ramp, {duration_s:g} s",
            "scored_from_s": SCORED_FROM_S, "subjects": list(subjects), "rows": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=Path("out/demo/model.npz"))
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(2000, 2012)),
                        help="draw_subject seeds of unseen subjects")
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 3.0, 10.0, 30.0])
    parser.add_argument("--duration", type=float, default=60.0, help="walk length (s)")
    parser.add_argument("--out", type=Path, default=Path("out/bench/channel_noise.json"))
    args = parser.parse_args(argv)
    if not args.model.is_file():
        parser.error(f"--model {args.model}: no such file (run `make demo` first)")
    if any(not (k > 0) for k in args.scales):
        parser.error(f"--scales: expected values > 0, got {args.scales}")
    doc = run(args.model, args.subjects, args.scales, args.duration)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
