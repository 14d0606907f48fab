"""Parsing and validation of the TOML system file (no FMUs needed)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cosim.errors import CosimValueError
from cosim.system import (
    FaultConfig,
    LatencyMetric,
    TrackingMetric,
    load_system,
    parse_system,
    seconds_to_ns,
)

BASE = """
[simulation]
step_size_s = 0.001
stop_time_s = 1.0
[components.a]
fmu = "fmus/A.fmu"
step_size_s = 0.005
start = { k = 2.0, n = 3, flag = true }
[components.b]
fmu = "/abs/B.fmu"
[[connections]]
from = "a.y"
to = "b.u"
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "sys" / "system.toml"
    p.parent.mkdir(exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


def test_parse_full_file_relative_paths_and_multiples(tmp_path):
    text = BASE + """
[record]
signals = ["a.y", "b.y"]
interval_s = 0.002
[metrics.err]
kind = "tracking"
actual = "b.y"
reference = "a.y"
start_s = 0.5
[metrics.lat]
kind = "latency"
input = "a.y"
output = "b.y"
threshold = 0.1
[[faults]]
signal = "a.y"
kind = "dropout"
start_s = 0.2
end_s = 0.4
mode = "hold"
"""
    s = load_system(_write(tmp_path, text))
    a, b = s.components
    assert a.fmu_path == (tmp_path / "sys" / "fmus" / "A.fmu").resolve()
    assert b.fmu_path == Path("/abs/B.fmu")
    assert a.step_multiple == 5 and b.step_multiple == 1
    assert dict(a.start) == {"k": 2.0, "n": 3, "flag": True}
    assert s.simulation.step_ns == 1_000_000 and s.simulation.n_steps == 1000
    assert s.simulation.algorithm == "gauss-seidel"
    assert s.connections[0].source_component == "a" and s.connections[0].target_variable == "u"
    assert s.record.signals == ("a.y", "b.y") and s.record.interval_multiple == 2
    assert s.metrics == (TrackingMetric("err", "b.y", "a.y", 0.5),
                         LatencyMetric("lat", "a.y", "b.y", 0.1, 0.0))
    assert s.faults == (FaultConfig("a.y", "dropout", 0.2, 0.4, {"mode": "hold"}),)
    with pytest.raises(TypeError):
        s.components[0].start["k"] = 1.0  # frozen mapping


def test_fault_defaults_open_window(tmp_path):
    s = load_system(_write(tmp_path, BASE + '[[faults]]\nsignal = "b"\nkind = "can_latency"\n'
                                           "latency_s = 0.01\n"))
    f = s.faults[0]
    assert f.start_s == 0.0 and math.isinf(f.end_s) and f.settings["latency_s"] == 0.01


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (("step_size_s = 0.005", "step_size_s = 0.0025"), "integer multiple of the base step"),
        (("step_size_s = 0.005", "step_size_s = 0.0015"), "integer multiple of the base step"),
        (("stop_time_s = 1.0", "stop_time_s = 1.0005"), "whole number of base steps"),
        (("stop_time_s = 1.0", "stop_time_s = -1.0"), "expected > 0"),
        (('to = "b.u"', 'to = "c.u"'), r"unknown component 'c'.*\['a', 'b'\]"),
        (('to = "b.u"', 'to = "bu"'), "expected 'component.variable'"),
        (('fmu = "/abs/B.fmu"', 'fmu = "/abs/B.fmu"\ncolour = 3'), r"unknown keys \['colour'\]"),
        (("stop_time_s = 1.0", 'stop_time_s = 1.0\nalgorithm = "newton"'), "algorithm"),
        (("step_size_s = 0.001", "step_size_s = 1e-10"), "whole number of nanoseconds"),
    ],
)
def test_invalid_files_are_rejected_with_clear_messages(tmp_path, change, match):
    text = BASE.replace(*change, 1)
    assert text != BASE
    with pytest.raises(CosimValueError, match=match):
        load_system(_write(tmp_path, text))


def test_input_fed_twice_is_rejected(tmp_path):
    with pytest.raises(CosimValueError, match="fed twice"):
        load_system(_write(tmp_path, BASE + '[[connections]]\nfrom = "a.z"\nto = "b.u"\n'))


def test_bad_metric_kind_and_missing_keys(tmp_path):
    with pytest.raises(CosimValueError, match="metrics.m.kind"):
        load_system(_write(tmp_path, BASE + '[metrics.m]\nkind = "psd"\n'))
    with pytest.raises(CosimValueError, match="metrics.m.reference: missing"):
        load_system(_write(tmp_path, BASE + '[metrics.m]\nkind = "tracking"\nactual = "b.y"\n'))


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_system(tmp_path / "nope.toml")
    with pytest.raises(CosimValueError, match="not valid TOML"):
        load_system(_write(tmp_path, "[simulation\n"))


def test_seconds_to_ns_exact():
    assert seconds_to_ns(0.001, "x") == 1_000_000
    assert seconds_to_ns(3600.0, "x") == 3_600_000_000_000
    assert seconds_to_ns(0.0025, "x") == 2_500_000
    with pytest.raises(CosimValueError, match="number of seconds"):
        seconds_to_ns("1", "x")


def test_with_stop_time_and_algorithm_copy():
    s = parse_system({"simulation": {"step_size_s": 0.01, "stop_time_s": 1.0},
                      "components": {"a": {"fmu": "a.fmu"}}}, base_dir="/x")
    s2 = s.with_stop_time(2.0).with_algorithm("jacobi")
    assert s2.simulation.n_steps == 200 and s2.simulation.algorithm == "jacobi"
    assert s.simulation.n_steps == 100
    with pytest.raises(CosimValueError, match="no components"):
        parse_system({"simulation": {"step_size_s": 0.01, "stop_time_s": 1.0}})
