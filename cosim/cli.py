"""The ``pipcosim`` console script: one entry point, a subcommand per job."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Before numpy loads: BLAS single-threaded (see pip_model.threads for the measurement).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from cosim.commands import COMMAND_MODULES

DESCRIPTION = """\
Periodic Interaction Primitives (PIP) for predictive prosthesis control, as FMI 2.0
co-simulation components. Typical flow:

  pipcosim data --out data/            synthetic walking humans -> recordings
  pipcosim train --config configs/pip.toml --recordings data/*.csv --out model.npz
  pipcosim evaluate --model model.npz --recordings test/*.csv --json eval.json
  pipcosim build-fmus --model model.npz --out fmus/
  pipcosim run --system systems/prosthesis.toml --out out/run
  pipcosim demo --out out/demo         all of the above, end to end

Every subcommand has --help; numbers come out as JSON.
"""


class _UserError(Exception):
    """Errors whose message is enough for the user (no traceback)."""


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="pipcosim",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"cosim.commands.{module_name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"cosim.commands.{module_name}":
                continue
            raise
        p = sub.add_parser(
            module.NAME,
            help=module.HELP,
            description=getattr(module, "DESCRIPTION", module.HELP),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_parser(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``pipcosim``; returns the exit code (2 on bad input, 1 on failure)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        # Every package's errors subclass these built-ins: show the message, not a traceback.
        print(f"pipcosim {args.command}: error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, (ValueError, FileNotFoundError)) else 1
    except OSError as exc:
        # The file system refused (a path that is a file, no permission, disk full) or a
        # connection failed (a dask scheduler): the user's setting, not a bug of ours.
        print(f"pipcosim {args.command}: error: {os_error_message(exc)}", file=sys.stderr)
        return 2


def os_error_message(exc: OSError) -> str:
    """One line for an OSError: ``file: reason`` when it names a file, else its message."""
    if exc.filename is not None and exc.strerror:
        other = f" -> {exc.filename2}" if exc.filename2 is not None else ""
        return f"{exc.filename}{other}: {exc.strerror}"
    return str(exc) or type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
