"""``pipcosim run``: co-simulate a system file, write results.csv and metrics.json."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "run"
HELP = "co-simulate the FMUs of a system file (results.csv + metrics.json)"
DESCRIPTION = """\
Co-simulate any FMI 2.0 co-simulation FMUs described by a TOML system file (see
ARCHITECTURE.md): integer step counter, Gauss-Seidel order from the connections (or
[simulation] algorithm = "jacobi"), per-component communication steps. Writes
OUT/results.csv (time_s + recorded signals) and OUT/metrics.json (doStep timing per
component, real-time factor, master overhead, configured metrics).
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pipcosim run``."""
    parser.add_argument("--system", required=True, type=Path, help="system file (TOML)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--stop-time", type=float, default=None, metavar="S",
                        help="override [simulation] stop_time_s")
    parser.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default=None,
                        help="override [simulation] algorithm")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no table")


def format_summary(metrics: dict) -> str:
    """A short text table of a run's metrics.json content."""
    lines = [f"{'component':<16} {'m':>3} {'doStep p50 us':>14} {'p99 us':>10} {'max us':>10}"]
    for name, c in metrics["components"].items():
        d = c["do_step"]
        lines.append(f"{name:<16} {c['step_multiple']:>3} {d['p50_us']:>14.1f} "
                     f"{d['p99_us']:>10.1f} {d['max_us']:>10.1f}")
    rtf = metrics.get("real_time_factor")
    ovh = metrics.get("master_overhead")
    lines.append(f"simulated {metrics['stop_time_s']:g} s in {metrics['wall_time_s']:.3f} s: "
                 f"real-time factor {rtf:.1f}" if rtf else "real-time factor n/a")
    if ovh:
        lines.append(f"master overhead (loop wall / FMU call time): {ovh:.2f}")
    for note in metrics.get("notes", []):
        lines.append(f"note: {note}")
    for name, m in metrics.get("metrics", {}).items():
        if m["kind"] == "tracking":
            lines.append(f"{name}: RMSE {m['rmse']:.4g}  MAE {m['mae']:.4g}  max {m['max']:.4g}"
                         f"  ({m['actual']} vs {m['reference']})")
        else:
            lat = m["latency_s"]
            lines.append(f"{name}: latency {lat if lat is None else f'{lat * 1e3:.3f} ms'}"
                         f"  ({m['input']} -> {m['output']})")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the system; returns 0 on success (errors propagate to the dispatcher)."""
    from cosim.master import run_system

    result = run_system(args.system, out_dir=args.out, stop_time_s=args.stop_time,
                        progress=not args.quiet, algorithm=args.algorithm)
    if not args.quiet:
        print(format_summary(result.metrics))
        print(f"wrote {args.out / 'results.csv'} and {args.out / 'metrics.json'}")
    return 0
