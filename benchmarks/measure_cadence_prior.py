"""The prior mean that follows the cadence against the pooled prior, offline on unseen walkers.

Trains ``configs/pip.toml`` (``[model] cadence_prior = true``) as the demo does (subjects 0-19
of ``draw_subjects(22, 0)``, 0.5-1.3 m/s, 60 s each at 100 Hz) and streams unseen subjects
(``draw_subject(1000 + i)``, the demo's unseen subject first) through the online estimator
of that model and of the same recordings' model without the cadence prior (``cadence_prior =
false``: the pooled mean and covariance). Each subject walks the demo's ramp (0.6 ->
1.3 m/s over 60 s) and 60 s at each of ``--speeds``. Scored: the current-phase ankle estimate
against the natural ankle, from 5 s on; RMSE per walk, per condition, per 10 % of the cycle and
over everything.

Usage::

    python benchmarks/measure_cadence_prior.py --out out/bench/cadence_prior.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "pip.toml"
TRAIN_SPEEDS_MPS = (0.5, 0.7, 0.9, 1.1, 1.3)
SCORE_FROM_S = 5.0
METHODS = ("pooled_prior", "cadence_prior")


def _train(n_train: int, duration_s: float) -> dict:
    """The config's model and the pooled one, from the same recordings, by method name."""
    import dataclasses

    from pip_model.config import PIPConfig
    from pip_model.primitive import PeriodicInteractionPrimitive
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subjects

    subjects = draw_subjects(n_train + 2, 0)[:n_train]
    jobs = [(s, v) for s in subjects for v in TRAIN_SPEEDS_MPS]
    recs = [simulate_walk(s, SpeedProfile.constant(v), duration_s, 100.0, seed=k)
            for k, (s, v) in enumerate(jobs)]
    cfg = PIPConfig.from_toml(CONFIG)
    pooled = dataclasses.replace(cfg, cadence_prior=False, cadence_covariance="pooled")
    return {"pooled_prior": PeriodicInteractionPrimitive(pooled).fit(recs),
            "cadence_prior": PeriodicInteractionPrimitive(cfg).fit(recs)}


def _subject(args) -> dict:
    """Every walk of one unseen subject, both methods: errors per sample and phase."""
    model_paths, i, speeds, duration_s = args
    from pip_model.evaluation import stream_recording
    from pip_model.primitive import PeriodicInteractionPrimitive
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subject

    models = {m: PeriodicInteractionPrimitive.load(p) for m, p in model_paths.items()}
    ia = models["cadence_prior"].channel_names.index("ankle_angle_deg")
    subj = draw_subject(1000 + i)
    walks = [("ramp 0.6-1.3 m/s", SpeedProfile.ramp(0.6, 1.3, 0.0, duration_s))]
    walks += [(f"{v:g} m/s", SpeedProfile.constant(v)) for v in speeds]
    out = {"subject_seed": 1000 + i, "walks": []}
    for j, (name, profile) in enumerate(walks):
        rec = simulate_walk(subj, profile, duration_s, 100.0, seed=777 + 10 * i + j)
        keep = rec.time_s >= SCORE_FROM_S
        truth = rec.channel("ankle_angle_deg")[keep]
        walk = {"condition": name, "true_phase_pct": rec.phase_pct[keep].tolist()}
        for method in METHODS:
            streamed = stream_recording(models[method], rec)
            walk[method] = (streamed.mean[keep, ia] - truth).tolist()
        out["walks"].append(walk)
    return out


def _rmse(e) -> float:
    e = np.asarray(e)
    return float(np.sqrt(np.mean(e * e)))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "cadence_prior.json")
    ap.add_argument("--subjects", type=int, default=12, help="unseen subjects (default 12)")
    ap.add_argument("--train-subjects", type=int, default=20)
    ap.add_argument("--train-duration-s", type=float, default=60.0)
    ap.add_argument("--duration-s", type=float, default=60.0, help="per unseen walk")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.5, 0.9, 1.3],
                    help="constant speeds walked besides the ramp (m/s)")
    ap.add_argument("--workers", type=int, default=2, help="processes (1: in this one)")
    args = ap.parse_args(argv)
    if (args.subjects < 1 or args.train_subjects < 2 or args.duration_s <= SCORE_FROM_S
            or args.workers < 1):
        ap.error("need >= 1 unseen subject, >= 2 training subjects, >= 1 worker and walks "
                 f"longer than {SCORE_FROM_S:g} s")
    t0 = time.perf_counter()
    models = _train(args.train_subjects, args.train_duration_s)
    report = models["cadence_prior"].report_
    print(f"[{time.perf_counter() - t0:6.1f} s] trained on {args.train_subjects} subjects; "
          f"cross-shrinkage {report.control_cross_shrinkage}; covariance blend "
          f"{report.cadence_covariance_blend}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    model_paths = {}
    for method, model in models.items():
        model_paths[method] = args.out.with_suffix(f".{method}.model.npz")
        model.save(model_paths[method])
    jobs = [(model_paths, i, args.speeds, args.duration_s) for i in range(args.subjects)]
    results = []
    pool = ProcessPoolExecutor(max_workers=args.workers) if args.workers > 1 else None
    try:
        for res in (pool.map(_subject, jobs) if pool else map(_subject, jobs)):
            results.append(res)
            row = "  ".join(f"{w['condition']} {_rmse(w['pooled_prior']):.2f} -> "
                            f"{_rmse(w['cadence_prior']):.2f}" for w in res["walks"])
            print(f"[{time.perf_counter() - t0:6.1f} s] subject {res['subject_seed']}: {row}",
                  flush=True)
    finally:
        if pool is not None:
            pool.shutdown()
    conditions = [w["condition"] for w in results[0]["walks"]]
    summary = {"conditions": {}, "per_subject": {}, "by_phase_bin_10pct": {}}
    for method in METHODS:
        all_e = np.concatenate([w[method] for r in results for w in r["walks"]])
        all_p = np.concatenate([w["true_phase_pct"] for r in results for w in r["walks"]])
        summary[method] = _rmse(all_e)
        bins = np.minimum((all_p // 10).astype(int), 9)
        summary["by_phase_bin_10pct"][method] = [_rmse(all_e[bins == b]) for b in range(10)]
    for c in conditions:
        summary["conditions"][c] = {
            m: _rmse(np.concatenate([w[m] for r in results for w in r["walks"]
                                     if w["condition"] == c])) for m in METHODS}
    for r in results:
        summary["per_subject"][str(r["subject_seed"])] = {
            w["condition"]: {m: _rmse(w[m]) for m in METHODS} for w in r["walks"]}
    walk_pairs = [(w["pooled_prior"], w["cadence_prior"]) for r in results for w in r["walks"]]
    summary["walks_better_with_cadence_prior"] = sum(
        _rmse(b) < _rmse(a) for a, b in walk_pairs)
    summary["walks"] = len(walk_pairs)
    print("ankle RMSE (deg)        pooled  cadence")
    for c in conditions:
        v = summary["conditions"][c]
        print(f"  {c:20s}  {v['pooled_prior']:6.2f}  {v['cadence_prior']:6.2f}")
    print(f"  {'all':20s}  {summary['pooled_prior']:6.2f}  {summary['cadence_prior']:6.2f}")
    print("  by 10 % of the cycle, pooled:  "
          + " ".join(f"{v:.1f}" for v in summary["by_phase_bin_10pct"]["pooled_prior"]))
    print("  by 10 % of the cycle, cadence: "
          + " ".join(f"{v:.1f}" for v in summary["by_phase_bin_10pct"]["cadence_prior"]))
    print(f"  better with the cadence prior in {summary['walks_better_with_cadence_prior']} of "
          f"{summary['walks']} walks")
    doc = {
        "question": "ankle estimate of unseen walkers: prior following the cadence vs pooled",
        "units": "deg RMSE",
        "protocol": {"config": str(CONFIG.relative_to(ROOT)), "train_subjects":
                     args.train_subjects, "train_speeds_mps": list(TRAIN_SPEEDS_MPS),
                     "train_duration_s": args.train_duration_s, "unseen_subjects":
                     [1000 + i for i in range(args.subjects)], "walk_duration_s":
                     args.duration_s, "score_from_s": SCORE_FROM_S, "sample_rate_hz": 100.0},
        "training": {"control_cross_shrinkage": report.control_cross_shrinkage,
                     "cadence_covariance_blend": report.cadence_covariance_blend,
                     "log_stride_duration":
                         models["cadence_prior"].cadence_prior_.as_array().tolist()},
        "results": summary,
        "elapsed_s": time.perf_counter() - t0,
        "platform": {"python": platform.python_version(), "machine": platform.machine()},
    }
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"written to {args.out}")
    return doc


if __name__ == "__main__":
    main()
