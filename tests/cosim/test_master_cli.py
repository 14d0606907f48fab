"""``pipcosim run`` end to end on the test FMUs."""

from __future__ import annotations

import csv
import json

import pytest

from cosim.cli import main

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
start = { delay_steps = 5 }
[[connections]]
from = "src.y"
to = "dly.u"
[record]
signals = ["src.y", "dly.y"]
[metrics.lag]
kind = "latency"
input = "src.y"
output = "dly.y"
threshold = 0.5
[metrics.err]
kind = "tracking"
actual = "dly.y"
reference = "src.y"
start_s = 0.2
"""


def test_run_writes_results_and_metrics_and_prints_table(write_system, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--system", str(write_system(SYS)), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "real-time factor" in text and "lag: latency 5.000 ms" in text
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time_s", "src.y", "dly.y"] and len(rows) == 302
    assert rows[101][:2] == ["0.1", "1.0"] and rows[-1][0] == "0.3"
    m = json.loads((out / "metrics.json").read_text())
    assert m["metrics"]["lag"]["latency_s"] == pytest.approx(0.005, abs=1e-12)
    assert m["metrics"]["err"]["rmse"] == 0.0 and m["metrics"]["err"]["n"] == 101
    for comp in ("src", "dly"):
        d = m["components"][comp]["do_step"]
        assert d["n_calls"] == 300 and 0 < d["p50_us"] <= d["p99_us"] <= d["max_us"]
    assert m["real_time_factor"] > 0 and m["master_overhead"] >= 1.0


def test_run_stop_time_override_and_bad_name_exit_code(write_system, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--system", str(write_system(SYS)), "--out", str(out),
                 "--stop-time", "0.05", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert len((out / "results.csv").read_text().splitlines()) == 52
    bad = write_system(SYS.replace('to = "dly.u"', 'to = "dly.v"'), name="bad.toml")
    assert main(["run", "--system", str(bad), "--out", str(out)]) == 2
    assert "unknown variable 'v'" in capsys.readouterr().err


def test_run_plot_draws_the_tracking_metric_and_every_recorded_signal(write_system, tmp_path,
                                                                      capsys):
    from matplotlib import image

    out = tmp_path / "run"
    assert main(["run", "--system", str(write_system(SYS)), "--out", str(out), "--plot"]) == 0
    assert f"and {out / 'results.png'}" in capsys.readouterr().out
    png = image.imread(out / "results.png")
    # one panel for the tracking metric, one per recorded signal: 3 panels at 1.5 in each
    assert png.shape[0] == round((1.6 + 1.5 * 3) * 110) and png.shape[1] == 1100
    assert png[..., :3].std() > 0.05  # something is drawn
    assert not (tmp_path / "quiet" / "results.png").exists()
    assert main(["run", "--system", str(write_system(SYS)), "--out", str(tmp_path / "quiet"),
                 "--quiet"]) == 0
    assert not (tmp_path / "quiet" / "results.png").exists()  # only when asked
