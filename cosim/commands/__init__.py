"""Subcommands of ``pipcosim``: one module each, exposing ``add_parser`` and ``run``.

A subcommand module defines::

    NAME = "train"
    HELP = "one line for the overview"

    def add_parser(parser: argparse.ArgumentParser) -> None: ...   # add arguments
    def run(args: argparse.Namespace) -> int: ...                  # exit code

and is listed in :data:`COMMAND_MODULES`. Missing modules (work in progress) are skipped.
"""

COMMAND_MODULES: tuple[str, ...] = (
    "data",
    "train",
    "evaluate",
    "experiment",
    "plant",
    "build_fmus",
    "run",
    "export_ssp",
    "campaign",
    "bench",
    "demo",
)
