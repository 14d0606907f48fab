"""Recordings: CSV (``time_s``, one column per channel, optional ``gait_event``) and OpenSim
``.mot`` / ``.sto``, UTF-8 (a byte-order mark is skipped), at least 2 samples. Missing samples
are empty cells or NaN (the fit treats +-inf as missing too).

Model files live in :mod:`pip_model.model_file`.
"""

from __future__ import annotations

import csv
import io as _io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pip_model.errors import PIPFileError, PIPValueError

TIME_COLUMN = "time_s"
EVENT_COLUMN = "gait_event"
PHASE_COLUMN = "phase_pct"


@dataclass(frozen=True)
class Recording:
    """One walking recording.

    Parameters
    ----------
    time_s : ndarray, shape (n_samples,)
        Strictly increasing sample times.
    data : ndarray, shape (n_samples, n_channels)
        Channel values; NaN marks a missing sample.
    channel_names : tuple of str, length n_channels
        Names of the columns of ``data`` (units in the names).
    gait_event : ndarray of int8, shape (n_samples,), optional
        1 on the sample of each heel strike, else 0 (other values are refused; in a file an
        empty cell is 0).
    phase_pct : ndarray, shape (n_samples,), optional
        Ground-truth gait phase in percent of the cycle, when known.
    source : str
        Where the recording came from (file path or generator description).
    """

    time_s: np.ndarray
    data: np.ndarray
    channel_names: tuple[str, ...]
    gait_event: np.ndarray | None = None
    phase_pct: np.ndarray | None = None
    source: str = ""
    metadata: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        time_s = np.asarray(self.time_s, dtype=float)
        data = np.asarray(self.data, dtype=float)
        names = tuple(str(n) for n in self.channel_names)
        if time_s.ndim != 1:
            raise PIPValueError(f"time_s: expected shape (n_samples,), got {time_s.shape}")
        if data.ndim != 2 or data.shape[0] != time_s.shape[0]:
            raise PIPValueError(
                f"data: expected shape ({time_s.shape[0]}, n_channels), got {data.shape}"
            )
        if data.shape[1] != len(names):
            raise PIPValueError(f"channel_names: expected {data.shape[1]} names, got {len(names)}")
        if len(set(names)) != len(names):
            raise PIPValueError(f"channel_names: duplicate names in {names}")
        if not np.all(np.isfinite(time_s)):
            raise PIPValueError(f"time_s: non-finite values in {self.source or 'recording'}")
        if time_s.size > 1 and np.any(np.diff(time_s) <= 0):
            raise PIPValueError(
                f"time_s: must be strictly increasing in {self.source or 'recording'}"
            )
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "channel_names", names)
        for attr in ("gait_event", "phase_pct"):
            value = getattr(self, attr)
            if value is None:
                continue
            arr = np.asarray(value)
            if arr.shape != time_s.shape:
                raise PIPValueError(f"{attr}: expected shape {time_s.shape}, got {arr.shape}")
            if attr == "gait_event":
                _check_events(arr, self.source)
            arr = np.asarray(arr, dtype=np.int8 if attr == "gait_event" else float)
            object.__setattr__(self, attr, arr)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.time_s.shape[0])

    @property
    def sample_rate_hz(self) -> float:
        """Median sample rate."""
        if self.n_samples < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.time_s)))

    def channel(self, name: str) -> np.ndarray:
        """Return one channel, shape (n_samples,) (a view; do not modify)."""
        return self.data[:, self.index(name)]

    def index(self, name: str) -> int:
        """Column index of channel ``name``; clear error naming the available channels."""
        try:
            return self.channel_names.index(name)
        except ValueError:
            raise PIPValueError(
                f"channel {name!r} not in recording {self.source or ''}; "
                f"available: {', '.join(self.channel_names)}"
            ) from None

    def select(self, names: Sequence[str]) -> np.ndarray:
        """Return the given channels as a new array, shape (n_samples, len(names))."""
        return self.data[:, [self.index(n) for n in names]].copy()


def _check_events(events: np.ndarray, source: str) -> None:
    """``gait_event`` values must be 0 or 1 (checked before the int8 cast, which turns 257
    into a heel strike and 0.5 into none)."""
    if events.dtype.kind not in "biuf":
        raise PIPValueError(f"{EVENT_COLUMN}: expected 0 or 1 in {source or 'recording'}, got "
                            f"dtype {events.dtype}")
    bad = (events != 0) & (events != 1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise PIPValueError(f"{EVENT_COLUMN}: expected 0 or 1 in {source or 'recording'}, got "
                            f"{events[i].item()!r} at sample {i}")


def write_recording(path: str | Path, recording: Recording, float_format: str = "%.6g") -> Path:
    """Write a recording as CSV (NaN written as an empty cell); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = [TIME_COLUMN, *recording.channel_names]
    blocks = [recording.time_s[:, None], recording.data]
    if recording.phase_pct is not None:
        columns.append(PHASE_COLUMN)
        blocks.append(recording.phase_pct[:, None])
    table = np.hstack(blocks)
    buf = _io.StringIO()
    buf.write(",".join(columns + ([EVENT_COLUMN] if recording.gait_event is not None else [])))
    buf.write("\n")
    fmt_time = "%.6f"
    for i in range(table.shape[0]):
        row = table[i]
        cells = [fmt_time % row[0]]
        cells.extend("" if not math.isfinite(v) else float_format % v for v in row[1:])
        if recording.gait_event is not None:
            cells.append(str(int(recording.gait_event[i])))
        buf.write(",".join(cells))
        buf.write("\n")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(buf.getvalue())
    tmp.replace(path)
    return path


def _parse_float_table(rows: list[list[str]], header: list[str], source: str) -> np.ndarray:
    n_cols = len(header)
    table = np.full((len(rows), n_cols), np.nan)
    for i, row in enumerate(rows):
        if len(row) != n_cols:
            raise PIPFileError(f"{source}: line {i + 2} has {len(row)} cells, header has {n_cols}")
        for j, cell in enumerate(row):
            cell = cell.strip()
            if cell == "" or cell.lower() == "nan":
                continue
            try:
                table[i, j] = float(cell)
            except ValueError:
                raise PIPFileError(
                    f"{source}: line {i + 2}, column {header[j]!r}: not a number: {cell!r}"
                ) from None
    return table


def _recording_from_table(header: list[str], table: np.ndarray, source: str) -> Recording:
    lower = [h.strip() for h in header]
    time_name = TIME_COLUMN if TIME_COLUMN in lower else ("time" if "time" in lower else None)
    if time_name is None:
        raise PIPFileError(f"{source}: no {TIME_COLUMN!r} column; header is {header}")
    if table.shape[0] == 0:
        raise PIPFileError(f"{source}: no data rows")
    if table.shape[0] < 2:
        raise PIPFileError(f"{source}: one data row; a recording needs at least 2 samples")
    t_idx = lower.index(time_name)
    gait_event = phase = None
    keep = []
    for j, name in enumerate(lower):
        if j == t_idx:
            continue
        if name == EVENT_COLUMN:
            ev = table[:, j]
            bad = ~np.isnan(ev) & (ev != 0) & (ev != 1)
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise PIPFileError(f"{source}: data row {i + 1}: {EVENT_COLUMN} must be 0 or 1 "
                                   f"(empty: 0), got {ev[i]:g}")
            gait_event = np.where(np.isnan(ev), 0, ev).astype(np.int8)
        elif name == PHASE_COLUMN:
            phase = table[:, j]
        else:
            keep.append(j)
    time_s = table[:, t_idx]
    try:
        return Recording(
            time_s=time_s,
            data=table[:, keep],
            channel_names=tuple(lower[j] for j in keep),
            gait_event=gait_event,
            phase_pct=phase,
            source=source,
        )
    except PIPValueError as exc:
        raise PIPFileError(f"{source}: {exc}") from None


def _read_text(path: Path, kind: str) -> str:
    """A recording's text: UTF-8, a byte-order mark (as spreadsheets write) skipped."""
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise PIPFileError(f"{path}: not a UTF-8 text ({kind}) file: byte {exc.start} is "
                           f"{exc.object[exc.start:exc.start + 1]!r}") from None


def read_csv_recording(path: str | Path) -> Recording:
    """Read a CSV recording; raises :class:`PIPFileError` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise PIPFileError(f"recording not found: {path}")
    text = _read_text(path, "CSV")
    reader = csv.reader(_io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise PIPFileError(f"{path}: empty file") from None
    rows = [r for r in reader if r]
    table = _parse_float_table(rows, header, str(path))
    return _recording_from_table(header, table, str(path))


def read_opensim_recording(path: str | Path) -> Recording:
    """Read an OpenSim ``.mot`` / ``.sto`` file (header block ending in ``endheader``)."""
    path = Path(path)
    if not path.is_file():
        raise PIPFileError(f"recording not found: {path}")
    lines = _read_text(path, "OpenSim .mot/.sto").splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise PIPFileError(f"{path}: no 'endheader' line; not an OpenSim .mot/.sto file") from None
    if end + 1 >= len(lines):
        raise PIPFileError(f"{path}: no column header after 'endheader'")
    header = lines[end + 1].split("\t") if "\t" in lines[end + 1] else lines[end + 1].split()
    rows = [
        (line.split("\t") if "\t" in line else line.split())
        for line in lines[end + 2 :]
        if line.strip()
    ]
    table = _parse_float_table(rows, header, str(path))
    return _recording_from_table(header, table, str(path))


def read_recording(path: str | Path) -> Recording:
    """Read a recording by extension: ``.csv``, ``.mot`` or ``.sto``."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return read_csv_recording(path)
    if suffix in (".mot", ".sto"):
        return read_opensim_recording(path)
    raise PIPFileError(f"{path}: unknown recording format {suffix!r} (expected .csv, .mot, .sto)")
