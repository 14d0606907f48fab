"""Campaign spec mistakes are refused before anything is created or run, one line each:
non-boolean include_nominal, a boolean stop time, empty grid lists, --workers < 1, and every
mistake the master would find in a scenario (fault signal or setting, unknown parameter, a
string for an Integer, a stop time that is not a whole number of steps), with --list too."""

from __future__ import annotations

import re
import time

import pytest
from campaign_texts import SOURCE_DELAY_SYSTEM

from cosim.campaign import load_campaign, run_campaign
from cosim.cli import main
from cosim.errors import CosimValueError

pytestmark = pytest.mark.fmu

SYS = SOURCE_DELAY_SYSTEM

HEAD = 'system = "system.toml"\nstop_time_s = 0.5\n'
FAULT = '{ signal = "src.y", kind = "bias", offset = 0.5, start_s = 0.2 }'


def _spec(write_system, tmp_path, text):
    write_system(SYS)
    p = tmp_path / "campaign.toml"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize("text, needle", [
    (HEAD + f'include_nominal = "false"\n[grid]\nfaults = [{FAULT}]\n',
     "include_nominal: expected true or false, got 'false'"),
    (HEAD + f'include_nominal = 0\n[grid]\nfaults = [{FAULT}]\n',
     "include_nominal: expected true or false, got 0"),
    ('system = "system.toml"\nstop_time_s = true\n', "stop_time_s: expected a finite number"),
    ('system = "system.toml"\nstop_time_s = inf\n', "stop_time_s: expected a finite number"),
    (HEAD + f"[grid]\nseverities = []\nfaults = [{FAULT}]\n",
     "grid.severities: expected a non-empty list, got []"),
    (HEAD + f"[grid]\nseverities = [inf]\nfaults = [{FAULT}]\n", "expected finite numbers"),
    (HEAD + '[grid]\nfaults = [{ signals = [], kind = "bias", offset = 1.0 }]\n',
     "grid.faults[0].signals: expected a non-empty list"),
    (HEAD + '[grid]\n[grid.parameters]\n"src.amplitude" = []\n',
     "grid.parameters.src.amplitude: expected a non-empty list"),
    (HEAD + "[grid]\nsubjects = []\n", "grid.subjects: expected a non-empty list"),
    (HEAD + "[grid]\nspeeds_mps = [-1.0]\n", "speeds_mps: expected finite walking speeds"),
])
def test_spec_fields_of_the_wrong_kind_are_refused(write_system, tmp_path, text, needle):
    with pytest.raises(CosimValueError, match=re.escape(needle)):
        load_campaign(_spec(write_system, tmp_path, text))


@pytest.mark.parametrize("text, needle", [
    (HEAD + '[grid]\nfaults = [{ signal = "src.yy", kind = "bias", offset = 0.5 }]\n',
     "faults[0].signal: unknown signal 'src.yy'"),
    (HEAD + '[grid]\nfaults = [{ signal = "src.y", kind = "bias", offest = 0.5 }]\n',
     "unknown settings ['offest']"),
    (HEAD + '[grid]\n[grid.parameters]\n"src.amplitud" = [1.0, 2.0]\n',
     "components.src.start.amplitud (src): unknown variable 'amplitud'"),
    (HEAD + '[grid]\n[grid.parameters]\n"dly.delay_steps" = ["abc"]\n',
     "Integer variable expects an integer, got 'abc'"),
    (HEAD + '[grid]\n[grid.parameters]\n"dly.delay_steps" = [4294967300]\n',
     "(FMI 2.0: 32 bits)"),
    ('system = "system.toml"\nstop_time_s = 0.005\n',
     "0.005 s is not a whole number of base steps"),
    ('system = "system.toml"\nstop_time_s = 0.1\n',
     "metrics.tracking: start_s = 0.1 s is at or after the stop time 0.1 s"),
])
def test_scenario_mistakes_are_refused_before_anything_runs(write_system, tmp_path, capsys,
                                                            text, needle):
    spec = _spec(write_system, tmp_path, text)
    out = tmp_path / "out"
    assert main(["campaign", "--spec", str(spec), "--out", str(out), "--list"]) == 2
    err = capsys.readouterr().err
    assert needle in err and f"{spec}: scenario " in err and "Traceback" not in err
    assert main(["campaign", "--spec", str(spec), "--out", str(out), "--quiet"]) == 2
    assert needle in capsys.readouterr().err
    with pytest.raises(CosimValueError, match="scenario [0-9a-f]{12} "):
        run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert not out.exists()


def test_a_good_spec_lists_its_scenarios(write_system, tmp_path, capsys):
    spec = _spec(write_system, tmp_path, HEAD + f"[grid]\nfaults = [{FAULT}]\n")
    assert main(["campaign", "--spec", str(spec), "--out", str(tmp_path / "o"), "--list"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2  # nominal + the bias
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("workers", ["0", "-1"])
def test_workers_below_one_are_refused_before_anything_is_created(write_system, tmp_path,
                                                                  capsys, workers):
    spec = _spec(write_system, tmp_path, HEAD + f"[grid]\nfaults = [{FAULT}]\n")
    out = tmp_path / "out"
    assert main(["campaign", "--spec", str(spec), "--out", str(out), "--workers", workers]) == 2
    assert f"--workers: expected >= 1 worker processes, got {workers}" in capsys.readouterr().err
    with pytest.raises(CosimValueError, match="workers: expected an integer >= 1, got 0"):
        run_campaign(spec, out, workers=0, processes=False, progress=False)
    assert not out.exists()


def test_a_spec_that_is_not_utf8_is_named(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_bytes(b'system = "s.toml"\n# \xff\n')
    assert main(["campaign", "--spec", str(p), "--out", str(tmp_path / "o"), "--list"]) == 2
    err = capsys.readouterr().err
    assert f"{p}: not UTF-8 text" in err and "0xff" in err


def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(write_system, tmp_path, capsys):
    spec = _spec(write_system, tmp_path, HEAD + f"[grid]\nfaults = [{FAULT}]\n")
    out = tmp_path / "o"
    t0 = time.perf_counter()
    code = main(["campaign", "--spec", str(spec), "--out", str(out),
                 "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "0.5", "--quiet"])
    waited_s = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "cannot connect to the dask scheduler at 'tcp://127.0.0.1:1' within 0.5 s" in err
    assert waited_s < 20.0  # dask's own default would wait 30 s
    assert not out.exists()


@pytest.mark.parametrize("timeout", [0, -1.0, float("nan"), float("inf"), True, "5"])
def test_a_connect_timeout_that_is_not_a_positive_time_is_refused(write_system, tmp_path,
                                                                  timeout):
    spec = _spec(write_system, tmp_path, HEAD + f"[grid]\nfaults = [{FAULT}]\n")
    with pytest.raises(CosimValueError, match="connect_timeout_s: expected a finite number"):
        run_campaign(spec, tmp_path / "o", scheduler="tcp://127.0.0.1:1", progress=False,
                     connect_timeout_s=timeout)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("grid, needle", [
    ("subjects = [3, -1]",
     "components.gait.start.subject_seed: expected a value in [0, 2147483647] (the variable's "
     "declared range, from the FMU's model description), got -1"),
    ('faults = [{ signal = "act", kind = "can_latency", latency_s = 20.0 }]',
     "act.can_latency_s (the value a [[faults]] entry sets): expected a value in [0.0, 10.0]"),
    ('[grid.parameters]\n"act.can_loss_probability" = [0.1, 1.5]',
     "components.act.start.can_loss_probability: expected a value in [0.0, "
     "0.9999999999999999]"),
])
def test_start_values_outside_declared_ranges_are_refused_before_a_worker_starts(
        write_plant_system, tmp_path, capsys, grid, needle):
    """The FMUs' declared ranges (their model descriptions' min/max) are checked on the
    client for every scenario: a subject, a fault's parameter override, a grid value."""
    write_plant_system()
    spec = tmp_path / "campaign.toml"
    spec.write_text(f"{HEAD}[grid]\n{grid}\n", encoding="utf-8")
    out = tmp_path / "out"
    assert main(["campaign", "--spec", str(spec), "--out", str(out), "--list"]) == 2
    err = capsys.readouterr().err
    assert needle in err and f"{spec}: scenario " in err and "Traceback" not in err
    with pytest.raises(CosimValueError, match="scenario [0-9a-f]{12} "):
        run_campaign(spec, out, workers=1, processes=False, progress=False)
    assert not out.exists()
