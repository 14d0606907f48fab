"""System-file mistakes refused before a run, one line each: 32-bit Integer start values, a
metric's misspelt signal named by the metric, a metric that starts at or after the stop time,
a file that is not UTF-8; `run --out` that is a file refused before the simulation."""

from __future__ import annotations

import json

import pytest

from cosim.cli import main
from cosim.errors import CosimValueError
from cosim.master import run_system
from cosim.system import load_system

pytestmark = pytest.mark.fmu

SYS = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.3
[components.src]
fmu = "{source}"
start = { step_time_s = 0.1 }
[components.dly]
fmu = "{delay}"
start = { delay_steps = DELAY }
[[connections]]
from = "src.y"
to = "dly.u"
[record]
signals = ["src.y", "dly.y"]
[metrics.err]
kind = "tracking"
actual = "ACTUAL"
reference = "src.y"
start_s = START
"""


def _sys(write_system, delay="5", actual="dly.y", start="0.2"):
    return write_system(SYS.replace("DELAY", delay).replace("ACTUAL", actual)
                        .replace("START", start))


@pytest.mark.parametrize("value", ["4294967300", "2147483648", "-2147483649", "-99999999999"])
def test_integer_start_values_out_of_32_bits_are_refused(write_system, value):
    with pytest.raises(CosimValueError, match=r"components\.dly\.start\.delay_steps: Integer "
                       r"variable \(FMI 2\.0: 32 bits\) expects an integer in "
                       rf"\[-2147483648, 2147483647\], got {value}"):
        run_system(_sys(write_system, delay=value), progress=False)


def test_the_32_bit_limits_themselves_pass_the_check(write_system, cosim_fmus):
    from cosim.master import check_system, read_fmu_info

    system = load_system(_sys(write_system, delay="2147483647"))
    infos = {c.name: read_fmu_info(c.fmu_path) for c in system.components}
    plan = check_system(system, infos)
    assert plan.start_values["dly"]["delay_steps"] == 2147483647


def test_a_misspelt_metric_signal_is_named_by_its_metric(write_system, tmp_path, capsys):
    path = _sys(write_system, actual="dly.yy")
    assert main(["run", "--system", str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "metrics.err.actual (dly): unknown variable 'yy'" in err
    assert "record.signals" not in err


@pytest.mark.parametrize("start, needle", [
    ("0.3", "metrics.err: start_s = 0.3 s is at or after the stop time 0.3 s"),
    ("50.0", "metrics.err: start_s = 50 s is at or after the stop time 0.3 s"),
    ("inf", "metrics.err.start_s: expected a finite number of seconds >= 0, got inf"),
])
def test_a_metric_without_samples_in_the_file_is_refused(write_system, start, needle):
    with pytest.raises(CosimValueError, match=needle):
        load_system(_sys(write_system, start=start))


def test_a_shorter_stop_time_that_empties_a_metric_is_warned(write_system, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--system", str(_sys(write_system)), "--out", str(out),
                 "--stop-time", "0.1", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "warning: metrics.err: start_s = 0.2 s is at or after the stop time 0.1 s" in err
    m = json.loads((out / "metrics.json").read_text())
    assert any("metrics.err: start_s = 0.2 s" in n for n in m["notes"])
    assert m["metrics"]["err"]["n"] == 0 and m["metrics"]["err"]["rmse"] is None


def test_a_system_file_that_is_not_utf8_is_named(write_system, tmp_path, capsys):
    path = _sys(write_system)
    path.write_bytes(path.read_bytes() + b"\n# \xff\xfe\n")
    assert main(["run", "--system", str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: not UTF-8 text" in err and "0xff" in err and "Traceback" not in err


def test_run_refuses_an_output_file_before_simulating(write_system, tmp_path, capsys,
                                                     monkeypatch):
    import cosim.master as master

    a_file = tmp_path / "afile.txt"
    a_file.write_text("x")

    def no_run(*args, **kwargs):  # the simulation must not start
        raise AssertionError("the run started")

    monkeypatch.setattr(master, "_run", no_run)
    assert main(["run", "--system", str(_sys(write_system)), "--out", str(a_file)]) == 2
    assert "expected a folder, but it is an existing file" in capsys.readouterr().err
    with pytest.raises(CosimValueError, match="out_dir .*existing file"):
        run_system(_sys(write_system), out_dir=a_file, progress=False)
