"""``pipcosim experiment paper``: the paper's protocol on the synthetic human."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "experiment"
HELP = "reproduce the paper's protocol (tables I/II, phase, degradation, figures)"
DESCRIPTION = """\
Reproduce the paper's protocol on the synthetic human: 5 subjects (draw_subjects(5, seed)),
subjects 0-2 train at 5 speeds with the last 10 strides of each recording held out, subjects
3-4 are unseen test subjects. Writes DIR/results.json, DIR/tables.md and PNG figures
(phase manifold, prediction bands, phase over time, degradation curve).

The ProMP + DTW baseline (~1 ms per step) is evaluated on the first 30 s of each test
recording only (said in tables.md and results.json).

examples:
  pipcosim experiment paper --out out/paper               default: 2 min per recording
  pipcosim experiment paper --out /tmp/q --quick          30 s recordings, 2 speeds (tests)
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pipcosim experiment``."""
    parser.add_argument("experiment", choices=["paper"], help="which experiment (paper)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="population / recording seed (0)")
    parser.add_argument("--quick", action="store_true",
                        help="30 s recordings at 0.7 and 1.1 m/s (smoke test)")
    parser.add_argument("--duration-s", type=float, default=None,
                        help="seconds per recording (120; 30 with --quick)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Run the experiment; prints a JSON summary; returns 0."""
    from cosim.experiment import run_paper_experiment
    from cosim.outpaths import check_output_dir

    check_output_dir(args.out)
    res = run_paper_experiment(args.out, seed=args.seed, quick=args.quick,
                               progress=not args.quiet, duration_s=args.duration_s)
    ia = "ankle_angle_deg"
    summary = {
        "out": str(args.out),
        "results": str(Path(args.out) / "results.json"),
        "tables": str(Path(args.out) / "tables.md"),
        "ankle_mae_deg": {m: v.get(ia) for m, v in res["table2"].items()},
        "phase_rmse_pct": {m: v["rmse_pct"] for m, v in res["phase"].items()},
        "total_s": round(res["timing"]["total_s"], 1),
    }
    print(json.dumps(summary, indent=2))
    return 0
