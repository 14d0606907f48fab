"""``pipcosim plant``: analyse the ankle actuator and write its report (JSON + PNGs)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

NAME = "plant"
HELP = "ankle actuator analysis: bandwidth, margins, step, walking tracking vs CAN latency"
DESCRIPTION = """\
Analyse the powered ankle actuator (motor, gearbox, series spring, drive controller, CAN link).
Writes DIR/actuator_report.json (bandwidth_hz, gain_margin_db, phase_margin_deg, step overshoot
and rise time, sinusoid tracking, walking tracking RMSE vs CAN latency) and DIR/actuator_bode.png,
DIR/actuator_step.png.

  pipcosim plant --report out/plant
  pipcosim plant --report out/plant --latency-ms 0 1 2 5 10 --stiffness 400
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pipcosim plant``."""
    parser.add_argument("--report", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--latency-ms", type=float, nargs="+", default=list(range(11)),
                        help="CAN latencies of the walking sweep (ms; default 0..10)")
    parser.add_argument("--stiffness", type=float, default=None,
                        help="series spring stiffness (N.m/rad; default from the parameters)")
    parser.add_argument("--walk-duration", type=float, default=6.0,
                        help="walking simulation per latency (s; first 1 s excluded)")


#: the walking sweep leaves out its first second (plant_models.actuator_report.walking_tracking)
WALK_WARMUP_S = 1.0


def _check_numbers(args: argparse.Namespace) -> None:
    """Refuse latencies, stiffness and walk duration the analysis cannot use (ValueError)."""
    for lat in args.latency_ms:
        if not (math.isfinite(lat) and lat >= 0):
            raise ValueError(f"--latency-ms: expected finite latencies >= 0 ms, got {lat!r}")
    k = args.stiffness
    if k is not None and not (math.isfinite(k) and k > 0):
        raise ValueError(f"--stiffness: expected a finite stiffness > 0 N.m/rad, got {k!r}")
    w = args.walk_duration
    if not (math.isfinite(w) and w > WALK_WARMUP_S):
        raise ValueError(f"--walk-duration: expected a finite duration > {WALK_WARMUP_S:g} s "
                         f"(the first {WALK_WARMUP_S:g} s are left out), got {w!r}")


def run(args: argparse.Namespace) -> int:
    """Build the report; prints the headline figures as JSON."""
    from cosim.outpaths import check_output_dir
    from plant_models.actuator_params import ActuatorParameters
    from plant_models.actuator_report import build_report

    check_output_dir(args.report, "--report")
    _check_numbers(args)

    params = ActuatorParameters() if args.stiffness is None else ActuatorParameters(
        spring_stiffness_Nm_per_rad=args.stiffness)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        rep = build_report(args.report, params, latencies_ms=tuple(args.latency_ms),
                           walk_duration_s=args.walk_duration,
                           progress=lambda msg: print(msg, file=sys.stderr))
    keys = ("bandwidth_hz", "gain_margin_db", "phase_margin_deg", "step_overshoot_pct",
            "step_rise_time_s", "walking_rmse_deg_at_1ms")
    print(json.dumps({k: rep.get(k) for k in keys}, indent=2))
    return 0
