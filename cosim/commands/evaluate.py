"""``pipcosim evaluate``: stream recordings through the online estimator and score it."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

NAME = "evaluate"
HELP = "stream recordings sample by sample through the PIP (and baseline) -> MAE, phase, timing"
DESCRIPTION = """\
Every recording is streamed sample by sample through a fresh online estimator (only the
observed channels are given to it). Per method (pip, and promp with --baseline promp) the JSON
gets: mae per channel (current-phase estimate vs the recorded value), mean_sd per channel,
phase_rmse_pct where the recording has a phase_pct column, and step_us (mean, p50, p99).

example:
  pipcosim evaluate --model model.npz --recordings data/subject[34]_*.csv --json eval.json \\
      --baseline promp
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``evaluate``."""
    parser.add_argument("--model", required=True, type=Path, help="model file (.npz)")
    parser.add_argument("--recordings", required=True, nargs="+", type=Path)
    parser.add_argument("--json", required=True, type=Path, help="results file to write")
    parser.add_argument(
        "--baseline", choices=["promp"], default=None, help="also run the ProMP + DTW baseline"
    )
    parser.add_argument(
        "--warmup-s", type=float, default=3.0, help="leading seconds left out of the errors"
    )
    parser.add_argument(
        "--baseline-seconds",
        type=float,
        default=None,
        help="run the (slow) baseline on only the first S seconds of each recording",
    )


def check_times(args: argparse.Namespace) -> None:
    """Refuse a warm-up or baseline length that is not a finite number in range (ValueError):
    ``--warmup-s >= 0``; ``--baseline-seconds`` longer than the warm-up (else the baseline
    has no scored sample)."""
    w = args.warmup_s
    if not (math.isfinite(w) and w >= 0):
        raise ValueError(f"--warmup-s: expected a finite number of seconds >= 0, got {w!r}")
    b = args.baseline_seconds
    if b is not None and not (math.isfinite(b) and b > w):
        raise ValueError(f"--baseline-seconds: expected a finite number of seconds longer than "
                         f"the warm-up (--warmup-s {w:g}), got {b!r}")


def check_durations(recordings, paths, warmup_s: float, rate_hz: float,
                    baseline_s: float | None = None) -> None:
    """Refuse a warm-up that leaves no sample of a recording (or of its baseline part) to
    score (ValueError).

    The warm-up is counted in samples at the first recording's rate, as
    :func:`pip_model.evaluation.score` does.
    """
    skip = int(round(warmup_s * rate_hz))
    for rec, path in zip(recordings, paths, strict=True):
        n = len(rec.time_s)
        if skip >= n:
            raise ValueError(f"--warmup-s {warmup_s:g}: not shorter than {path} "
                             f"({n} samples, {n / rate_hz:g} s at {rate_hz:g} Hz): nothing "
                             "would be scored")
        if baseline_s is not None and int(baseline_s * rec.sample_rate_hz) <= skip:
            raise ValueError(f"--baseline-seconds {baseline_s:g}: leaves no sample of {path} "
                             f"after the warm-up (--warmup-s {warmup_s:g})")


def run(args: argparse.Namespace) -> int:
    """Evaluate and write JSON."""
    from tqdm import tqdm

    from cosim.outpaths import check_output_file
    from pip_model.evaluation import score, stream_recording
    from pip_model.io import Recording, read_recording
    from pip_model.primitive import PeriodicInteractionPrimitive

    check_times(args)
    check_output_file(args.json, "--json")
    model = PeriodicInteractionPrimitive.load(args.model)
    recordings = [read_recording(p) for p in args.recordings]
    rate = recordings[0].sample_rate_hz
    check_durations(recordings, args.recordings, args.warmup_s, rate,
                    args.baseline_seconds if args.baseline else None)
    methods = ["pip"] + ([args.baseline] if args.baseline else [])
    out: dict = {"model": str(args.model), "recordings": [str(p) for p in args.recordings]}
    for method in methods:
        results = []
        for rec in tqdm(recordings, desc=method, unit="rec"):
            if method != "pip" and args.baseline_seconds:
                n = int(args.baseline_seconds * rec.sample_rate_hz)
                rec = Recording(
                    rec.time_s[:n],
                    rec.data[:n],
                    rec.channel_names,
                    None if rec.gait_event is None else rec.gait_event[:n],
                    None if rec.phase_pct is None else rec.phase_pct[:n],
                    rec.source,
                )
            results.append(stream_recording(model, rec, method))
        out[method] = score(results, model.channel_names, args.warmup_s, rate)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2))
    for method in methods:
        s = out[method]
        print(
            f"[{method}] phase RMSE {s.get('phase_rmse_pct', float('nan')):.2f} %, "
            f"step p50 {s['step_us']['p50']:.1f} us, p99 {s['step_us']['p99']:.1f} us"
        )
        for ch, v in s["mae"].items():
            print(f"  {ch:28s} MAE {v:10.4g}")
        shares = {k: v for k, v in s.get("status_share", {}).items() if v > 0.0}
        if shares:
            print("  status bits (share of samples): "
                  + ", ".join(f"{k} {100.0 * v:.1f} %" for k, v in shares.items()))
    print(f"results written to {args.json}")
    return 0
