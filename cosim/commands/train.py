"""``pipcosim train``: fit a PIP on recordings and write the model file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "train"
HELP = "fit a Periodic Interaction Primitive on recordings -> model.npz"
DESCRIPTION = """\
Fit a PIP: cut the recordings into gait cycles at heel strikes (gait_event column, or detected
from the configured event channel), align them, fit basis weights per cycle, learn the weight
distribution with shrinkage, the observation noise and the phase lookup table. Prints a short
training report (cycles used / rejected, fit residual per channel, time) and writes the model
file (versioned .npz, no pickle) plus <out>.report.json.

With [model] control_cross_shrinkage = "cv" (configs/pip.toml), "cv1se" or "auto" the command's
cross-covariance shrinkage is chosen with the training cycles grouped by person. Who each file
is comes from --group-pattern, else from the manifest.json beside the files (as `pipcosim data`
writes it); without either, persons are inferred as groups of similar recordings (each file's
two nearest neighbours by its mean cycle, speed trend removed), with a warning.

example:
  pipcosim train --config configs/pip.toml --recordings data/subject[0-2]_*.csv --out model.npz
  pipcosim train --config auto.toml --recordings data/*.csv --out model.npz \\
      --group-pattern 'subject(\\d+)_'
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``train``."""
    parser.add_argument("--config", required=True, type=Path, help="PIP config (TOML)")
    parser.add_argument(
        "--recordings", required=True, nargs="+", type=Path, help="CSV / .mot / .sto recordings"
    )
    parser.add_argument("--out", required=True, type=Path, help="model file to write (.npz)")
    parser.add_argument(
        "--group-pattern", default=None, metavar="REGEX",
        help="person of each recording from its file name: the regex's first group, or its "
             "whole match (e.g. 'subject(\\d+)_' for the files `pipcosim data` writes); every "
             "file must match",
    )


def groups_from_names(paths: list[Path], pattern: str) -> list[str]:
    """The person of each file: the first group of ``pattern`` in its name (or the match)."""
    import re

    from pip_model.errors import PIPValueError

    try:
        regex = re.compile(pattern)
    except re.error as exc:
        raise PIPValueError(f"--group-pattern: not a valid regular expression: {exc}") from None
    groups = []
    for path in paths:
        m = regex.search(Path(path).name)
        if m is None:
            raise PIPValueError(
                f"--group-pattern: {Path(path).name} does not match {pattern!r}"
            )
        groups.append(m.group(1) if regex.groups else m.group(0))
    return groups


def groups_from_manifests(paths: list[Path]) -> list[str] | None:
    """The person of each file from the ``manifest.json`` beside it (as ``pipcosim data`` and
    the demo write), or None when a file has no manifest entry.

    Persons of different folders are different people, even with the same subject id.
    """
    from pip_model.errors import PIPValueError

    manifests: dict[Path, dict[str, object]] = {}
    groups = []
    for path in paths:
        folder = Path(path).resolve().parent
        if folder not in manifests:
            file = folder / "manifest.json"
            entries: dict[str, object] = {}
            if file.is_file():
                try:
                    doc = json.loads(file.read_text())
                    entries = {str(f["file"]): f["subject_id"] for f in doc["files"]}
                except (ValueError, KeyError, TypeError) as exc:
                    raise PIPValueError(
                        f"{file}: not a recordings manifest (expected \"files\": [{{\"file\", "
                        f"\"subject_id\"}}, ...]): {exc!r}; give --group-pattern instead"
                    ) from None
            manifests[folder] = entries
        sid = manifests[folder].get(Path(path).name)
        if sid is None:
            return None
        groups.append(f"{folder}/subject {sid}")
    return groups


def run(args: argparse.Namespace) -> int:
    """Train and save."""
    from tqdm import tqdm

    from cosim.outpaths import check_output_file
    from pip_model.config import PERSON_CROSS_RULES, PIPConfig
    from pip_model.io import read_recording
    from pip_model.primitive import PeriodicInteractionPrimitive

    check_output_file(args.out)
    config = PIPConfig.from_toml(args.config)
    if args.group_pattern is not None:
        groups, source = groups_from_names(args.recordings, args.group_pattern), "--group-pattern"
    else:
        groups, source = groups_from_manifests(args.recordings), "manifest.json"
    if groups is not None:
        print(f"persons: {len(set(groups))} (from {source})")
    elif config.control_cross_shrinkage in PERSON_CROSS_RULES:
        print(f"warning: control_cross_shrinkage = {config.control_cross_shrinkage!r} needs the "
              "person of each recording; with no --group-pattern and no manifest.json entry, "
              "persons are inferred as groups of similar recordings (the report says how many); "
              "give --group-pattern if you know them", file=sys.stderr)
    recordings = [read_recording(p) for p in tqdm(args.recordings, desc="reading", unit="file")]
    model = PeriodicInteractionPrimitive(config).fit(recordings, groups=groups)
    if model.report_.persons_source.startswith("inferred: no groups"):
        # Measured on the walker: with 2 recordings per person, or 3 at speeds 0.4 m/s apart,
        # a person's recordings are often further apart than two persons' at one speed.
        print("warning: no groups of similar recordings were found, so every file counts as a "
              "person; if persons walked several files (a few speeds each), the held-out "
              "persons leak and the cross-shrinkage comes out too small: give --group-pattern",
              file=sys.stderr)
    path = model.save(args.out)
    report = model.report_.to_dict()
    report["model_file"] = str(path)
    Path(str(path) + ".report.json").write_text(json.dumps(report, indent=2))
    print(model.report_.format())
    print(f"model written to {path}")
    return 0
