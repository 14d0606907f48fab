"""Writing run results: ``results.csv`` with an exact time column, JSON written atomically."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

_NS_PER_S = 1_000_000_000


def format_time_s(step_index: int, step_ns: int) -> str:
    """Exact decimal string of ``step_index * step_ns`` nanoseconds in seconds.

    Computed in integers, so the time column never drifts (``k = 3_600_000`` at 1 ms gives
    ``"3600"``). Trailing zeros are dropped; whole seconds have no decimal point.

    Parameters
    ----------
    step_index : int
        Integer step counter ``k`` (>= 0).
    step_ns : int
        Base step in nanoseconds.
    """
    total_ns = int(step_index) * int(step_ns)
    whole, frac = divmod(total_ns, _NS_PER_S)
    if frac == 0:
        return str(whole)
    return f"{whole}.{frac:09d}".rstrip("0")


def _format_value(v: float) -> str:
    if math.isnan(v):
        return ""
    return repr(v)


def _format_int(v: float) -> str:
    if math.isnan(v):
        return ""
    return str(int(v))


def write_results_csv(path: Path | str, step_indices: np.ndarray, step_ns: int,
                      signals: Sequence[str], values: np.ndarray,
                      integer_columns: Sequence[bool] | None = None) -> Path:
    """Write ``time_s`` plus one column per signal; written to a temporary file then renamed.

    Parameters
    ----------
    path : Path or str
        Output file.
    step_indices : ndarray, shape (n_rows,)
        Integer step counter of each row.
    step_ns : int
        Base step in nanoseconds.
    signals : sequence of str, length n_signals
        Column names ``component.variable``.
    values : ndarray, shape (n_rows, n_signals)
        Recorded values (NaN is written as an empty field).
    integer_columns : sequence of bool, length n_signals, or None
        Columns written as integers (FMI Integer and Boolean variables).
    """
    path = Path(path)
    values = np.asarray(values, dtype=float)
    if values.shape != (len(step_indices), len(signals)):
        raise ValueError(
            f"values: expected shape {(len(step_indices), len(signals))}, got {values.shape}"
        )
    formats = [_format_int if is_int else _format_value
               for is_int in (integer_columns or [False] * len(signals))]
    if len(formats) != len(signals):
        raise ValueError("integer_columns: expected one flag per signal")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(",".join(("time_s", *signals)) + "\n")
            chunk = 10_000
            for a in range(0, len(step_indices), chunk):
                rows = values[a:a + chunk].tolist()
                ks = step_indices[a:a + chunk].tolist()
                fh.write("".join(
                    ",".join([format_time_s(k, step_ns)]
                             + [f(v) for f, v in zip(formats, row, strict=True)]) + "\n"
                    for k, row in zip(ks, rows, strict=True)
                ))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _clean(obj: Any) -> Any:
    """Replace non-finite floats by None (JSON has no NaN/inf)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def write_json_atomic(path: Path | str, data: Any) -> Path:
    """Write ``data`` as indented JSON through a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(_clean(json.loads(json.dumps(data, default=_json_default))), fh,
                      indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
