"""The build: validation, units, model structure, state flags, unique modules, errors."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
import zipfile

import pytest

from fmu_src.build import build_fmu, patch_model_description, validate
from fmu_src.build_all import build_all_fmus
from fmu_src.errors import FmuBuildError

pytestmark = pytest.mark.fmu


def _md(path):
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("modelDescription.xml")), zf.namelist(), zf


def test_every_fmu_validates_and_has_a_unique_script_module(built_fmus):
    modules = {}
    for name, path in built_fmus.fmus.items():
        assert path.name == f"{name}.fmu"
        assert validate(path) == [], name
        with zipfile.ZipFile(path) as zf:
            modules[name] = zf.read("resources/slavemodule.txt").decode().strip()
            assert f"binaries/linux64/{name}.so" in zf.namelist()
    assert len(set(modules.values())) == 4, modules


def test_tools_get_a_default_experiment_at_the_fmus_own_step(built_fmus):
    """The DefaultExperiment proposes the 1 ms step the FMUs sample at, and a tool that runs
    an FMU with the model description's defaults alone (fmpy's ``simulate_fmu``, no inputs
    connected) steps it there and gets finite outputs, also before the first step."""
    import numpy as np
    from fmpy import simulate_fmu

    for name, path in built_fmus.fmus.items():
        root, _, _ = _md(path)
        experiment = root.find("DefaultExperiment")
        assert experiment is not None, name
        assert float(experiment.get("stepSize")) == 0.001, name
        starts = {sv.get("name"): sv[0].get("start") for sv in root.find("ModelVariables")}
        if "sample_period_s" in starts:
            assert float(starts["sample_period_s"]) == 0.001, name
        result = simulate_fmu(str(path))
        stop_s = float(experiment.get("stopTime", 1.0))
        assert result["time"][-1] == pytest.approx(stop_s), name
        # fmpy steps at the proposed step, doubled until a run has at most 1000 steps
        h_s = np.diff(result["time"])
        expected_s = 0.001 * 2 ** max(0, math.ceil(math.log2(stop_s / 0.001 / 1000)))
        assert np.allclose(h_s, expected_s, rtol=0, atol=1e-9), (name, h_s[:3])
        for field in result.dtype.names:
            assert np.all(np.isfinite(result[field])), (name, field)
    assert float(_md(built_fmus.fmus["GaitSource"])[0].find("DefaultExperiment")
                 .get("stopTime")) == 10.0


def test_units_are_declared_with_si_exponents(built_fmus):
    root, _, _ = _md(built_fmus.fmus["PipController"])
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.find("UnitDefinitions")}
    assert units["mbar"] == {"kg": "1", "m": "-1", "s": "-2", "factor": "100.0"}
    assert units["deg/s"]["rad"] == "1" and units["deg/s"]["s"] == "-1"
    assert units["N.mm/kg"] == {"m": "2", "s": "-2", "factor": "0.001"}
    unit_of = {sv.get("name"): sv.find("Real").get("unit")
               for sv in root.iter("ScalarVariable") if sv.find("Real") is not None}
    assert unit_of["heel_pressure_mbar"] == "mbar"
    assert unit_of["ankle_angle_cmd_deg"] == "deg"
    assert unit_of["ankle_moment_Nmm_per_kg_sd"] == "N.mm/kg"
    assert unit_of["lookahead_s"] == "s"
    assert unit_of["noise_scale"] is None
    act, _, _ = _md(built_fmus.fmus["AnkleActuator"])
    unit_of = {sv.get("name"): sv.find("Real").get("unit")
               for sv in act.iter("ScalarVariable") if sv.find("Real") is not None}
    assert unit_of["motor_temperature_C"] == "degC"
    assert unit_of["spring_stiffness_Nm_per_rad"] == "N.m/rad"
    assert unit_of["motor_current_A"] == "A"


def test_initial_unknowns_and_state_flags(built_fmus):
    for path in built_fmus.fmus.values():
        root, _, _ = _md(path)
        svs = list(root.iter("ScalarVariable"))
        outputs = {str(i) for i, sv in enumerate(svs, 1) if sv.get("causality") == "output"}
        ms = root.find("ModelStructure")
        assert {u.get("index") for u in ms.find("Outputs")} == outputs
        assert {u.get("index") for u in ms.find("InitialUnknowns")} == outputs
        cs = root.find("CoSimulation")
        assert cs.get("canGetAndSetFMUstate") == "true"
        assert cs.get("canSerializeFMUstate") == "true"


def test_state_flag_is_false_unless_the_class_implements_it():
    xml = (b'<fmiModelDescription fmiVersion="2.0" modelName="X" guid="g">'
           b'<CoSimulation modelIdentifier="X" canGetAndSetFMUstate="true"/>'
           b'<ModelVariables><ScalarVariable name="y_deg" valueReference="0" '
           b'causality="output"><Real/></ScalarVariable></ModelVariables>'
           b'<ModelStructure/></fmiModelDescription>')
    root = ET.fromstring(patch_model_description(xml, fmu_state_supported=False,
                                                 fmu_state_serializable=True))
    assert root.find("CoSimulation").get("canGetAndSetFMUstate") == "false"
    assert root.find("CoSimulation").get("canSerializeFMUstate") == "false"
    assert root.find("ModelVariables/ScalarVariable/Real").get("unit") == "deg"


def test_missing_or_bad_model_file_is_a_build_error(tmp_path):
    with pytest.raises(FmuBuildError, match="model file not found"):
        build_all_fmus(tmp_path / "nope.npz", tmp_path / "out")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not an npz")
    with pytest.raises(FmuBuildError, match="is not a valid PIP model"):
        build_all_fmus(bad, tmp_path / "out")


def test_script_module_names_must_not_shadow_host_modules(tmp_path):
    script = tmp_path / "json.py"
    script.write_text("x = 1\n")
    with pytest.raises(FmuBuildError, match="'json' is already imported"):
        build_fmu(script, tmp_path / "out")
    with pytest.raises(FmuBuildError, match="FMU script not found"):
        build_fmu(tmp_path / "missing.py", tmp_path / "out")


def test_a_process_that_ran_an_fmu_can_build_it_again(built_fmus, tmp_path, monkeypatch):
    """An FMU instantiated in this process leaves its resources folder (with its script) on
    sys.path: the build drops that folder instead of refusing the script's name, and still
    refuses a host module of that name."""
    import sys

    from fmu_harness import FmuInstance

    inst = FmuInstance(built_fmus.fmus["GaitSource"], unzip_dir=tmp_path / "unzipped")
    inst.instantiate()
    resources = str(tmp_path / "unzipped" / "resources")
    assert resources in sys.path  # pythonfmu put it there
    built = build_all_fmus(built_fmus.model, tmp_path / "again", names=("GaitSource",))
    assert validate(built["GaitSource"]) == []
    assert resources not in sys.path
    inst.close()

    shadow = tmp_path / "host"
    shadow.mkdir()
    (shadow / "fmu_gait_source.py").write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(shadow))
    with pytest.raises(FmuBuildError, match="importable on the host path"):
        build_all_fmus(built_fmus.model, tmp_path / "third", names=("GaitSource",))


def test_cli_builds_and_prints_json(built_fmus, tmp_path, capsys):
    from cosim.cli import main

    code = main(["build-fmus", "--model", str(built_fmus.model), "--out", str(tmp_path),
                 "--only", "GaitSource"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert list(printed) == ["GaitSource"]
    assert validate(tmp_path / "GaitSource.fmu") == []
    assert main(["build-fmus", "--model", str(tmp_path / "none.npz"), "--out",
                 str(tmp_path)]) == 2
