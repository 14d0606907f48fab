"""Start values outside a variable's declared range (``min`` / ``max`` in the FMU's model
description, on the variable or its declared type) are refused before a run, for any FMU: a
hand-written description, and the project's GaitSource and AnkleActuator."""

from __future__ import annotations

import re
import zipfile

import pytest

from cosim.errors import CosimValueError
from cosim.master import check_system, read_fmu_info, run_system
from cosim.system import load_system

pytestmark = pytest.mark.fmu

OTHER_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Other" guid="{0}">
  <CoSimulation modelIdentifier="Other"/>
  <TypeDefinitions>
    <SimpleType name="Angle"><Real unit="rad" min="-1.5" max="1.5"/></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="angle" valueReference="0" causality="parameter" variability="fixed">
      <Real declaredType="Angle" start="0"/></ScalarVariable>
    <ScalarVariable name="count" valueReference="1" causality="parameter" variability="fixed">
      <Integer min="1" max="5" start="1"/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="2" causality="parameter" variability="fixed">
      <Real min="0" start="1"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="3" causality="input">
      <Real max="1e3" start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="4" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="5"/></Outputs></ModelStructure>
</fmiModelDescription>
"""
"""A model description of another tool's FMU (no binary: the tests only check it)."""


@pytest.fixture
def other_system(tmp_path):
    """Write ``other.fmu`` (a description only) and a system of it with the given start."""
    fmu = tmp_path / "other.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", OTHER_XML)

    def write(start: str):
        path = tmp_path / "system.toml"
        path.write_text(f'[simulation]\nstep_size_s = 0.01\nstop_time_s = 0.1\n'
                        f'[components.c]\nfmu = "other.fmu"\nstart = {{ {start} }}\n',
                        encoding="utf-8")
        system = load_system(path)
        return system, {"c": read_fmu_info(fmu)}

    return write


def test_declared_ranges_are_read_as_numbers(other_system):
    _, infos = other_system("gain = 1.0")
    v = infos["c"].variables
    assert (v["angle"].min, v["angle"].max) == (-1.5, 1.5)  # from its declared type
    assert (v["count"].min, v["count"].max) == (1, 5)
    assert all(type(b) is int for b in (v["count"].min, v["count"].max))
    assert (v["gain"].min, v["gain"].max) == (0.0, None)
    assert (v["u"].min, v["u"].max) == (None, 1000.0)
    assert (v["y"].min, v["y"].max) == (None, None)


@pytest.mark.parametrize("start, needle", [
    ("angle = 1.6", "components.c.start.angle: expected a value in [-1.5, 1.5]"),
    ("count = 0", "components.c.start.count: expected a value in [1, 5] (the variable's "
                  "declared range, from the FMU's model description), got 0"),
    ("count = 6.0", "components.c.start.count: expected a value in [1, 5]"),
    ("gain = -1e-9", "components.c.start.gain: expected a value >= 0.0"),
    ("u = inf", "components.c.start.u: expected a value <= 1000.0"),
    ("angle = nan", "components.c.start.angle: expected a value in [-1.5, 1.5]"),
])
def test_a_start_value_outside_a_declared_range_is_refused(other_system, start, needle):
    system, infos = other_system(start)
    with pytest.raises(CosimValueError, match=re.escape(needle)):
        check_system(system, infos)


def test_the_declared_bounds_themselves_pass(other_system):
    system, infos = other_system("angle = -1.5, count = 5, gain = 0.0, u = 1e3")
    assert check_system(system, infos).start_values["c"] == {
        "angle": -1.5, "count": 5, "gain": 0.0, "u": 1000.0}


def _write_system(tmp_path, fmu, start: str):
    path = tmp_path / "system.toml"
    path.write_text(f'[simulation]\nstep_size_s = 0.01\nstop_time_s = 0.1\n'
                    f'[components.c]\nfmu = "{fmu.name}"\nstart = {{ {start} }}\n',
                    encoding="utf-8")
    return path


def test_a_bound_that_is_not_a_number_is_named_when_the_variable_gets_a_value(tmp_path):
    """One malformed bound refuses only a start value of that variable, not the FMU."""
    fmu = tmp_path / "bad.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", OTHER_XML.replace('min="1"', 'min="one"'))
    info = read_fmu_info(fmu)
    assert "variable 'count': min='one' in the model description is not an integer" in \
        info.variables["count"].bound_error
    system = load_system(_write_system(tmp_path, fmu, "angle = 1.0"))
    check_system(system, {"c": info})  # count is not given a value: fine
    system = load_system(_write_system(tmp_path, fmu, "count = 3"))
    with pytest.raises(CosimValueError, match=r"components\.c\.start\.count: .*variable "
                       r"'count': min='one' in the model description is not an integer"):
        check_system(system, {"c": info})


def test_the_plant_system_with_valid_start_values_passes(write_plant_system):
    path = write_plant_system()
    system = load_system(path)
    check_system(system, {c.name: read_fmu_info(c.fmu_path) for c in system.components})


@pytest.mark.parametrize("gait, act, needle", [
    ("subject_seed = -1", "seed = 1",
     "components.gait.start.subject_seed: expected a value in [0, 2147483647]"),
    ("speed_mps = 3.0", "seed = 1", "components.gait.start.speed_mps: expected a value in "
                                    "[0.2, 2.5] (the variable's declared range, from the "
                                    "FMU's model description), got 3.0"),
    ("subject_seed = 1", "can_latency_s = 20.0",
     "components.act.start.can_latency_s: expected a value in [0.0, 10.0]"),
    ("subject_seed = 1", "spring_stiffness_Nm_per_rad = 0.0",  # (0, 1e5]: the next double
     "components.act.start.spring_stiffness_Nm_per_rad: expected a value in [5e-324, "),
])
def test_our_fmus_start_values_are_checked_before_instantiation(tmp_path, write_plant_system,
                                                                gait, act, needle):
    path = write_plant_system(gait, act)
    with pytest.raises(CosimValueError, match=re.escape(needle)):
        run_system(path, out_dir=tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()
