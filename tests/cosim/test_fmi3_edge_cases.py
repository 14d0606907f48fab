"""FMI 3.0 co-simulation FMUs at the edges: failures at every stage of a run (the C FMU's
``fail_mode``), a doStep that ends the simulation with fmi3Discard or returns early, values
of every handled type, units of declared types, variables of types the master does not
handle, an SSP archive, runs in two threads, a wide FMU's check and many runs in one
process.

The FMI 3.0 integrator (``c_fmus/cosimtest_fmi3.c``) is driven by the FMI 2.0 oscillator
(Real into Float64) and drives it back (Boolean from an FMI 3.0 ``bool``).
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import CosimRuntimeError, CosimValueError
from cosim.master import run_system

pytestmark = pytest.mark.fmu

LOOP = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.01
[components.osc]
fmu = "{osc}"
[components.integ]
fmu = "{fmi3}"
start = {{ y0 = 1.0{start} }}
[[connections]]
from = "osc.x_m"
to = "integ.u"
[[connections]]
from = "integ.positive"
to = "osc.reverse"
{record}
"""
RECORD = '[record]\nsignals = ["osc.x_m", "integ.y", "integ.u"]'


def _loop(tmp_path, osc, fmi3, start="", record=RECORD) -> Path:
    p = tmp_path / "loop.toml"
    p.write_text(LOOP.format(osc=osc.as_posix(), fmi3=fmi3.as_posix(), start=start,
                             record=record), encoding="utf-8")
    return p


def _patched(fmu: Path, out: Path, *replacements: tuple[str, str]) -> Path:
    """A copy of ``fmu`` with text of its model description replaced."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                for old, new in replacements:
                    assert old.encode() in data, old
                    data = data.replace(old.encode(), new.encode())
            dst.writestr(item, data)
    return out


def test_outputs_of_unhandled_types_stay_out_of_the_default_record(c_oscillator_fmu,
                                                                   c_fmi3_fmu, tmp_path):
    # the FMU has a Float32 output (y32) and an array output (y_pair); without [record] the
    # run records every output the master can record, as it does not use the others
    r = run_system(_loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu, record=""), progress=False)
    assert [s for s in r.signals if s.startswith("integ.")] == [
        "integ.y", "integ.n_steps", "integ.positive", "integ.label_length"]
    assert r.time_s[-1] == pytest.approx(0.01)
    for signal, vtype in (("integ.y32", "Float32"), ("integ.y_pair", "Float64 array")):
        record = f'[record]\nsignals = ["{signal}"]'
        with pytest.raises(CosimValueError, match=f"record.signals: '{signal}' has "
                                                  f"unsupported type {vtype} .of an FMI 3.0"):
            run_system(_loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu, record=record),
                       progress=False)


def test_string_boolean_int32_and_float64_start_values_reach_the_fmu(c_fmi3_fmu, tmp_path):
    p = tmp_path / "alone.toml"
    p.write_text(f"""
[simulation]
step_size_s = 0.001
stop_time_s = 0.01
[components.integ]
fmu = "{c_fmi3_fmu.as_posix()}"
start = {{ label = "héllo wörld", reverse = true, gain = -2147483647, u = 1e-9, y0 = 0.5 }}
[record]
signals = ["integ.y", "integ.label_length", "integ.positive"]
""", encoding="utf-8")
    r = run_system(p, progress=False)
    assert np.all(r["integ.label_length"] == len("héllo wörld".encode()))  # 13 bytes of UTF-8
    # y' = gain * (-u) (reverse): 2147483647e-9 per second
    assert np.allclose(r["integ.y"], 0.5 + 2147483647e-9 * r.time_s, rtol=0, atol=1e-15)
    assert np.all(r["integ.positive"] == 1)


@pytest.mark.parametrize(("mode", "expected"), [
    (0, "fmi3DoStep failed at t=0.005 s (step 0.001 s) with status 3 (error); last FMU log "
        "messages: [error] fail_at_s reached at t=0.005 s"),
    (1, "fmi3EnterInitializationMode failed at t=0.0 s"),
    (2, "fmi3ExitInitializationMode failed at t=0.0 s"),
    # the outputs after the step from 0.004 s are those of t=0.005 s, where the model is
    (3, "fmi3GetFloat64 failed at t=0.005 s with status 3 (error)"),
    (4, "fmi3SetFloat64 failed at t=0.005 s with status 3 (error)"),
    (5, "fmi3DoStep failed at t=0.005 s (step 0.001 s; terminateSimulation false, so the FMU "
        "did not end the simulation: the step failed) with status 2 (discard); last FMU log "
        "messages: [warning] fail_at_s reached"),
    (6, "fmi3DoStep failed at t=0.005 s (step 0.001 s) with status 4 (fatal)"),
])
def test_a_failure_at_each_stage_names_the_fmi3_function_the_time_and_the_log(
        c_oscillator_fmu, c_fmi3_fmu, tmp_path, mode, expected):
    system = _loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu,
                   start=f", fail_mode = {mode}, fail_at_s = 0.005")
    with pytest.raises(CosimRuntimeError) as err:
        run_system(system, progress=False)
    msg = str(err.value)
    assert msg.startswith("component 'integ': " + expected), msg
    assert f"fail_mode {mode}" in msg or "fail_at_s reached" in msg  # the FMU's own log
    assert "cleaning up" not in msg and "fmi2" not in msg


@pytest.mark.parametrize(("algorithm", "step_s", "t_s"), [
    ("gauss-seidel", 0.001, 0.005), ("jacobi", 0.001, 0.005), ("gauss-seidel", 0.002, 0.006),
    ("jacobi", 0.002, 0.006)])
def test_a_failing_get_after_a_step_names_the_time_the_step_ended(
        c_oscillator_fmu, c_fmi3_fmu, tmp_path, algorithm, step_s, t_s):
    # the model reaches fail_at_s = 0.005 s in the step from 0.004 s (0.006 s with 2 ms steps)
    system = _loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu,
                   start=", fail_mode = 3, fail_at_s = 0.005")
    text = system.read_text().replace('[components.integ]\n', '[components.integ]\n'
                                      f'step_size_s = {step_s}\n')
    system.write_text(text.replace("stop_time_s = 0.01", f'stop_time_s = 0.01\n'
                                   f'algorithm = "{algorithm}"'), encoding="utf-8")
    with pytest.raises(CosimRuntimeError, match=f"^component 'integ': fmi3GetFloat64 failed at "
                                                f"t={t_s} s with status 3"):
        run_system(system, progress=False)


def test_a_wrong_instantiation_token_names_the_function_and_the_fmu_log(
        c_oscillator_fmu, c_fmi3_fmu, tmp_path):
    fmu = _patched(c_fmi3_fmu, tmp_path / "token.fmu",
                   ('instantiationToken="{9c1e', 'instantiationToken="{0c1e'))
    with pytest.raises(CosimRuntimeError) as err:
        run_system(_loop(tmp_path, c_oscillator_fmu, fmu), progress=False)
    msg = str(err.value)
    assert msg.startswith("component 'integ': fmi3InstantiateCoSimulation failed"), msg
    assert "[error] fmi3InstantiateCoSimulation: wrong instantiationToken" in msg


def test_units_of_declared_types_convert_connections_into_fmi3(c_oscillator_fmu, c_fmi3_fmu,
                                                                tmp_path):
    fmu = _patched(
        c_fmi3_fmu, tmp_path / "mm.fmu",
        ('<Unit name="s">', '<Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>\n'
                            '    <Unit name="s">'),
        ("<DefaultExperiment", '<TypeDefinitions><Float64Type name="Length" unit="mm"/>'
                               "</TypeDefinitions>\n  <DefaultExperiment"),
        ('start="0" unit="m"/>', 'start="0" declaredType="Length"/>'))
    r = run_system(_loop(tmp_path, c_oscillator_fmu, fmu), progress=False)
    assert "units converted on osc.x_m->integ.u: m -> mm (x 1000)" in r.plan.notes
    # Gauss-Seidel: the integrator holds the oscillator's newest position, in mm
    assert np.allclose(r["integ.u"][1:], 1000 * r["osc.x_m"][1:], rtol=1e-15, atol=0)


def test_units_of_declared_types_convert_connections_out_of_fmi3(c_fmi3_fmu, tmp_path):
    fmu = _patched(
        c_fmi3_fmu, tmp_path / "mm_s.fmu",
        ('<Unit name="s">', '<Unit name="mm.s"><BaseUnit m="1" s="1" factor="0.001"/></Unit>\n'
                            '    <Unit name="s">'),
        ("<DefaultExperiment", '<TypeDefinitions><Float64Type name="Absement" unit="mm.s"/>'
                               "</TypeDefinitions>\n  <DefaultExperiment"),
        ('initial="calculated" unit="m.s"/>', 'initial="calculated" declaredType="Absement"/>'),
        ('start="0" unit="m"/>', 'start="0" unit="m.s"/>'))
    p = tmp_path / "chain.toml"
    p.write_text(f"""
[simulation]
step_size_s = 0.001
stop_time_s = 0.01
[components.a]
fmu = "{fmu.as_posix()}"
start = {{ u = 2.0 }}
[components.b]
fmu = "{fmu.as_posix()}"
[[connections]]
from = "a.y"
to = "b.u"
[record]
signals = ["a.y", "b.u"]
""", encoding="utf-8")
    r = run_system(p, progress=False)
    assert "units converted on a.y->b.u: mm.s -> m.s (x 0.001)" in r.plan.notes
    assert np.allclose(r["a.y"], 2.0 * r.time_s, rtol=1e-12, atol=0)
    assert np.allclose(r["b.u"], 0.001 * r["a.y"], rtol=1e-15, atol=0)


def test_an_ssp_archive_of_a_system_with_an_fmi3_fmu_runs_the_same(c_oscillator_fmu,
                                                                    c_fmi3_fmu, tmp_path):
    from cosim.ssp import export_ssp

    system = _loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu, start=', label = "ssp", gain = 3')
    direct = run_system(system, progress=False)
    archive = run_system(export_ssp(system, tmp_path / "loop.ssp"), progress=False)
    assert archive.signals == direct.signals
    assert np.array_equal(archive.values, direct.values)
    assert archive.metrics["components"]["integ"]["fmi_version"] == "3.0"


def test_discard_with_terminate_simulation_ends_the_run(c_oscillator_fmu, c_fmi3_fmu,
                                                        tmp_path):
    # fmi3Discard and terminateSimulation: the FMU computed up to lastSuccessfulTime (half
    # the step from 0.005 s) and asks to end there, as fmi2Discard with fmi2Terminated does
    r = run_system(_loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu,
                         start=", fail_mode = 8, fail_at_s = 0.005"), progress=False)
    assert r.time_s[-1] == pytest.approx(0.005)
    assert r.metrics["terminated"]["component"] == "integ"
    assert r.metrics["terminated"]["last_successful_time_s"] == pytest.approx(0.0055)


def test_an_early_return_the_master_did_not_allow_is_an_error(c_oscillator_fmu, c_fmi3_fmu,
                                                              tmp_path):
    # the FMU is instantiated with earlyReturnAllowed false; one that returns early anyway
    # reached only lastSuccessfulTime, and carrying on from t + h would be silently wrong
    with pytest.raises(CosimRuntimeError) as err:
        run_system(_loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu,
                         start=", fail_mode = 7, fail_at_s = 0.005"), progress=False)
    msg = str(err.value)
    assert msg.startswith("component 'integ': fmi3DoStep failed at t=0.005 s (step 0.001 s; "
                          "it returned early, at lastSuccessfulTime 0.0055 s, although "
                          "instantiated with earlyReturnAllowed false)"), msg


def test_a_failing_fmi3_terminate_is_named_with_the_fmu_log(c_oscillator_fmu, c_fmi3_fmu,
                                                            tmp_path):
    with pytest.raises(CosimRuntimeError) as err:
        run_system(_loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu, start=", fail_mode = 9"),
                   progress=False)
    msg = str(err.value)
    assert msg.startswith("cleaning up the FMUs failed: component 'integ': fmi3Terminate "
                          "failed"), msg
    assert "[error] fmi3Terminate: fail_mode 9" in msg and "fmi2" not in msg


def test_model_exchange_of_an_fmi3_fmu_names_the_fmi3_function(c_oscillator_fmu, c_fmi3_fmu,
                                                               tmp_path):
    # a description that claims model exchange for a binary that refuses it (its
    # fmi3InstantiateModelExchange returns NULL): the failure names the FMI 3.0 function
    fmu = _patched(c_fmi3_fmu, tmp_path / "both.fmu", (
        "<CoSimulation ", '<ModelExchange modelIdentifier="cosimtest_fmi3"/>\n  <CoSimulation '))
    system = _loop(tmp_path, c_oscillator_fmu, fmu)
    system.write_text(system.read_text().replace("start = {", 'interface = "model-exchange"\n'
                                                              "start = {"), encoding="utf-8")
    with pytest.raises(CosimRuntimeError, match=r"component 'integ': "
                                                r"fmi3InstantiateModelExchange failed"):
        run_system(system, progress=False)
    r = run_system(_loop(tmp_path, c_oscillator_fmu, fmu), progress=False)  # co-simulation
    assert r.metrics["components"]["integ"]["interface"] == "co-simulation"


def test_fmus_are_loaded_one_at_a_time_in_a_process(c_fmi3_fmu, tmp_path, monkeypatch):
    # fmpy loads an FMU's library from inside its folder (os.chdir there and back): two runs
    # in threads of one process (a threaded campaign) loading at once left the process in a
    # temporary folder that was then deleted, and every later load failed ("load failed
    # ([Errno 2] No such file or directory)"). Two loads that meet inside the FMU's class
    # would overlap; one at a time, the first waits for the second in vain.
    import threading

    import cosim.master as master

    meeting = threading.Barrier(2, timeout=1.0)
    overlapped = []

    class MeetingSlave(master.Fmi3Slave):
        def __init__(self, *args, **kwargs):
            try:
                meeting.wait()
                overlapped.append(True)
            except threading.BrokenBarrierError:
                pass
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(master, "Fmi3Slave", MeetingSlave)
    p = tmp_path / "alone.toml"
    p.write_text(f'[simulation]\nstep_size_s = 0.001\nstop_time_s = 0.01\n'
                 f'[components.integ]\nfmu = "{c_fmi3_fmu.as_posix()}"\n', encoding="utf-8")
    results = []
    threads = [threading.Thread(target=lambda: results.append(run_system(p, progress=False)))
               for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 2 and not overlapped


class _CountingVariables(dict):
    """A model description's variables that count the passes over all of them."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.passes = 0

    def values(self):
        self.passes += 1
        return super().values()


def test_checking_a_system_passes_over_an_fmus_variables_a_fixed_number_of_times(
        c_fmi3_fmu, tmp_path):
    # 3000 outputs, all recorded (the default): the check went over every variable once per
    # recorded signal (3.4 s for 8000 outputs, 0.02 s for 1000)
    from dataclasses import replace

    from cosim.master import check_system, read_fmu_info
    from cosim.system import load_system

    info = read_fmu_info(c_fmi3_fmu)
    y = info.variables["y"]
    variables = _CountingVariables(info.variables)
    variables.update({f"o{i}": replace(y, name=f"o{i}") for i in range(3000)})
    p = tmp_path / "wide.toml"
    p.write_text(f'[simulation]\nstep_size_s = 0.001\nstop_time_s = 0.01\n'
                 f'[components.integ]\nfmu = "{c_fmi3_fmu.as_posix()}"\n', encoding="utf-8")
    plan = check_system(load_system(p), {"integ": replace(info, variables=variables)})
    assert len(plan.signals) == 3004
    assert variables.passes <= 5


RUNS = """
import sys
from cosim.errors import CosimRuntimeError, CosimValueError
from cosim.master import run_system

ok = failed = 0
for i in range(30):
    path = sys.argv[1] if i % 3 else sys.argv[2]  # every third one fails (fmi3Fatal)
    try:
        run_system(path, progress=False)
        ok += 1
    except CosimRuntimeError:
        failed += 1
print(ok, failed)
"""


def test_thirty_runs_in_one_process_then_a_clean_exit(c_oscillator_fmu, c_fmi3_fmu, tmp_path):
    good = _loop(tmp_path, c_oscillator_fmu, c_fmi3_fmu)
    fatal = tmp_path / "fatal.toml"
    fatal.write_text(good.read_text().replace("y0 = 1.0", "y0 = 1.0, fail_mode = 6, "
                                                          "fail_at_s = 0.005"), encoding="utf-8")
    script = tmp_path / "runs.py"
    script.write_text(RUNS, encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script), str(good), str(fatal)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["20", "10"]
