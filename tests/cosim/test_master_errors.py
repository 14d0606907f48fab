"""Name validation before the run, FMU failures, cleanup, and the connection-transform hook."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import cosim.master as master
from cosim.errors import CosimRuntimeError, CosimValueError
from cosim.master import run_system

pytestmark = pytest.mark.fmu

SYS = """
[simulation]
step_size_s = 0.01
stop_time_s = 0.1
[components.src]
fmu = "{source}"
start = { amplitude = 2.0, step_time_s = 0.0 }
[components.dly]
fmu = "{delay}"
[components.cnt]
fmu = "{counter}"
[[connections]]
from = "src.y"
to = "dly.u"
[[connections]]
from = "dly.y"
to = "cnt.u"
"""


@pytest.fixture
def closed(monkeypatch):
    """Names of instances whose close() (terminate + freeInstance) ran."""
    names: list[str] = []
    original = master._Instance.close

    def close(self):
        names.append(self.name)
        return original(self)

    monkeypatch.setattr(master._Instance, "close", close)
    return names


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (("amplitude = 2.0", "amplitud = 2.0"),
         r"unknown variable 'amplitud'; did you mean \['amplitude'"),
        (('to = "dly.u"', 'to = "dly.uu"'), r"unknown variable 'uu'.*did you mean \['u'"),
        (('from = "src.y"', 'from = "src.step_time_s"'), "causality 'parameter', expected output"),
        (('to = "cnt.u"', 'to = "dly.u_int"'), r"types differ.*Real -> Integer"),
        (("amplitude = 2.0", "amplitude = true"), "Real variable expects a number"),
        (("amplitude = 2.0", "y = 1.0"), "only parameters and inputs take start values"),
    ],
)
def test_bad_names_and_types_rejected_before_any_fmu_is_instantiated(
        write_system, closed, change, match):
    text = SYS.replace(*change, 1)
    assert text != SYS
    with pytest.raises(CosimValueError, match=match):
        run_system(write_system(text), progress=False)
    assert closed == []  # nothing was instantiated


def test_unknown_recorded_signal_lists_valid_names(write_system):
    path = write_system(SYS + '[record]\nsignals = ["cnt.callz"]\n')
    with pytest.raises(CosimValueError, match=r"'callz'; did you mean \['calls'\].*'gaps'"):
        run_system(path, progress=False)


def test_failing_dostep_names_component_function_time_and_log_and_frees_all(
        write_system, closed, tmp_path):
    path = write_system(SYS.replace('fmu = "{counter}"', 'fmu = "{counter}"\n'
                                    "start = { fail_at_s = 0.05 }"))
    with pytest.raises(CosimRuntimeError,
                       match=r"component 'cnt': fmi2DoStep failed at t=0\.05 s.*"
                             r"counter refuses to step at t=0\.05") as err:
        run_system(path, out_dir=tmp_path / "out", progress=False)
    # pythonfmu sets fmi2Terminated on every failed step: the logged error tells a failure
    # from an FMU ending the simulation (tests/cosim/test_master_c_fmu.py)
    assert "it logged an error: the step failed) with status 2 (discard)" in str(err.value)
    assert sorted(closed) == ["cnt", "dly", "src"]
    assert not (tmp_path / "out" / "results.csv").exists()


def test_failure_during_setup_still_frees_instantiated_fmus(write_system, closed, monkeypatch):
    original = master._Instance.set_start

    def set_start(self, values):
        if self.name == "dly":
            raise CosimRuntimeError("component 'dly': injected failure")
        return original(self, values)

    monkeypatch.setattr(master._Instance, "set_start", set_start)
    with pytest.raises(CosimRuntimeError, match="injected failure"):
        run_system(write_system(SYS), progress=False)
    assert sorted(closed) == ["cnt", "dly", "src"]


def test_connection_transforms_are_applied_between_get_and_set(write_system):
    seen = []

    def offset(k, t_s, value):
        seen.append((k, t_s))
        return value + 10.0 if t_s >= 0.05 - 1e-12 else value

    path = write_system(SYS)
    r = run_system(path, progress=False, transforms={"src.y": [offset]})
    # dly (delay 0, GS) outputs the transformed input; the source's own output is clean
    assert np.all(r["src.y"][1:] == 2.0)
    np.testing.assert_allclose(r["dly.y"][1:], np.where(r.time_s[1:] > 0.05, 12.0, 2.0))
    # once in the initialisation pass, then once per step with the communication point
    assert seen == [(0, 0.0)] + [(k, k * 10_000_000 / 1e9) for k in range(10)]
    with pytest.raises(CosimValueError, match="feed no connection"):
        run_system(path, progress=False, transforms={"cnt.calls": [offset]})


def test_missing_fmu_file(write_system):
    with pytest.raises(FileNotFoundError, match="FMU not found"):
        run_system(write_system(SYS.replace("{counter}", "/nonexistent/X.fmu")),
                   progress=False)


FATAL_SYS = """
[simulation]
step_size_s = 0.01
stop_time_s = 1.0
[components.src]
fmu = "{source}"
[components.bad]
fmu = "{fatal}"
[record]
signals = ["src.y", "bad.y"]
"""


def test_an_fmu_that_returned_fatal_is_not_called_again(write_system, monkeypatch):
    """FMI 2.0: after fmi2Fatal no other function may be called; the others are freed."""
    calls: list[tuple[str, str]] = []
    original = master._Instance.close

    def close(self):
        fmu = self.fmu
        for fn in ("terminate", "freeInstance", "freeLibrary"):
            orig = getattr(fmu, fn)
            monkeypatch.setattr(fmu, fn, lambda orig=orig, fn=fn: (
                calls.append((self.name, fn)), orig())[1])
        return original(self)

    monkeypatch.setattr(master._Instance, "close", close)
    with pytest.raises(CosimRuntimeError, match=r"(?s)component 'bad': "
                       r"fmi2ExitInitializationMode failed.*status 4 \(fatal\)"
                       r".*broken on purpose"):
        run_system(write_system(FATAL_SYS), progress=False)
    assert [c for c in calls if c[0] == "bad"] == []
    assert ("src", "freeInstance") in calls


def test_a_process_whose_fmu_returned_fatal_exits_cleanly(write_system, tmp_path):
    """Terminating and freeing the pythonfmu FMU after its fmi2Fatal made the process crash
    (segmentation fault) in 5 of 6 runs."""
    path = write_system(FATAL_SYS)
    script = tmp_path / "run.py"
    script.write_text(
        "import gc\nfrom cosim.errors import CosimRuntimeError\n"
        "from cosim.master import run_system\n"
        f"try:\n    run_system({str(path)!r}, progress=False)\n"
        "except CosimRuntimeError as exc:\n    print('refused:', 'fatal' in str(exc))\n"
        "gc.collect()\n", encoding="utf-8")
    for _ in range(2):
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "refused: True" in proc.stdout
