"""Is the PIP's uncertainty honest? Coverage of its predicted SDs on unseen walkers.

A trained model file (default: the demo's, ``out/demo/model.npz``) streams unseen subjects'
walks (seeds 2000-2011, 60 s ramp 0.6 -> 1.3 m/s, the demo's walk) at 100 Hz through the
online estimator. For every latent channel, and for the command channel predicted
``--lookahead-s`` ahead (the PipController's lookahead plus its command smoothing, the
prediction whose SD drives its fallback), it compares the error ``truth - mean`` with the
predicted SD ``sd``:

- ``coverage``: the share of samples with ``|error| <= k sd`` for k = 1, 2, 3 (a calibrated
  Gaussian gives 68.3 / 95.4 / 99.7 %);
- ``z_rms``: the RMS of ``error / sd`` (1 when the SD is right on average, above 1 when it is
  too small, below when too large), and the RMSE next to the RMS SD;
- the same from the first sample to 3 s (the cold start, the prior's SD), per tenth of the
  cycle (ankle: RMSE against RMS SD) and per subject (ankle coverage at 2 SD).

Writes the JSON and a plot beside it (``.png``): observed against nominal coverage for each
channel, and the ankle's RMSE against its RMS SD over the cycle.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_uncertainty.py \\
        --model out/demo/model.npz --out out/bench/uncertainty.json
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
from scipy.stats import norm  # noqa: E402

from pip_model.evaluation import stream_recording  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subject  # noqa: E402

SAMPLE_RATE_HZ = 100.0
SUBJECTS = tuple(range(2000, 2012))
SCORE_FROM_S = 3.0
LEVELS_SD = (1.0, 2.0, 3.0)
NOMINAL_LEVELS = np.linspace(0.05, 0.99, 48)
"""Nominal central coverages of the reliability curve."""
PHASE_BINS = 10


def _scores(err: np.ndarray, sd: np.ndarray) -> dict:
    """Coverage, z RMS, RMSE and RMS SD of errors (n,) against predicted SDs (n,)."""
    ok = np.isfinite(err) & np.isfinite(sd) & (sd > 0)
    e, s = err[ok], sd[ok]
    z = np.abs(e) / s
    return {
        "n": int(ok.sum()),
        "rmse": float(np.sqrt(np.mean(e**2))),
        "mae": float(np.mean(np.abs(e))),
        "rms_sd": float(np.sqrt(np.mean(s**2))),
        "z_rms": float(np.sqrt(np.mean(z**2))),
        "coverage": {f"{k:g}sd": float(np.mean(z <= k)) for k in LEVELS_SD},
        "reliability": [float(np.mean(z <= norm.ppf(0.5 + p / 2))) for p in NOMINAL_LEVELS],
    }


def _plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax0.plot([0, 1], [0, 1], color="k", lw=0.8, ls="--", label="calibrated")
    for name, cell in results["scored"].items():
        ax0.plot(NOMINAL_LEVELS, cell["reliability"], lw=1.2, label=name)
    ax0.set_xlabel("nominal coverage of the predicted Gaussian")
    ax0.set_ylabel("observed share of samples inside")
    ax0.set_title(f"unseen subjects, from {SCORE_FROM_S:g} s")
    ax0.legend(fontsize=7)
    bins = results["ankle_by_phase"]
    centres = [(b["phase_pct"][0] + b["phase_pct"][1]) / 2 for b in bins]
    ax1.plot(centres, [b["rmse"] for b in bins], "o-", label="RMSE")
    ax1.plot(centres, [b["rms_sd"] for b in bins], "s-", label="RMS predicted SD")
    ax1.set_xlabel("gait phase (%)")
    ax1.set_ylabel("ankle angle (deg)")
    ax1.set_title("ankle: error and predicted SD over the cycle")
    ax1.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=Path("out/demo/model.npz"))
    ap.add_argument("--subjects", type=int, nargs="+", default=list(SUBJECTS))
    ap.add_argument("--duration", type=float, default=60.0,
                    help="seconds of each walk (the speed ramps 0.6 -> 1.3 m/s over them)")
    ap.add_argument("--lookahead-s", type=float, default=0.04,
                    help="lookahead of the command's prediction (s; the PipController's "
                         "default lookahead 0.02 s plus its command smoothing 0.02 s)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/uncertainty.json"))
    args = ap.parse_args(argv)
    if not args.duration > SCORE_FROM_S + 1.0:
        ap.error(f"--duration: expected more than {SCORE_FROM_S + 1.0:g} s")
    shift = round(args.lookahead_s * SAMPLE_RATE_HZ)
    if not (0 <= shift and abs(shift / SAMPLE_RATE_HZ - args.lookahead_s) < 1e-9):
        ap.error(f"--lookahead-s: expected a multiple of {1 / SAMPLE_RATE_HZ:g} s >= 0")
    model = PeriodicInteractionPrimitive.load(args.model)
    obs = list(model.observed_names)
    latent = [c for c in model.channel_names if c not in obs]
    control = model.control_names[0]
    latent_idx = [model.channel_names.index(c) for c in latent]
    control_idx = model.channel_names.index(control)

    t0 = time.perf_counter()
    k0 = round(SCORE_FROM_S * SAMPLE_RATE_HZ)
    err = {c: [] for c in latent}
    sd = {c: [] for c in latent}
    cold_err = {c: [] for c in latent}
    cold_sd = {c: [] for c in latent}
    ahead_name = f"{control} {args.lookahead_s:g} s ahead"
    err[ahead_name], sd[ahead_name] = [], []
    ankle_phase, per_subject = [], {}
    for sid in args.subjects:
        profile = SpeedProfile.ramp(0.6, 1.3, 0.0, args.duration)
        rec = simulate_walk(draw_subject(sid), profile, args.duration, SAMPLE_RATE_HZ,
                            seed=sid)
        truth = rec.select(latent)
        streamed = stream_recording(model, rec, estimator_options={"lookahead_s":
                                                                   args.lookahead_s})
        mean, s = streamed.mean[:, latent_idx], streamed.sd[:, latent_idx]
        ahead = streamed.lookahead_mean[:, control_idx]
        ahead_sd = streamed.lookahead_sd[:, control_idx]
        for j, c in enumerate(latent):
            err[c].append(truth[k0:, j] - mean[k0:, j])
            sd[c].append(s[k0:, j])
            cold_err[c].append(truth[:k0, j] - mean[:k0, j])
            cold_sd[c].append(s[:k0, j])
        ctrl = truth[:, latent.index(control)]
        n = len(ctrl) - shift
        err[ahead_name].append(ctrl[k0 + shift:] - ahead[k0:n])
        sd[ahead_name].append(ahead_sd[k0:n])
        ankle_phase.append(rec.phase_pct[k0:])
        cell = _scores(err[control][-1], sd[control][-1])
        per_subject[str(sid)] = {"rmse": cell["rmse"], "rms_sd": cell["rms_sd"],
                                 "coverage_2sd": cell["coverage"]["2sd"]}
        print(f"subject {sid}: ankle RMSE {cell['rmse']:.2f} deg, RMS SD "
              f"{cell['rms_sd']:.2f} deg, inside 2 SD {100 * cell['coverage']['2sd']:.1f} % "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)

    scored = {c: _scores(np.concatenate(err[c]), np.concatenate(sd[c])) for c in err}
    cold = {c: _scores(np.concatenate(cold_err[c]), np.concatenate(cold_sd[c]))
            for c in cold_err}
    phase = np.concatenate(ankle_phase)
    e_ankle, s_ankle = np.concatenate(err[control]), np.concatenate(sd[control])
    by_phase = []
    for b in range(PHASE_BINS):
        lo, hi = 100.0 * b / PHASE_BINS, 100.0 * (b + 1) / PHASE_BINS
        sel = (phase >= lo) & (phase < hi)
        cell = _scores(e_ankle[sel], s_ankle[sel])
        by_phase.append({"phase_pct": [lo, hi], "rmse": cell["rmse"],
                         "rms_sd": cell["rms_sd"], "coverage_2sd": cell["coverage"]["2sd"]})
    results = {
        "question": "do the PIP's predicted SDs cover its errors as a Gaussian would?",
        "model": str(args.model), "subjects": list(args.subjects),
        "walk": f"ramp 0.6 -> 1.3 m/s over {args.duration:g} s, {SAMPLE_RATE_HZ:g} Hz",
        "scored_from_s": SCORE_FROM_S, "lookahead_s": args.lookahead_s,
        "nominal_coverage": {f"{k:g}sd": float(2 * norm.cdf(k) - 1) for k in LEVELS_SD},
        "nominal_levels": NOMINAL_LEVELS.tolist(),
        "scored": scored, "cold_start": cold, "ankle_by_phase": by_phase,
        "ankle_per_subject": per_subject, "wall_time_s": time.perf_counter() - t0,
        "platform": {"python": platform.python_version(), "numpy": np.__version__},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    _plot(results, args.out.with_suffix(".png"))
    print(f"\n{'channel':<34} {'RMSE':>8} {'MAE':>8} {'RMS SD':>8} {'z RMS':>6} "
          f"{'1 SD':>6} {'2 SD':>6} {'3 SD':>6}   (nominal 68.3 / 95.4 / 99.7 %)")
    for part, cells in (("", scored), (" (first 3 s)", cold)):
        for c, cell in cells.items():
            cov = cell["coverage"]
            print(f"{c + part:<34} {cell['rmse']:8.3g} {cell['mae']:8.3g} {cell['rms_sd']:8.3g} "
                  f"{cell['z_rms']:6.2f} {100 * cov['1sd']:6.1f} {100 * cov['2sd']:6.1f} "
                  f"{100 * cov['3sd']:6.1f}")
    print(f"\nwrote {args.out} and {args.out.with_suffix('.png')} "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
