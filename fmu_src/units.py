"""Units of FMU variables, derived from the unit suffix of the variable name.

pythonfmu has no ``unit`` field, so the build adds ``<UnitDefinitions>`` and ``unit=``
attributes to ``modelDescription.xml`` from this table. Every unit carries its SI base-unit
exponents, a factor and an offset (``value_SI = factor * value + offset``), as FMI 2.0 asks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class UnitSpec:
    """One FMI 2.0 unit definition.

    Parameters
    ----------
    name : str
        Unit name as modelling tools show it (``"deg"``, ``"N.m"``).
    exponents : dict of str to int
        Exponents of the SI base units (keys among ``kg m s A K mol cd rad``).
    factor : float
        Factor to SI (``value_SI = factor * value + offset``).
    offset : float
        Offset to SI.
    """

    name: str
    exponents: dict[str, int] = field(default_factory=dict)
    factor: float = 1.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        allowed = {"kg", "m", "s", "A", "K", "mol", "cd", "rad"}
        unknown = set(self.exponents) - allowed
        if unknown:
            raise ValueError(
                f"UnitSpec {self.name!r}: exponents must use base units {sorted(allowed)}, "
                f"got {sorted(unknown)}"
            )
        if not (math.isfinite(self.factor) and self.factor != 0.0):
            raise ValueError(f"UnitSpec {self.name!r}: factor must be finite and non-zero, "
                             f"got {self.factor}")


UNIT_BY_SUFFIX: dict[str, UnitSpec] = {
    "_Nmm_per_kg": UnitSpec("N.mm/kg", {"m": 2, "s": -2}, factor=1e-3),
    "_Nm_per_rad": UnitSpec("N.m/rad", {"kg": 1, "m": 2, "s": -2, "rad": -1}),
    "_N_per_kg": UnitSpec("N/kg", {"m": 1, "s": -2}),
    "_per_s": UnitSpec("1/s", {"s": -1}),
    "_deg": UnitSpec("deg", {"rad": 1}, factor=_DEG),
    "_dps": UnitSpec("deg/s", {"rad": 1, "s": -1}, factor=_DEG),
    "_mbar": UnitSpec("mbar", {"kg": 1, "m": -1, "s": -2}, factor=100.0),
    "_Nm": UnitSpec("N.m", {"kg": 1, "m": 2, "s": -2}),
    "_mps": UnitSpec("m/s", {"m": 1, "s": -1}),
    "_pct": UnitSpec("%", {}, factor=0.01),
    "_kg": UnitSpec("kg", {"kg": 1}),
    "_Hz": UnitSpec("Hz", {"s": -1}),
    "_rad": UnitSpec("rad", {"rad": 1}),
    "_N": UnitSpec("N", {"kg": 1, "m": 1, "s": -2}),
    "_C": UnitSpec("degC", {"K": 1}, offset=273.15),
    "_K": UnitSpec("K", {"K": 1}),
    "_V": UnitSpec("V", {"kg": 1, "m": 2, "s": -3, "A": -1}),
    "_A": UnitSpec("A", {"A": 1}),
    "_W": UnitSpec("W", {"kg": 1, "m": 2, "s": -3}),
    "_m": UnitSpec("m", {"m": 1}),
    "_s": UnitSpec("s", {"s": 1}),
}
"""Unit of a variable keyed by the suffix of its name; the longest matching suffix wins."""

STATISTIC_SUFFIXES: tuple[str, ...] = ("_est", "_sd", "_mean", "_cmd")
"""Trailing tags that keep the unit of the quantity before them (``ankle_angle_deg_sd``)."""


def unit_for_name(name: str) -> UnitSpec | None:
    """Return the unit of a variable from its name, or None if the name carries no unit.

    Parameters
    ----------
    name : str
        FMU variable name such as ``"heel_pressure_mbar"`` or ``"ankle_angle_deg_sd"``.

    Returns
    -------
    UnitSpec or None
        The unit; None for dimensionless names without a unit suffix.
    """
    base = name
    for tag in STATISTIC_SUFFIXES:
        if base.endswith(tag) and len(base) > len(tag):
            base = base[: -len(tag)]
            break
    for suffix in sorted(UNIT_BY_SUFFIX, key=len, reverse=True):
        if base.endswith(suffix) and len(base) > len(suffix):
            return UNIT_BY_SUFFIX[suffix]
    return None
