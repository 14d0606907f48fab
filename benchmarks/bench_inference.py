"""Inference benchmark: PIP online step vs the textbook dense update vs ProMP + DTW.

Measures, in one process and one run, for a model of the paper's size (8 observed + 6 latent
channels, 15 basis functions each):

- ``pip_step_us``: a full online step (phase lookup + tracker, forgetting, Kalman update,
  predictions at the current and lookahead phase);
- ``dense_step_us``: the same Kalman update done the textbook way (dense H, explicit inverse,
  dense Joseph form);
- ``promp_dtw_step_us``: the ProMP + open-end DTW baseline step (paper's form: covariance-form
  conditioning on every via point since heel strike), and ``promp_dtw_info_step_us`` with the
  exact information-form conditioning used by ``pipcosim evaluate``;
- ``phase_lookup_us`` vs ``dtw_phase_us``;
- ``train_s`` for fitting on 1,000 cycles.

Writes JSON (default ``out/bench/inference.json``). Timings, not assertions.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pip_model.baselines import ProMPDTWBaseline  # noqa: E402
from pip_model.config import PIPConfig  # noqa: E402
from pip_model.filtering import dense_kalman_update, observation_matrix  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from pip_model.synthetic import synthetic_config_dict, synthetic_recording  # noqa: E402


def _stats(samples_ns: np.ndarray) -> dict:
    us = np.asarray(samples_ns, dtype=float) / 1e3
    return {
        "mean": float(us.mean()),
        "p50": float(np.percentile(us, 50)),
        "p99": float(np.percentile(us, 99)),
        "n": int(us.size),
    }


def _time_calls(fn, args_list) -> np.ndarray:
    clock = time.perf_counter_ns
    out = np.empty(len(args_list), dtype=np.int64)
    for i, a in enumerate(args_list):
        t0 = clock()
        fn(*a)
        out[i] = clock() - t0
    return out


def run(out_path: Path, n_steps: int = 3000, n_basis: int = 15, seed: int = 0) -> dict:
    """Run every measurement and write the JSON; returns the dict."""
    cfg = PIPConfig.from_dict(synthetic_config_dict(6, 6, n_basis))
    # Training time on 1,000 cycles (about 34 strides per recording).
    train_recs = [synthetic_recording(seed + s, n_strides=34) for s in range(30)]
    t0 = time.perf_counter()
    model = PeriodicInteractionPrimitive(cfg).fit(train_recs)
    train_s = time.perf_counter() - t0
    test = synthetic_recording(seed + 1000, n_strides=40)
    x = test.select(model.observed_names)[:n_steps]
    ev = test.gait_event[:n_steps]

    est = model.start_estimator(sample_period_s=0.01, lookahead_s=0.02)
    for row in x[:300]:  # warm up
        est.step(row)
    est.reset()
    pip_ns = _time_calls(est.step, [(row,) for row in x])

    # Dense textbook update of the same size at the same phases.
    n_obs = len(model.observed_names)
    mean = model.weight_mean_.copy()
    cov = model.weight_cov_.copy()
    r = np.diag(model.noise_var_[:n_obs])
    phases = np.asarray(test.phase_pct[:n_steps])
    dense_args = []
    for i in range(min(n_steps, 1000)):
        psi = model.basis_.values(phases[i])
        dense_args.append((psi, x[i]))
    clock = time.perf_counter_ns
    dense_ns = np.empty(len(dense_args), dtype=np.int64)
    for i, (psi, y) in enumerate(dense_args):
        t0 = clock()
        h = observation_matrix(psi, np.arange(n_obs), model.n_channels)
        mean, cov = dense_kalman_update(mean, cov, h, y, r)
        dense_ns[i] = clock() - t0

    # Phase lookup vs open-end DTW phase (one cycle's worth of buffer lengths).
    lookup = model.lookup_
    ia, iv = (model.observed_names.index(c) for c in cfg.phase)
    lookup_ns = _time_calls(lookup.lookup, [(x[i, ia], x[i, iv]) for i in range(n_steps)])
    base = ProMPDTWBaseline(model)
    starts = np.flatnonzero(ev)
    bufs = []
    for s, e in zip(starts[:-1], starts[1:], strict=False):
        bufs.extend(x[s : s + k] for k in range(1, e - s + 1))
        if len(bufs) >= 600:
            break
    dtw_ns = _time_calls(base.dtw_phase, [(b,) for b in bufs])

    promp = {}
    for form in ("covariance", "information"):
        b = ProMPDTWBaseline(model, conditioning=form)
        n = 300 if form == "covariance" else 1000
        args = [(x[i], bool(ev[i])) for i in range(n)]
        promp[form] = _time_calls(b.step, args)

    pip_s, dense_s = _stats(pip_ns), _stats(dense_ns)
    promp_cov, promp_info = _stats(promp["covariance"]), _stats(promp["information"])
    look_s, dtw_s = _stats(lookup_ns), _stats(dtw_ns)
    result = {
        "benchmark": "inference",
        "model": {
            "n_observed": n_obs,
            "n_latent": len(model.latent_names),
            "n_basis": n_basis,
            "n_weights": int(model.weight_mean_.size),
        },
        "pip_step_us": pip_s,
        "dense_step_us": dense_s,
        "promp_dtw_step_us": promp_cov,
        "promp_dtw_info_step_us": promp_info,
        "phase_lookup_us": look_s,
        "dtw_phase_us": dtw_s,
        "speedup_vs_dense": dense_s["mean"] / pip_s["mean"],
        "speedup_vs_promp": promp_cov["mean"] / pip_s["mean"],
        "speedup_vs_promp_info": promp_info["mean"] / pip_s["mean"],
        "lookup_speedup_vs_dtw": dtw_s["mean"] / look_s["mean"],
        "train_s": train_s,
        "train_cycles": model.report_.n_cycles_used,
        "targets": {
            "speedup_vs_promp": 50,
            "lookup_speedup_vs_dtw": 100,
            "speedup_vs_dense": 8,
        },
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "notes": "dense_step_us times only the Kalman update; pip_step_us is a whole step.",
    }
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=2))
    return result


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench/inference.json"))
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args(argv)
    r = run(args.out, args.steps)
    for key in (
        "pip_step_us",
        "dense_step_us",
        "promp_dtw_step_us",
        "promp_dtw_info_step_us",
        "phase_lookup_us",
        "dtw_phase_us",
    ):
        print(
            f"{key:24s} mean {r[key]['mean']:9.1f}  p50 {r[key]['p50']:9.1f}  "
            f"p99 {r[key]['p99']:9.1f}"
        )
    for key in (
        "speedup_vs_dense",
        "speedup_vs_promp",
        "speedup_vs_promp_info",
        "lookup_speedup_vs_dtw",
        "train_s",
    ):
        print(f"{key:24s} {r[key]:.2f}")
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
