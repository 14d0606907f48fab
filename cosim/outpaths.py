"""Checks of output paths before a command does any work.

A command that simulates for minutes and then finds its ``--out`` is a file loses the work;
these checks run first, so the user gets one readable line instead (a ``CosimValueError``:
exit code 2 in ``pipcosim``).
"""

from __future__ import annotations

import os
from pathlib import Path

from cosim.errors import CosimValueError


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (``.`` for a relative path at worst)."""
    p = path
    while not os.path.lexists(p) and p.parent != p:
        p = p.parent
    return p


def _check_writable_folder(path: Path, shown: Path, what: str) -> None:
    """The nearest existing ancestor of ``path`` must be a folder this process can write."""
    p = _nearest_existing(path)
    if not p.is_dir():
        raise CosimValueError(f"{what} {shown}: cannot create it, {p} is a file, not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise CosimValueError(f"{what} {shown}: folder {p} is not writable")


def check_output_dir(path: Path | str, what: str = "--out") -> Path:
    """Refuse an output folder that is an existing file or cannot be created or written.

    Parameters
    ----------
    path : Path or str
        The folder a command writes into (created later, by the command).
    what : str
        The option that named it, for the message.

    Returns
    -------
    Path

    Raises
    ------
    CosimValueError
    """
    path = Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise CosimValueError(f"{what} {path}: expected a folder, but it is an existing file")
    _check_writable_folder(path, path, what)
    return path


def check_output_file(path: Path | str, what: str = "--out") -> Path:
    """Refuse an output file that is an existing folder or whose folder cannot be written.

    Parameters
    ----------
    path : Path or str
        The file a command writes (its folder is created later, by the command).
    what : str
        The option that named it, for the message.

    Returns
    -------
    Path

    Raises
    ------
    CosimValueError
    """
    path = Path(path)
    if path.is_dir():
        raise CosimValueError(f"{what} {path}: expected a file name, but it is an existing "
                              "folder")
    _check_writable_folder(path.parent, path, what)
    return path
