"""``pipcosim build-fmus``: build the four FMUs from a trained model file."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "build-fmus"
HELP = "build PipController, BaselineController, AnkleActuator and GaitSource FMUs"
DESCRIPTION = """\
Build the project's FMI 2.0 co-simulation FMUs (pythonfmu) into --out:

  PipController.fmu       the PIP controller; the model file travels inside as a resource
  BaselineController.fmu  heel-strike-triggered playback of the model's mean ankle trajectory
  AnkleActuator.fmu       motor, gearbox, series spring, drive controller, CAN link
  GaitSource.fmu          synthetic walking human (sensors, ground truth, load torque)

Every FMU is checked with fmpy validate. The FMUs run Python: the process that loads them needs
numpy, scipy and this project importable (see docs/FMUS.md). Prints a JSON map name -> path.
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``build-fmus``."""
    parser.add_argument("--model", required=True, type=Path, help="trained model file (.npz)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME",
                        help="build only these FMUs (e.g. PipController GaitSource)")


def run(args: argparse.Namespace) -> int:
    """Build the FMUs; print JSON ``{name: path}``."""
    from fmu_src.build_all import build_all_fmus

    built = build_all_fmus(args.model, args.out, tuple(args.only) if args.only else None)
    print(json.dumps({k: str(v) for k, v in built.items()}, indent=2))
    return 0
