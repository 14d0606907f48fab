"""Systems as SSP 1.0 archives (``cosim/ssp.py``): export, read back, run by libcosim, and the
SSP features of other tools that this master refuses by name."""

from __future__ import annotations

import hashlib
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import CosimValueError
from cosim.master import run_system
from cosim.ssp import SSD_NAME, export_ssp, load_ssp, validate_ssd
from cosim.system import load_system

pytestmark = pytest.mark.fmu

# a fine step source drives the C oscillator, which steps every 5 ms and feeds the (fine)
# counter: Real, Integer and Boolean connections, a coarse producer, every kind of start value
MULTIRATE = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.4
algorithm = "jacobi"
[components.src]
fmu = "{source}"
start = { step_time_s = 0.1, amplitude = 2.0, ramp_per_s = 0.5 }
[components.osc]
fmu = "{osc}"
step_size_s = 0.005
[components.osc.start]
x0_m = 0.05
stiffness_N_per_m = 80.0
gain = 2
terminate_on_stop = true
trace_path = ""
[components.cnt]
fmu = "{counter}"
[[connections]]
from = "src.y"
to = "osc.force_N"
[[connections]]
from = "src.y_bool"
to = "osc.reverse"
[[connections]]
from = "osc.x_m"
to = "cnt.u"
[record]
signals = ["src.y", "osc.x_m", "osc.v_mps", "osc.n_steps", "cnt.acc", "cnt.calls"]
[metrics.follow]
kind = "tracking"
actual = "osc.x_m"
reference = "src.y"
start_s = 0.1
"""


@pytest.fixture
def multirate(write_system, c_oscillator_fmu):
    return write_system(MULTIRATE.replace("{osc}", c_oscillator_fmu.as_posix()), "multi.toml")


def _sha(path: Path | bytes) -> str:
    data = path if isinstance(path, bytes) else Path(path).read_bytes()
    return hashlib.sha256(data).hexdigest()


def test_an_export_is_valid_ssp_and_reads_back_as_the_same_system(multirate, tmp_path):
    from fmpy.ssp.ssd import read_ssd

    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    with zipfile.ZipFile(ssp) as z:
        names = sorted(z.namelist())
        ssd = z.read(SSD_NAME)
        shipped = {n: _sha(z.read(n)) for n in names if n.endswith(".fmu")}
    assert names == [SSD_NAME, "resources/CosimtestCounter.fmu",
                     "resources/CosimtestStepSource.fmu", "resources/cosimtest_oscillator.fmu"]
    validate_ssd(ssd)  # the SSP 1.0 schema, as fmpy ships it
    assert read_ssd(str(ssp)).system.name == "multi"  # and fmpy's own reader takes it
    original = load_system(multirate)
    assert sorted(shipped.values()) == sorted(_sha(c.fmu_path) for c in original.components)

    back = load_ssp(ssp, tmp_path / "x")
    assert back.simulation == original.simulation
    assert back.connections == original.connections
    assert back.record == original.record and back.metrics == original.metrics
    for a, b in zip(original.components, back.components, strict=True):
        assert (a.name, a.step_multiple, dict(a.start)) == (b.name, b.step_multiple,
                                                            dict(b.start))
        assert _sha(a.fmu_path) == _sha(b.fmu_path) and b.fmu_path.is_relative_to(tmp_path)
    # typed by the model descriptions: the Integer gain stays an Integer, the Boolean a Boolean
    assert b'<ssv:Parameter name="gain"><ssv:Integer value="2" />' in ssd
    assert b'<ssv:Parameter name="terminate_on_stop"><ssv:Boolean value="true" />' in ssd
    assert b'<osp:StepSizeHint value="0.005" />' in ssd

    r0, r1 = run_system(original, progress=False), run_system(back, progress=False)
    np.testing.assert_array_equal(r0.values, r1.values)
    assert r0.metrics["metrics"] == r1.metrics["metrics"]


def test_libcosim_runs_the_exported_ssp_as_our_jacobi_mode(multirate, tmp_path):
    """libcosim reads the archive itself (components, start values, connections, base step and
    the oscillator's own 5 ms step); with a coarse component feeding a fine one."""
    pytest.importorskip("libcosimpy")
    from cosim.libcosim_engine import run_ssp_with_libcosim

    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    lc = run_ssp_with_libcosim(ssp)
    ours = run_system(load_ssp(ssp, tmp_path / "x"), progress=False)  # jacobi, from the file
    np.testing.assert_array_equal(lc["time_ns"], ours.step_index * 1_000_000)
    for s in ("src.y", "osc.x_m", "osc.v_mps", "osc.n_steps", "cnt.acc", "cnt.calls"):
        np.testing.assert_allclose(lc[s], ours[s], rtol=1e-12, atol=1e-12, err_msg=s)
    assert np.ptp(ours["osc.x_m"]) > 0.05 and ours["osc.n_steps"][-1] == 80
    # the coarse oscillator's outputs appear at the end of each of its steps, held between
    np.testing.assert_array_equal(ours["osc.n_steps"], ours.step_index // 5)


def test_run_and_export_from_the_command_line(multirate, tmp_path, capsys):
    ssp = tmp_path / "out" / "multi.ssp"
    assert main(["export-ssp", "--system", str(multirate), "--out", str(ssp)]) == 0
    assert f"wrote {ssp} (3 FMUs" in capsys.readouterr().out
    assert main(["run", "--system", str(ssp), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    direct = run_system(multirate, progress=False)
    header = (tmp_path / "run" / "results.csv").read_text().splitlines()[0].split(",")
    assert header == ["time_s", *direct.signals]
    rows = np.loadtxt(tmp_path / "run" / "results.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows[:, 1:], direct.values)
    assert main(["run", "--system", str(multirate), "--out", str(tmp_path / "r2"),
                 "--step-size", "0.001"]) == 2
    assert "--step-size: only for an SSP" in capsys.readouterr().err


def test_a_system_with_faults_is_not_exported(write_system, tmp_path):
    text = MULTIRATE.replace("{osc}", "unused.fmu") + (
        '[[faults]]\nsignal = "src.y"\nkind = "bias"\noffset = 1.0\n')
    with pytest.raises(CosimValueError, match=r"export-ssp: the system has 1 \[\[faults\]\], "
                       "which are this master's connection transforms and have no SSP form"):
        export_ssp(write_system(text), tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()


def _edited(ssp: Path, tmp_path: Path, edit, name="edited.ssp") -> Path:
    """A copy of ``ssp`` whose SystemStructure.ssd text went through ``edit``."""
    out = tmp_path / name
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == SSD_NAME:
                data = edit(data.decode()).encode()
            dst.writestr(item, data)
    return out


OSP_ALGORITHM = re.compile(r"<ssd:Annotations><ssc:Annotation type=\"com.opensimulationplatform\">"
                           r"<osp:Algorithm>.*?</ssd:Annotations>")


@pytest.mark.parametrize("edit, needle", [
    (lambda t: t.replace('startTime="0.0"', 'startTime="1.0"'),
     "startTime=1.0: runs here start at 0"),
    (lambda t: t.replace('endConnector="force_N" />',
                         'endConnector="force_N"><ssc:LinearTransformation factor="2" />'
                         '</ssd:Connection>', 1),
     "connection src.y -> osc.force_N: ['LinearTransformation'] are not supported"),
    (lambda t: t.replace('source="resources/CosimtestCounter.fmu"',
                         'source="http://example.org/c.fmu"'),
     "component 'cnt': source 'http://example.org/c.fmu' must be a path inside the SSP"),
    (lambda t: t.replace('<ssd:Component name="cnt"', '<ssd:System name="sub"><ssd:Elements>'
                         '<ssd:Component name="inner" source="resources/CosimtestCounter.fmu"'
                         ' /></ssd:Elements></ssd:System><ssd:Component name="cnt"'),
     "nested ssd:System elements (subsystems) are not supported"),
    (lambda t: OSP_ALGORITHM.sub("", t, count=1),
     "no step size: the SSP has no osp:FixedStepAlgorithm annotation"),
    (lambda t: t.replace('<ssv:Integer value="2" />', '<ssv:Integer value="two" />'),
     "component 'osc': parameter 'gain': 'two' is not an integer"),
    (lambda t: t.replace("<ssd:System ", "<ssd:Sistem ").replace("</ssd:System>",
                                                                  "</ssd:Sistem>"),
     "not a valid SSP 1.0 system structure"),
])
def test_what_this_master_cannot_run_is_refused_by_name(multirate, tmp_path, edit, needle):
    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    bad = _edited(ssp, tmp_path, edit)
    with pytest.raises(CosimValueError) as err:
        load_ssp(bad, tmp_path / "x")
    assert needle in str(err.value)


def test_a_step_size_can_be_given_when_the_ssp_names_none(multirate, tmp_path):
    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    bare = _edited(ssp, tmp_path, lambda t: OSP_ALGORITHM.sub("", t, count=1))
    with pytest.raises(CosimValueError, match="no step size"):
        load_ssp(bare, tmp_path / "x")
    given = load_ssp(bare, tmp_path / "x", step_size_s=0.001)
    assert given.simulation == load_ssp(ssp, tmp_path / "y").simulation
    assert given.component("osc").step_multiple == 5
    # OMSimulator's way: a FixedStepMaster in a vendor annotation of the system
    oms = _edited(bare, tmp_path, lambda t: t.replace(
        "</ssd:Connections>", '</ssd:Connections><ssd:Annotations><ssc:Annotation '
        'type="org.openmodelica"><oms:SimulationInformation xmlns:oms="https://raw.githubusercont'
        'ent.com/OpenModelica/OMSimulator/master/schema/oms"><oms:FixedStepMaster '
        'description="oms-ma" stepSize="0.001" /></oms:SimulationInformation></ssc:Annotation>'
        '</ssd:Annotations>', 1), name="oms.ssp")
    assert load_ssp(oms, tmp_path / "z").simulation == given.simulation


def test_parameter_values_from_an_ssv_file_in_the_archive(multirate, tmp_path):
    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    inline = re.compile(r'(<ssd:Component name="osc".*?<ssd:ParameterBindings>)'
                        r'<ssd:ParameterBinding>.*?</ssd:ParameterBinding>', re.S)
    ssv = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet xmlns:ssv='
           '"http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" '
           'name="osc"><ssv:Parameters><ssv:Parameter name="x0_m"><ssv:Real value="0.2"/>'
           '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet>\n')
    edited = _edited(ssp, tmp_path, lambda t: inline.sub(
        r'\1<ssd:ParameterBinding source="resources/osc.ssv" />', t, count=1))
    with zipfile.ZipFile(edited, "a") as z:
        z.writestr("resources/osc.ssv", ssv)
    system = load_ssp(edited, tmp_path / "x")
    assert dict(system.component("osc").start) == {"x0_m": 0.2}
    assert run_system(system, progress=False)["osc.x_m"][0] == 0.2


def test_an_archive_entry_outside_the_extract_folder_is_refused(multirate, tmp_path):
    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    with zipfile.ZipFile(ssp, "a") as z:
        z.writestr("../escape.txt", "x")
    with pytest.raises(CosimValueError, match=r"unsafe path in the archive: '\.\./escape\.txt'"):
        load_ssp(ssp, tmp_path / "x")
    assert not (tmp_path / "escape.txt").exists()


def test_a_system_whose_metric_has_no_samples_is_not_exported(multirate, tmp_path):
    """A stop time before a metric's start: refused, as a system file saying so is."""
    short = load_system(multirate).with_stop_time(0.05)
    with pytest.raises(CosimValueError, match=r"export-ssp: metrics\.follow: start_s = 0\.1 s "
                       "is at or after the stop time 0.05 s"):
        export_ssp(short, tmp_path / "short.ssp")


def test_an_ssd_with_entity_declarations_is_refused(multirate, tmp_path):
    """An XML bomb (entities that expand each other) never reaches a parser."""
    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    bomb = ('<?xml version="1.0"?>\n<!DOCTYPE lol [<!ENTITY a "aaaaaaaaaa">'
            + "".join(f'<!ENTITY {c} "&{p};&{p};&{p};&{p};&{p};&{p};&{p};&{p};&{p};&{p};">'
                      for p, c in zip("abcdefgh", "bcdefghi", strict=True))
            + "]>\n")
    bad = _edited(ssp, tmp_path, lambda t: bomb + t.split("?>", 1)[1].replace(
        'name="multi"', 'name="&i;"', 1))
    with pytest.raises(CosimValueError, match="DOCTYPE or ENTITY declaration is refused"):
        load_ssp(bad, tmp_path / "x")


def test_a_campaign_given_an_ssp_says_what_it_needs(multirate, tmp_path, capsys):
    ssp = export_ssp(multirate, tmp_path / "multi.ssp")
    spec = tmp_path / "campaign.toml"
    spec.write_text(f'system = "{ssp.name}"\nstop_time_s = 0.2\n[grid]\n'
                    '[grid.parameters]\n"src.amplitude" = [1.0, 2.0]\n')
    assert main(["campaign", "--spec", str(spec), "--out", str(tmp_path / "o"), "--list"]) == 2
    err = capsys.readouterr().err
    assert "an SSP archive, not a system file (TOML)" in err and "Traceback" not in err
