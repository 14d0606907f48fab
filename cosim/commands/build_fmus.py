"""``pipcosim build-fmus``: build the four FMUs from a trained model file."""

from __future__ import annotations

import argparse
import json
import os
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


#: the FMUs that embed (PipController) or derive from (BaselineController) the model file
NEEDS_MODEL = ("PipController", "BaselineController")


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``build-fmus``."""
    parser.add_argument("--model", type=Path, default=None,
                        help="trained model file (.npz); needed for PipController and "
                             "BaselineController (so by default), not for AnkleActuator and "
                             "GaitSource")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME",
                        help="build only these FMUs (e.g. PipController GaitSource)")


def check_args(args: argparse.Namespace) -> tuple[str, ...]:
    """The FMUs to build; ValueError for unknown names, a missing or absent model file, or an
    output folder that cannot be written (before anything is built)."""
    from cosim.outpaths import check_output_dir
    from fmu_src.build_all import FMU_SCRIPTS

    wanted = tuple(args.only) if args.only else tuple(FMU_SCRIPTS)
    unknown = [n for n in wanted if n not in FMU_SCRIPTS]
    if unknown:
        raise ValueError(f"--only: unknown FMU names {unknown}; expected some of "
                         f"{list(FMU_SCRIPTS)}")
    need = [n for n in wanted if n in NEEDS_MODEL]
    if args.model is None and need:
        raise ValueError(f"--model: a trained model file (.npz) is needed to build {need}")
    if args.model is not None and not args.model.is_file():
        raise FileNotFoundError(f"--model: model file not found: {args.model}")
    check_output_dir(args.out)
    return wanted


def run(args: argparse.Namespace) -> int:
    """Build the FMUs; print JSON ``{name: path}``."""
    from fmu_src.build_all import build_all_fmus

    wanted = check_args(args)
    # build_all_fmus reads the model only for the FMUs that need it (check_args made sure it
    # is given then); the others get a placeholder path that is never opened
    model = args.model if args.model is not None else Path(os.devnull)
    built = build_all_fmus(model, args.out, wanted)
    print(json.dumps({k: str(v) for k, v in built.items()}, indent=2))
    return 0
