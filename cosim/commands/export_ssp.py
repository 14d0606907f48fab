"""``pipcosim export-ssp``: write a system file and its FMUs as one SSP 1.0 archive."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "export-ssp"
HELP = "write a system file and its FMUs as an SSP 1.0 archive for other tools"
DESCRIPTION = """\
Write SYSTEM.toml and every FMU it names as one SSP 1.0 archive (System Structure and
Parameterization): SystemStructure.ssd (components, start values typed by each FMU's model
description, connections, stop time; the base step and each component's own step as the Open
Simulation Platform's annotations, which libcosim reads) and resources/*.fmu. Tools that open
SSP files (libcosim, OMSimulator, FMPy) then run the system without wiring it again, and
`pipcosim run --system OUT.ssp` reads it back as the same system ([record], [metrics] and the
algorithm travel in a pipcosim annotation that other tools ignore). The archive is checked
against the SSP 1.0 schema before it is written. A system with [[faults]] is refused: they are
this master's transforms, which another tool would not apply.
"""


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pipcosim export-ssp``."""
    parser.add_argument("--system", required=True, type=Path, help="system file (TOML)")
    parser.add_argument("--out", required=True, type=Path, help="the .ssp file to write")


def run(args: argparse.Namespace) -> int:
    """Export the system; 0 on success (errors propagate to the dispatcher)."""
    import zipfile

    from cosim.outpaths import check_output_file
    from cosim.ssp import export_ssp

    check_output_file(args.out)
    path = export_ssp(args.system, args.out)
    with zipfile.ZipFile(path) as z:
        fmus = [n for n in z.namelist() if n.endswith(".fmu")]
    print(f"wrote {path} ({len(fmus)} FMUs, {path.stat().st_size / 1e6:.1f} MB)")
    return 0
