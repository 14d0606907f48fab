"""Declared parameter ranges: each FMU's model description carries, as ``min`` / ``max``, its
table of parameter ranges (the class's ``parameter_ranges()``), and the FMU accepts every
declared value and refuses the nearest one beyond (an open bound is declared as the nearest
value inside it, FMI's min/max being closed)."""

from __future__ import annotations

import importlib
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmu_harness import FmuInstance

from fmu_src.build import patch_model_description
from fmu_src.build_all import FMU_SCRIPTS
from fmu_src.errors import FmuBuildError
from fmu_src.runtime import INT32_MAX, ParameterRange

pytestmark = pytest.mark.fmu

RAMP = {"speed_start_mps": 0.8, "speed_end_mps": 1.2, "ramp_end_s": 5.0}
COMPANIONS = {
    ("GaitSource", "speed_start_mps"): {"speed_end_mps": 1.0, "ramp_end_s": 5.0},
    ("GaitSource", "speed_end_mps"): {"speed_start_mps": 1.0, "ramp_end_s": 5.0},
    ("GaitSource", "ramp_start_s"): {**RAMP, "ramp_end_s": 1e6},
}
"""Other start values a parameter's check needs (the GaitSource checks the ramp's speeds and
start only when ramping)."""
UNREACHABLE = {
    ("PipController", "cmd_min_deg", "high"), ("PipController", "cmd_max_deg", "low"),
    ("BaselineController", "cmd_min_deg", "high"), ("BaselineController", "cmd_max_deg", "low"),
    ("GaitSource", "ramp_start_s", "high"),
}
"""Closed bounds that a relation refuses (``cmd_min_deg < cmd_max_deg``, ``ramp_start_s <
ramp_end_s <= 1e6``): their range check must pass, the relation's then refuses."""


def _table(name: str) -> tuple[ParameterRange, ...]:
    module = importlib.import_module(f"fmu_src.{Path(FMU_SCRIPTS[name]).stem}")
    return getattr(module, name).parameter_ranges()


def _declared(path: Path) -> dict[str, tuple[str, float, float]]:
    """``{name: (type, min, max)}`` of every variable with a min or max in the description."""
    md = read_model_description(str(path))
    cast = {"Real": float, "Integer": int}
    return {v.name: (v.type, cast[v.type](v.min), cast[v.type](v.max))
            for v in md.modelVariables if v.min is not None or v.max is not None}


def test_each_model_description_declares_its_fmus_table(built_fmus):
    for name, path in built_fmus.fmus.items():
        table = _table(name)
        declared = _declared(path)
        assert sorted(declared) == sorted(r.name for r in table), name
        for r in table:
            kind, low, high = declared[r.name]
            assert kind == ("Integer" if isinstance(r.low, int) else "Real"), (name, r.name)
            assert (low, high) == (_inside(r.low, r.low_open, "low", kind),
                                   _inside(r.high, r.high_open, "high", kind)), (name, r.name)
    assert _declared(built_fmus.fmus["GaitSource"])["subject_seed"] == ("Integer", 0, INT32_MAX)
    assert _declared(built_fmus.fmus["AnkleActuator"])["can_loss_probability"] == \
        ("Real", 0.0, math.nextafter(1.0, 0.0))  # [0, 1) in the FMU


def _inside(bound, is_open: bool, side: str, kind: str):
    """The declared value of a bound: itself, or for an open one the nearest value inside."""
    if not is_open:
        return bound
    if kind == "Integer":
        return bound + (1 if side == "low" else -1)
    return math.nextafter(bound, math.inf if side == "low" else -math.inf)


def _outcome(path: Path, start: dict) -> list[str]:
    """The fmi2Error messages of initializing with ``start`` (a 1 s experiment, so that
    ``precompute_s`` computes at most that)."""
    inst = FmuInstance(path)
    inst.instantiate()
    inst.fmu.setupExperiment(startTime=0.0, stopTime=1.0)
    inst.fmu.enterInitializationMode()
    for key, value in start.items():
        inst.set(key, value)
    inst.fmu.exitInitializationMode()
    inst.close()
    return [m for status, m in inst.messages if status >= 3]


def _outside(value: float, side: str, kind: str) -> float | None:
    """The nearest value beyond a bound; None beyond an Integer's own limit."""
    if kind == "Integer":
        return None if value == INT32_MAX and side == "high" else value + (
            1 if side == "high" else -1)
    return math.nextafter(value, math.inf if side == "high" else -math.inf)


@pytest.mark.parametrize("name", sorted(FMU_SCRIPTS))
def test_the_fmu_refuses_exactly_outside_its_declared_ranges(built_fmus, name):
    """At each declared bound the range check passes (the FMU initializes, unless a relation
    refuses it); at the nearest value beyond it (for an open bound: the bound itself) the FMU
    refuses the parameter naming its range."""
    path = built_fmus.fmus[name]
    declared = _declared(path)
    for r in _table(name):
        kind, low, high = declared[r.name]
        refusal = f"{name}: parameter {r.name} must be {r.expected()}"
        for side, bound in (("low", low), ("high", high)):
            start = {**COMPANIONS.get((name, r.name), {}), r.name: bound}
            errors = _outcome(path, start)
            case = (r.name, side, bound, errors)
            if (name, r.name, side) in UNREACHABLE:
                assert errors and not any(refusal in m for m in errors), case
            else:
                assert errors == [], case
            beyond = _outside(bound, side, kind)
            if beyond is not None:
                start[r.name] = beyond
                errors = _outcome(path, start)
                assert any(f"{refusal}, got {beyond!r}" in m for m in errors), (r.name, errors)


XML = ('<fmiModelDescription fmiVersion="2.0" modelName="X" guid="g">'
       '<CoSimulation modelIdentifier="X"/><ModelVariables>'
       '<ScalarVariable name="k" valueReference="0" causality="parameter" variability="fixed">'
       '<Integer start="START"/></ScalarVariable>'
       '<ScalarVariable name="y" valueReference="1" causality="output"><Real/></ScalarVariable>'
       '</ModelVariables><ModelStructure/></fmiModelDescription>')


def _patch(start: str, *ranges: ParameterRange) -> ET.Element:
    xml = XML.replace("START", start).encode()
    return ET.fromstring(patch_model_description(xml, False, parameter_ranges=ranges))


def test_the_build_declares_a_range_and_refuses_a_start_outside_it():
    element = _patch("3", ParameterRange("k", 0, 5)).find("ModelVariables/ScalarVariable/Integer")
    assert (element.get("min"), element.get("max")) == ("0", "5")
    with pytest.raises(FmuBuildError, match=r"range of 'k': the start value 9 is not finite "
                                            r"and in \[0, 5\]"):
        _patch("9", ParameterRange("k", 0, 5))
    with pytest.raises(FmuBuildError, match="the start value 0 is not finite and in \\(0, 5\\]"):
        _patch("0", ParameterRange("k", 0, 5, low_open=True))
    for wrong in ("nope", "y"):  # not a variable; not a parameter
        with pytest.raises(FmuBuildError, match="expected a Real or Integer parameter"):
            _patch("3", ParameterRange(wrong, 0, 5))
    with pytest.raises(FmuBuildError, match="an Integer's bound must be a 32-bit integer"):
        _patch("3", ParameterRange("k", 0.5, 5))
