"""Detect project FMUs built from older FMU scripts than the installed ``fmu_src``.

A pythonfmu FMU carries a copy of its script in ``resources/``; everything the script imports
(``fmu_src.runtime``, ``pip_model``, ``plant_models``) comes from the installed packages at run
time. An FMU built before its script changed therefore runs old FMU code on new libraries -
silently, since the old script still loads. The master warns about it (and records the warning
in ``metrics.json``); FMUs from other tools have no such script and are never flagged.
"""

from __future__ import annotations

import warnings
import zipfile
from pathlib import Path


class StaleFmuWarning(UserWarning):
    """An FMU's embedded script differs from the installed ``fmu_src`` script of that name."""


def _fmu_src_dir() -> Path | None:
    try:
        import fmu_src
    except ImportError:  # pragma: no cover - fmu_src is part of this package
        return None
    return Path(fmu_src.__file__).parent


def stale_script(fmu_path: Path | str) -> str | None:
    """Why ``fmu_path`` is stale, or None when it is current or not one of the project's.

    Parameters
    ----------
    fmu_path : Path
        An FMU file (a zip).

    Returns
    -------
    str or None
        A message naming the FMU, the script and the command that rebuilds it.
    """
    src = _fmu_src_dir()
    if src is None:
        return None
    try:
        with zipfile.ZipFile(fmu_path) as zf:
            for name in zf.namelist():
                parts = name.split("/")
                if len(parts) != 2 or parts[0] != "resources" or not parts[1].endswith(".py"):
                    continue
                current = src / parts[1]
                if current.is_file() and zf.read(name) != current.read_bytes():
                    return (
                        f"{fmu_path}: its {parts[1]} differs from the installed {current}: the "
                        "FMU was built from other (likely older) FMU code. Rebuild it "
                        "(`pipcosim build-fmus --model MODEL --out DIR`)."
                    )
    except (OSError, zipfile.BadZipFile):
        return None  # not readable as a zip: the FMU loader reports that properly
    return None


def warn_if_stale(fmu_paths) -> list[str]:
    """Issue a :class:`StaleFmuWarning` for each stale FMU; return the messages."""
    messages = []
    for path in dict.fromkeys(Path(p) for p in fmu_paths):
        msg = stale_script(path)
        if msg:
            warnings.warn(msg, StaleFmuWarning, stacklevel=3)
            messages.append(msg)
    return messages
