"""``pipcosim demo``: the whole pipeline, data -> training -> FMUs -> PIP vs baseline."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "demo"
HELP = "generate data, train PIP, build FMUs, co-simulate PIP vs baseline; report + plots"
DESCRIPTION = """\
The main job, end to end (a few minutes on 2 cores):

  1. data: --subjects synthetic subjects x 0.5 0.7 0.9 1.1 1.3 m/s (--train-duration-s
     each) -> DIR/data
  2. train: PIP (configs/pip.toml) on --train-subjects of them -> DIR/model.npz
  3. build: the four FMUs -> DIR/fmus
  4. co-simulate an unseen subject walking --walk-duration-s with the speed ramping
     0.6 -> 1.3 m/s, with the PIP and with the baseline controller, 1 ms CAN latency
     (system files DIR/systems/, results DIR/runs/<controller>/)
  5. DIR/report.md, DIR/summary.json, DIR/ankle_tracking.png, DIR/phase.png, DIR/commands.png

Prints a table of tracking error (RMSE/MAE/max of the prosthesis vs the natural ankle angle)
and timing (real-time factor, controller doStep p50/p99).

examples:
  pipcosim demo --out out/demo
  pipcosim demo --out /tmp/demo --train-duration-s 30 --walk-duration-s 20
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pipcosim demo``."""
    parser.add_argument("--out", type=Path, default=Path("out/demo"),
                        help="output directory (out/demo)")
    parser.add_argument("--seed", type=int, default=0,
                        help="population seed; the unseen walker is subject_seed 1000+SEED (0)")
    parser.add_argument("--train-duration-s", "--duration-s", dest="train_duration_s",
                        type=float, default=60.0, help="seconds per training recording (60)")
    parser.add_argument("--subjects", type=int, default=22,
                        help="synthetic subjects generated (22)")
    parser.add_argument("--train-subjects", type=int, default=20,
                        help="of those, subjects the PIP is trained on; the rest are held out "
                        "(20). The co-simulated walker is unseen either way")
    parser.add_argument("--walk-duration-s", type=float, default=60.0,
                        help="seconds of the co-simulated ramp walk (60)")
    parser.add_argument("--quiet", action="store_true",
                        help="no stage headers or progress bars; print only the summary JSON")


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns 0."""
    from cosim.demo import run_demo
    from cosim.outpaths import check_output_dir

    check_output_dir(args.out)
    summary = run_demo(args.out, duration_s=args.train_duration_s, seed=args.seed,
                       progress=not args.quiet, walk_duration_s=args.walk_duration_s,
                       n_subjects=args.subjects, n_train_subjects=args.train_subjects)
    if args.quiet:
        brief = {k: {"tracking_rmse_deg": v["tracking"]["rmse"],
                     "real_time_factor": v["real_time_factor"],
                     "controller_do_step_p99_us": v["controller_do_step_us"]["p99_us"]}
                 for k, v in summary["controllers"].items()}
        print(json.dumps({"out": str(args.out), "controllers": brief,
                          "wall_time_s": summary["wall_time_s"]}, indent=2))
    return 0
