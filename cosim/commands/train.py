"""``pipcosim train``: fit a PIP on recordings and write the model file."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "train"
HELP = "fit a Periodic Interaction Primitive on recordings -> model.npz"
DESCRIPTION = """\
Fit a PIP: cut the recordings into gait cycles at heel strikes (gait_event column, or detected
from the configured event channel), align them, fit basis weights per cycle, learn the weight
distribution with shrinkage, the observation noise and the phase lookup table. Prints a short
training report (cycles used / rejected, fit residual per channel, time) and writes the model
file (versioned .npz, no pickle) plus <out>.report.json.

example:
  pipcosim train --config configs/pip.toml --recordings data/subject[0-2]_*.csv --out model.npz
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``train``."""
    parser.add_argument("--config", required=True, type=Path, help="PIP config (TOML)")
    parser.add_argument(
        "--recordings", required=True, nargs="+", type=Path, help="CSV / .mot / .sto recordings"
    )
    parser.add_argument("--out", required=True, type=Path, help="model file to write (.npz)")


def run(args: argparse.Namespace) -> int:
    """Train and save."""
    from tqdm import tqdm

    from pip_model.config import PIPConfig
    from pip_model.io import read_recording
    from pip_model.primitive import PeriodicInteractionPrimitive

    config = PIPConfig.from_toml(args.config)
    recordings = [read_recording(p) for p in tqdm(args.recordings, desc="reading", unit="file")]
    model = PeriodicInteractionPrimitive(config).fit(recordings)
    path = model.save(args.out)
    report = model.report_.to_dict()
    report["model_file"] = str(path)
    Path(str(path) + ".report.json").write_text(json.dumps(report, indent=2))
    print(model.report_.format())
    print(f"model written to {path}")
    return 0
