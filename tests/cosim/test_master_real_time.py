"""Runs paced to the wall clock (``real_time_factor``): pacing, deadline accounting, results.

Only lower bounds of wall time are asserted (a paced step never starts early); how late steps
are on a loaded machine is measured, not tested.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import CosimValueError
from cosim.master import run_system
from cosim.pacing import deadline_stats
from cosim.system import SimulationConfig, load_system

SYS = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.3
{extra}
[components.src]
fmu = "{source}"
start = {{ step_time_s = 0.1, ramp_per_s = 2.0 }}
[components.dly]
fmu = "{delay}"
start = {{ delay_steps = 5 }}
[[connections]]
from = "src.y"
to = "dly.u"
[record]
signals = ["src.y", "dly.y"]
"""


def _system(write_system, extra: str = ""):
    return write_system(SYS.format(extra=extra, source="{source}", delay="{delay}"))


@pytest.mark.fmu
def test_a_paced_run_is_not_faster_than_its_factor_and_gives_the_unpaced_results(
        write_system, tmp_path):
    path = _system(write_system)
    free = run_system(path, out_dir=tmp_path / "free", progress=False)
    assert free.metrics["real_time"] is None and free.step_lateness_s is None
    assert not (tmp_path / "free" / "deadlines.csv").exists()
    for factor in (1.0, 4.0):
        paced = run_system(path, progress=False, real_time_factor=factor)
        np.testing.assert_array_equal(paced.values, free.values)
        m = paced.metrics
        # step k starts no earlier than k * h / factor after the loop's start
        assert m["wall_time_s"] >= 0.299 / factor
        rt = m["real_time"]
        assert rt["target_factor"] == factor and rt["n_steps"] == 300
        assert 0 <= rt["missed"] <= 300 and rt["late_runs"] <= rt["missed"]
        assert rt["lateness_us"]["p50"] <= rt["lateness_us"]["p99"] <= rt["lateness_us"]["max"]
        assert paced.step_lateness_s.shape == (300,)
        assert paced.step_lateness_s.max() * 1e6 == pytest.approx(rt["lateness_us"]["max"])
        assert int((paced.step_lateness_s > 0).sum()) == rt["missed"]
        # waiting for the wall clock is not counted as the master's own work
        assert m["master_overhead"] < m["wall_time_s"] / m["fmu_call_time_s"]


@pytest.mark.fmu
def test_a_stalled_step_is_late_and_the_steps_after_it_catch_up(write_system):
    def stall(k, t_s, value):
        if k == 100:
            time.sleep(0.03)
        return value

    path = _system(write_system, "real_time_factor = 1")
    res = run_system(path, progress=False, transforms={"src.y": [stall]})
    rt = res.metrics["real_time"]
    # step 100 starts at >= 100 ms, ends >= 30 ms later, and was due at 101 ms
    assert rt["missed"] >= 1 and rt["lateness_us"]["max"] >= 29_000
    worst = rt["worst_late_runs"][0]
    assert worst["start_s"] <= 0.1 <= worst["start_s"] + worst["steps"] * 0.001
    assert worst["max_lateness_us"] == rt["lateness_us"]["max"]
    assert res.metrics["wall_time_s"] >= 0.299
    np.testing.assert_array_equal(res.values, run_system(path, progress=False,
                                                         real_time_factor=None).values)


def test_deadline_statistics_of_known_lateness():
    lat_ns = np.array([-500, 2_000, 3_000, -1, -2, 40_000, -3, 1_000], dtype=np.int64)
    st = deadline_stats(lat_ns, 0.001, 1.0)
    assert st["missed"] == 4 and st["missed_share"] == 0.5
    assert st["late_runs"] == 3 and st["longest_late_run_steps"] == 2
    assert st["lateness_us"]["max"] == 40.0 and st["worst_step_time_s"] == pytest.approx(0.005)
    assert [(r["start_s"], r["steps"], r["max_lateness_us"]) for r in st["worst_late_runs"]] == [
        (pytest.approx(0.005), 1, 40.0), (pytest.approx(0.001), 2, 3.0),
        (pytest.approx(0.007), 1, 1.0)]
    on_time = deadline_stats(np.full(10, -100), 0.001, 2.0)
    assert on_time["missed"] == 0 and on_time["late_runs"] == 0
    assert on_time["worst_late_runs"] == [] and on_time["longest_late_run_steps"] == 0


@pytest.mark.parametrize("bad", [0, -1.0, math.nan, math.inf, True, "1", 1e4])
def test_real_time_factor_is_validated(bad):
    with pytest.raises(CosimValueError, match="real_time_factor"):
        SimulationConfig(step_size_s=0.001, stop_time_s=1.0, real_time_factor=bad)


@pytest.mark.fmu
def test_the_system_file_and_the_cli_set_the_factor(write_system, tmp_path, capsys):
    path = _system(write_system, "real_time_factor = 2")
    assert load_system(path).simulation.real_time_factor == 2.0
    assert load_system(path).with_stop_time(0.1).simulation.real_time_factor == 2.0
    out = tmp_path / "run"
    assert main(["run", "--system", str(_system(write_system)), "--out", str(out),
                 "--real-time"]) == 0
    assert "paced at 1x real time" in capsys.readouterr().out
    rt = json.loads((out / "metrics.json").read_text())["real_time"]
    assert rt["n_steps"] == 300
    rows = (out / "deadlines.csv").read_text().splitlines()
    assert rows[0] == "time_s,step_lateness_s" and len(rows) == 301
    assert rows[1].startswith("0,") and rows[-1].startswith("0.299,")
    late = [float(r.split(",")[1]) for r in rows[1:]]
    assert sum(v > 0 for v in late) == rt["missed"]
    assert max(late) * 1e6 == pytest.approx(rt["lateness_us"]["max"])
    with pytest.raises(SystemExit):
        main(["run", "--system", str(path), "--out", str(out), "--real-time", "0"])
    assert "expected a factor in (0, 1000]" in capsys.readouterr().err


@pytest.mark.fmu
def test_the_collector_is_unfrozen_after_a_run_also_a_failed_one(write_system):
    import gc

    path = _system(write_system)
    run_system(path, progress=False)
    assert gc.get_freeze_count() == 0

    def broken(k, t_s, value):
        if k == 50:
            raise RuntimeError("transform failed")
        return value

    with pytest.raises(RuntimeError, match="transform failed"):
        run_system(path, progress=False, transforms={"src.y": [broken]}, real_time_factor=4.0)
    assert gc.get_freeze_count() == 0


@pytest.mark.fmu
def test_the_real_time_benchmark_scores_chunk_boundaries_apart_and_plots(write_system,
                                                                         tmp_path):
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_real_time.py"
    bench = runpy.run_path(str(script), run_name="bench")
    out = tmp_path / "rt.json"
    assert bench["main"](["--system", str(_system(write_system)), "--stop-time", "0.3",
                          "--repeats", "1", "--factor", "2", "--out", str(out)]) == 0
    run = json.loads(out.read_text())["runs"][0]
    # 0 .. 0.1 s is within -5 .. +100 ms of the whole second 0; 0.1 .. 0.3 s is not
    assert run["chunk_window"]["n_steps"] == 100 and run["elsewhere"]["n_steps"] == 200
    assert run["real_time"]["target_factor"] == 2.0 and run["step_size_s"] == 0.001
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
