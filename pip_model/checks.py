"""Checks of configuration values: one readable line naming the key, what was expected and what
came (:class:`pip_model.errors.PIPValueError`), never a TypeError from a comparison."""

from __future__ import annotations

import math
import numbers

import numpy as np

from pip_model.errors import PIPValueError


def is_number(value) -> bool:
    """An int or float, numpy's too (not a bool, not a string)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_integer(value) -> bool:
    """An int, numpy's too (not a bool, not a float such as 12.0)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _range_text(low, high, low_open: bool, high_open: bool, unit: str) -> str:
    unit = f" {unit}" if unit else ""
    if low is not None and high is not None:
        return (f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
                f"{unit}")
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}{unit}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}{unit}"
    return ""


def check_number(key: str, value, low: float | None = None, high: float | None = None, *,
                 low_open: bool = False, high_open: bool = False, unit: str = "",
                 note: str = "") -> None:
    """Require ``value`` to be a finite number (int or float, not a bool) within the bounds.

    Parameters
    ----------
    key : str
        The config key, named in the error.
    low, high : float, optional
        Bounds (None: unbounded); ``low_open`` / ``high_open`` exclude them.
    unit : str
        Unit shown after the bounds (e.g. "s").
    note : str
        Appended to the expectation (e.g. "0 = off").
    """
    ok = is_number(value) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        bounds = _range_text(low, high, low_open, high_open, unit)
        what = (f"a value {bounds}" if low is not None and high is not None
                else f"a finite value {bounds}".rstrip())
        raise PIPValueError(f"{key}: expected {what}{f' ({note})' if note else ''}, "
                            f"got {value!r}")


def check_integer(key: str, value, low: int, high: int | None = None, note: str = "") -> None:
    """Require ``value`` to be an int (not a bool, not a float such as 12.5) in
    ``[low, high]``."""
    if not (is_integer(value) and value >= low
            and (high is None or value <= high)):
        bounds = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise PIPValueError(f"{key}: expected an integer {bounds}{f' ({note})' if note else ''}, "
                            f"got {value!r}")


def check_bool(key: str, value) -> None:
    """Require ``value`` to be true or false."""
    if not isinstance(value, bool):
        raise PIPValueError(f"{key}: expected true or false, got {value!r}")


def check_name(key: str, value) -> None:
    """Require ``value`` to be a (non-empty) string."""
    if not isinstance(value, str) or not value:
        raise PIPValueError(f"{key}: expected a channel name, got {value!r}")
