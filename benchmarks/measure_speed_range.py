"""Walking speeds inside and outside the trained range, offline.

A trained model file (default: the demo's, ``out/demo/model.npz``, trained at 0.5-1.3 m/s)
streams walks at 100 Hz through the online estimator. Each unseen subject (default seeds
3000-3011, a population of its own) walks 30 s at each constant speed (default 0.3 to 1.9 m/s),
once with every sensor and once on the IMUs alone (the four pressures missing). Scored from
5 s on, per speed and sensor set, over subjects (RMS):

- ``phase_rmse_pct``: the estimator's phase against the walker's (% of the cycle);
- ``ankle_rmse_deg``: its ankle-angle estimate against the walker's;
- ``reference_rmse_deg``: the model's prior mean ankle curve played at the walker's true phase
  (a time-based controller with perfect timing, the bound of README "Why the tracking target
  cannot be met");
- ``cadence_error_pct``: the estimator's phase rate against the walker's (RMS, % of the rate);
- ``far_share`` / ``extrapolated_share`` / ``gated_share``: samples with the status bits
  PHASE_FAR (the lookup's nearest cell is far), PHASE_EXTRAPOLATED (no usable lookup: the
  phase runs on at its rate) and GATED (the innovation gate held values out);
- ``cadence_resets``: samples on which the cadence guard reset the phase rate (status
  CADENCE_RESET, :mod:`pip_model.cadence_guard`), over the whole walk, summed over subjects.

``--no-cadence-guard`` runs the estimator without the guard. ``--train-speeds V ...`` first
trains a model the demo's way (its 20 training people of seed 0, 60 s at each speed,
``configs/pip.toml``) at those speeds instead, into ``--train-out``, and measures that one.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_speed_range.py \\
        --model out/demo/model.npz --workers 2 --out out/bench/speed_range.json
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
WALK_S = 30.0
FROM_S = 5.0
SPEEDS_MPS = (0.3, 0.4, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7, 1.9)
INSOLE = tuple(c for c in OBSERVED_CHANNELS if c.endswith("_pressure_mbar"))
SENSOR_SETS = ("all", "imu")
KEYS = ("phase_rmse_pct", "ankle_rmse_deg", "reference_rmse_deg", "cadence_error_pct",
        "far_share", "extrapolated_share", "gated_share", "cadence_resets")


def _rmse(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err**2)))


def measure_subject(model_path: Path, subject: int, speeds: tuple[float, ...],
                    cadence_guard: bool = True) -> dict:
    """{speed: {sensor set: {key of KEYS: value}}} for one subject."""
    model = PeriodicInteractionPrimitive.load(model_path)
    obs = list(model.observed_names)
    ia = model.channel_names.index("ankle_angle_deg")
    prior = model.predict_mean_trajectory("ankle_angle_deg", 1000)
    person = draw_subject(subject)
    out: dict = {}
    for speed in speeds:
        rec = simulate_walk(person, SpeedProfile.constant(speed), WALK_S, SAMPLE_RATE_HZ,
                            seed=11)
        keep = rec.time_s >= FROM_S
        truth = rec.data[keep, rec.index("ankle_angle_deg")]
        true_phase = rec.phase_pct[keep]
        reference = prior[(true_phase * 10.0).astype(int) % prior.size]
        # The walker's phase rate, from its unwrapped phase (central differences).
        unwrapped = np.unwrap(rec.phase_pct * (2 * np.pi / 100.0)) * (100.0 / (2 * np.pi))
        true_rate = np.gradient(unwrapped, rec.time_s)[keep]
        for sensors in SENSOR_SETS:
            x = rec.select(obs).copy()
            if sensors == "imu":
                x[:, [obs.index(c) for c in INSOLE if c in obs]] = np.nan
            est = model.start_estimator(sample_period_s=1.0 / SAMPLE_RATE_HZ,
                                        use_cadence_guard=cadence_guard)
            steps = [est.step(row) for row in x]
            resets = sum(1 for s in steps if s.status & Status.CADENCE_RESET)
            steps = [s for s, k in zip(steps, keep, strict=True) if k]
            status = np.array([s.status for s in steps])
            phase = np.array([s.phase_pct for s in steps])
            rate = np.array([s.phase_rate_pct_per_s for s in steps])
            ankle = np.array([s.mean[ia] for s in steps])
            out.setdefault(f"{speed:g}", {})[sensors] = {
                "phase_rmse_pct": _rmse(phase_difference(phase, true_phase)),
                "ankle_rmse_deg": _rmse(ankle - truth),
                "reference_rmse_deg": _rmse(reference - truth),
                "cadence_error_pct": _rmse(100.0 * (rate - true_rate) / true_rate),
                "far_share": float(np.mean(status & Status.PHASE_FAR > 0)),
                "extrapolated_share": float(np.mean(status & Status.PHASE_EXTRAPOLATED > 0)),
                "gated_share": float(np.mean(status & Status.GATED > 0)),
                "cadence_resets": resets,
            }
    return out


def train_like_the_demo(out: Path, speeds: tuple[float, ...]) -> Path:
    """Train the demo's PIP (its people, recording length and config) at ``speeds``.

    Returns the model file's path (``out/model.npz``); the recordings go to ``out/data``.
    """
    from cosim.demo import CONFIG_PATH, generate_training_data
    from pip_model.config import PIPConfig

    t0 = time.perf_counter()
    subjects, recs, _ = generate_training_data(out / "data", 22, speeds, 60.0, 0, False)
    people = {s.subject_id for s in subjects[:20]}
    pip = PeriodicInteractionPrimitive(PIPConfig.from_toml(CONFIG_PATH)).fit(
        [rec for sid, _, rec in recs if sid in people])
    path = pip.save(out / "model.npz")
    print(f"trained {path} at {', '.join(f'{v:g}' for v in speeds)} m/s "
          f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=Path("out/demo/model.npz"))
    ap.add_argument("--subjects", type=int, nargs="+", default=list(range(3000, 3012)),
                    help="walker subject seeds (default 3000-3011)")
    ap.add_argument("--speeds", type=float, nargs="+", default=list(SPEEDS_MPS),
                    help="constant walking speeds, m/s (default 0.3 ... 1.9)")
    ap.add_argument("--train-speeds", type=float, nargs="+", default=None, metavar="V",
                    help="train a model the demo's way at these speeds (m/s) and measure it")
    ap.add_argument("--train-out", type=Path, default=Path("out/speed_range_model"),
                    help="folder for that model and its recordings")
    ap.add_argument("--no-cadence-guard", action="store_true",
                    help="run the estimator without the cadence guard")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/speed_range.json"))
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error(f"--workers: expected >= 1, got {args.workers}")
    speeds = tuple(float(v) for v in args.speeds)
    for name, values in (("--speeds", speeds), ("--train-speeds", args.train_speeds or ())):
        bad = [v for v in values if not 0.2 <= v <= 2.5]
        if bad:
            ap.error(f"{name}: the walker walks 0.2-2.5 m/s, got {bad}")
    if args.train_speeds:
        args.model = train_like_the_demo(args.train_out, tuple(args.train_speeds))
    if not args.model.is_file():
        ap.error(f"--model: {args.model} not found (make demo writes out/demo/model.npz)")
    t0 = time.perf_counter()
    per_subject = {}
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {s: pool.submit(measure_subject, args.model, s, speeds,
                                  not args.no_cadence_guard) for s in args.subjects}
        for s, fut in futures.items():
            per_subject[str(s)] = fut.result()
            print(f"subject {s} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    summary: dict = {}
    print(f"{'speed':>5s} {'sensors':7s} {'phase %':>8s} {'ankle deg':>9s} {'ref deg':>8s} "
          f"{'cadence %':>9s} {'far':>5s} {'extrap':>6s} {'gated':>5s} {'resets':>6s}")
    for speed in speeds:
        for sensors in SENSOR_SETS:
            rows = [per_subject[str(s)][f"{speed:g}"][sensors] for s in args.subjects]
            row = {k: float(np.sqrt(np.mean([r[k] ** 2 for r in rows])))
                   for k in KEYS if k.endswith(("_pct", "_deg"))}
            row.update({k: float(np.mean([r[k] for r in rows])) for k in KEYS
                        if k.endswith("_share")})
            row["cadence_resets"] = int(sum(r["cadence_resets"] for r in rows))
            summary.setdefault(f"{speed:g}", {})[sensors] = row
            print(f"{speed:5.2f} {sensors:7s} {row['phase_rmse_pct']:8.2f} "
                  f"{row['ankle_rmse_deg']:9.2f} {row['reference_rmse_deg']:8.2f} "
                  f"{row['cadence_error_pct']:9.2f} {row['far_share']:5.2f} "
                  f"{row['extrapolated_share']:6.2f} {row['gated_share']:5.2f} "
                  f"{row['cadence_resets']:6d}")
    model = PeriodicInteractionPrimitive.load(args.model)
    result = {
        "benchmark": "speed_range",
        "model": str(args.model),
        "train_speeds_mps": args.train_speeds,
        "trained_phase_rate_pct_per_s": [float(v) for v in model.phase_rate_range_pct_per_s_],
        "subjects": args.subjects,
        "speeds_mps": list(speeds),
        "cadence_guard": not args.no_cadence_guard,
        "walk_s": WALK_S,
        "scored_from_s": FROM_S,
        "sample_rate_hz": SAMPLE_RATE_HZ,
        "summary": summary,
        "per_subject": per_subject,
        "elapsed_s": time.perf_counter() - t0,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out} ({result['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
