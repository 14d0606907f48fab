"""``pipcosim run``: co-simulate a system file, write results.csv and metrics.json."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "run"
HELP = "co-simulate the FMUs of a system file (results.csv + metrics.json)"
DESCRIPTION = """\
Co-simulate any FMI 2.0 or 3.0 FMUs (co-simulation or model exchange) described by a TOML system
file (see ARCHITECTURE.md) or by an SSP 1.0 archive (.ssp, or a folder holding
SystemStructure.ssd, as written by `pipcosim export-ssp` or another tool): integer step
counter, Gauss-Seidel order from the connections (or [simulation] algorithm = "jacobi"),
per-component communication steps. Co-simulation FMUs step themselves; model-exchange ones
(an FMU without co-simulation, or a component with interface = "model-exchange") are
integrated by CVode between communication points, with their events (relative_tolerance per
component, default 1e-6). A [groups.NAME] table (components = [...]) integrates several
model-exchange components as one system, their connections to each other passed inside the
integrator (strong coupling). input_interpolation = "linear" on a component gives its
continuous Real inputs a line over each step instead of a held value. Writes
OUT/results.csv (time_s + recorded signals) and OUT/metrics.json (doStep timing per
component, real-time factor, master overhead, configured metrics).

--real-time paces the steps to the wall clock (as a hardware-in-the-loop rig would run them)
and adds to metrics.json how many steps finished after their deadline, by how much, and the
longest run of late steps (every step's lateness: OUT/deadlines.csv); the results are the same
as unpaced.
"""


def _factor(text: str) -> float:
    from cosim.system import MAX_REAL_TIME_FACTOR

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value <= MAX_REAL_TIME_FACTOR:  # also refuses NaN
        raise argparse.ArgumentTypeError(
            f"expected a factor in (0, {MAX_REAL_TIME_FACTOR:g}], got {text!r}")
    return value


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pipcosim run``."""
    parser.add_argument("--system", required=True, type=Path, help="system file (TOML)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--stop-time", type=float, default=None, metavar="S",
                        help="override [simulation] stop_time_s")
    parser.add_argument("--step-size", type=float, default=None, metavar="S",
                        help="an SSP's base step (required when the SSP names none: it is "
                             "read from the osp:FixedStepAlgorithm annotation)")
    parser.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default=None,
                        help="override [simulation] algorithm")
    parser.add_argument("--real-time", nargs="?", const=1.0, default=None, type=_factor,
                        metavar="FACTOR",
                        help="pace the steps to the wall clock, FACTOR x real time (default "
                             "1; overrides [simulation] real_time_factor) and report missed "
                             "step deadlines")
    parser.add_argument("--plot", action="store_true",
                        help="also draw OUT/results.png: each tracking metric's signals, then "
                             "every recorded signal over time")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no table")


def format_summary(metrics: dict) -> str:
    """A short text table of a run's metrics.json content."""
    lines = [f"{'component':<16} {'m':>3} {'doStep p50 us':>14} {'p99 us':>10} {'max us':>10}"
             f"  FMU"]
    for name, c in metrics["components"].items():
        d = c["do_step"]
        kind = f"FMI {c.get('fmi_version', '2.0')} {c.get('interface', 'co-simulation')}"
        me = c.get("model_exchange")
        if c.get("group"):
            kind += f", group {c['group']!r}"
        if me:  # what integrating it took
            events = sum(me[k] for k in ("state_events", "time_events", "step_events",
                                         "input_events"))
            whose = (f"{' + '.join(me['components'])}: " if me.get("components") else "")
            kind += (f" ({whose}CVode, tolerance {me['relative_tolerance']:g}, {events} "
                     f"events, {me['rhs_evaluations']} RHS evaluations)")
        elif c.get("group"):
            kind += " (stepped with the group's first component)"
        lines.append(f"{name:<16} {c['step_multiple']:>3} {d['p50_us']:>14.1f} "
                     f"{d['p99_us']:>10.1f} {d['max_us']:>10.1f}  {kind}")
    rtf = metrics.get("real_time_factor")
    ovh = metrics.get("master_overhead")
    lines.append(f"simulated {metrics['stop_time_s']:g} s in {metrics['wall_time_s']:.3f} s: "
                 f"real-time factor {rtf:.1f}" if rtf else "real-time factor n/a")
    ended = metrics.get("terminated")
    if ended:
        lines.append(f"ended by component {ended['component']!r} at t={ended['time_s']:g} s "
                     f"(it asked to terminate), before the stop time "
                     f"{ended['planned_stop_time_s']:g} s")
    if ovh:
        lines.append(f"master overhead (loop wall / FMU call time): {ovh:.2f}")
    rt = metrics.get("real_time")
    if rt:
        from cosim.pacing import describe

        lines.append(f"paced at {rt['target_factor']:g}x real time: {describe(rt)}")
        if rt["worst_late_runs"]:
            lines.append("worst late runs (start s: steps, max lateness ms): " + ", ".join(
                f"{r['start_s']:g}: {r['steps']}, {r['max_lateness_us'] / 1e3:.1f}"
                for r in rt["worst_late_runs"]))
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
    import tempfile

    from cosim.errors import CosimValueError
    from cosim.master import run_system
    from cosim.outpaths import check_output_dir
    from cosim.ssp import is_ssp, load_ssp

    check_output_dir(args.out)
    with tempfile.TemporaryDirectory(prefix="pipcosim_ssp_") as tmp:
        system = args.system
        if is_ssp(system):
            system = load_ssp(system, tmp, step_size_s=args.step_size,
                              stop_time_s=args.stop_time)
        elif args.step_size is not None:
            raise CosimValueError("--step-size: only for an SSP (a system file gives "
                                  "[simulation] step_size_s)")
        result = run_system(system, out_dir=args.out, stop_time_s=args.stop_time,
                            progress=not args.quiet, algorithm=args.algorithm,
                            real_time_factor=args.real_time)
    written = [args.out / "results.csv", args.out / "metrics.json"]
    if args.plot:
        from cosim.results_plot import plot_run

        written.append(plot_run(result, args.out / "results.png"))
    if not args.quiet:
        print(format_summary(result.metrics))
        print(f"wrote {', '.join(str(p) for p in written[:-1])} and {written[-1]}")
    return 0
