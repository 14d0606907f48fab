"""Timing semantics of the master on small pythonfmu test FMUs.

Rule (documented in cosim.master): the sink sees a step exactly ``delay_steps`` plus one
communication step per connection that is *not* served in Gauss-Seidel order; in Gauss-Seidel
order a forward connection adds zero steps, in Jacobi every connection adds one.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from cosim.master import run_system
from cosim.results import format_time_s

pytestmark = pytest.mark.fmu

CHAIN = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.2
algorithm = "{algorithm}"
[components.sink]
fmu = "{delay}"
[components.can]
fmu = "{delay}"
start = {{ delay_steps = {d} }}
[components.sensor]
fmu = "{source}"
start = {{ step_time_s = 0.1, amplitude = 2.0 }}
[[connections]]
from = "can.y"
to = "sink.u"
[[connections]]
from = "sensor.y"
to = "can.u"
[[connections]]
from = "can.y_int"
to = "sink.u_int"
[[connections]]
from = "sensor.y_int"
to = "can.u_int"
[[connections]]
from = "can.y_bool"
to = "sink.u_bool"
[[connections]]
from = "sensor.y_bool"
to = "can.u_bool"
[metrics.latency]
kind = "latency"
input = "sensor.y"
output = "sink.y"
threshold = 0.5
"""


def _first_row(x: np.ndarray, thr: float = 0.5) -> int:
    return int(np.flatnonzero(np.abs(x - x[0]) > thr)[0])


@pytest.mark.parametrize("d", [0, 3])
@pytest.mark.parametrize(("algorithm", "per_connection"), [("gauss-seidel", 0), ("jacobi", 1)])
def test_step_reaches_sink_after_exactly_delay_plus_communication_steps(
        write_system, d, algorithm, per_connection):
    path = write_system(CHAIN.replace("{algorithm}", algorithm).replace("{d}", str(d))
                        .replace("{{", "{").replace("}}", "}"))
    r = run_system(path, progress=False)
    if algorithm == "gauss-seidel":
        # file order is sink, can, sensor; the connections force the reverse
        assert r.plan.order == ("sensor", "can", "sink")
    k_step = _first_row(r["sensor.y"])
    assert k_step == 100 and r.time_s[k_step] == 0.1
    expected = k_step + d + 2 * per_connection  # two connections on the path
    assert _first_row(r["sink.y"]) == expected
    # Integer channel: sensor.y_int counts the source's doStep calls (value k at row k)
    k = np.arange(len(r.time_s))
    lag = d + 2 * per_connection
    sink_int = r["sink.y_int"]
    np.testing.assert_array_equal(sink_int[lag + 1:], k[1:len(k) - lag])  # = row - lag
    assert _first_row(r["sink.y_bool"]) == expected
    lat = r.metrics["metrics"]["latency"]
    assert lat["latency_rows"] == d + 2 * per_connection
    assert lat["latency_s"] == pytest.approx((d + 2 * per_connection) * 1e-3, abs=1e-12)


CYCLE = """
[simulation]
step_size_s = 0.01
stop_time_s = 0.1
[components.{first}]
fmu = "{first_fmu}"
[components.{second}]
fmu = "{second_fmu}"
[[connections]]
from = "cnt.calls"
to = "a.u_int"
[[connections]]
from = "a.y"
to = "cnt.u"
"""


@pytest.mark.parametrize(("first", "second", "broken", "lag"),
                         [("a", "cnt", "cnt.calls->a.u_int", 1),
                          ("cnt", "a", "a.y->cnt.u", 0)])
def test_cycle_is_broken_in_file_order_and_the_earlier_component_sees_the_previous_value(
        write_system, cosim_fmus, first, second, broken, lag):
    fmus = {"a": "{delay}", "cnt": "{counter}"}
    text = (CYCLE.replace("{first_fmu}", fmus[first]).replace("{second_fmu}", fmus[second])
            .replace("{first}", first).replace("{second}", second))
    r = run_system(write_system(text), progress=False)
    assert r.plan.order == (first, second)
    assert r.plan.broken_connections == (broken,)
    assert "cycle" in r.metrics["notes"][0]
    rows = np.arange(len(r.time_s))
    # cnt.calls after row r is r; a (delay 0) outputs what it saw in its step
    np.testing.assert_array_equal(r["cnt.calls"], rows)
    np.testing.assert_array_equal(r["a.y_int"][1:], rows[1:] - lag)


COARSE = """
[simulation]
step_size_s = 0.001
stop_time_s = {stop}
[components.src]
fmu = "{source}"
start = { step_time_s = 100.0, ramp_per_s = 1.0 }
[components.cnt]
fmu = "{counter}"
step_size_s = 0.005
[[connections]]
from = "src.y"
to = "cnt.u"
"""


@pytest.mark.parametrize("stop", ["0.1", "0.103"])
def test_coarse_component_is_stepped_exactly_at_its_communication_points(write_system, stop):
    r = run_system(write_system(COARSE.replace("{stop}", stop)), progress=False)
    n = r.metrics["n_steps"]
    k = r.step_index
    calls = r["cnt.calls"]
    # Row k holds what was read after the doSteps that end at t_k: the counter's step from
    # t_j (j % 5 == 0) ends at t_j+5 (the last one at the stop time), so its outputs appear
    # in that row and are held until its next step ends; never earlier.
    expected_calls = k // 5
    expected_calls[-1] = (n + 4) // 5
    np.testing.assert_array_equal(calls, expected_calls)
    last_t = r["cnt.last_time_s"]
    called = calls > 0
    np.testing.assert_allclose(last_t[called], (calls[called] - 1) * 5 * 0.001, rtol=0,
                               atol=1e-15)
    h = r["cnt.last_step_s"]
    full = called & (calls * 5 <= n)
    np.testing.assert_allclose(h[full], 0.005, rtol=0, atol=1e-15)
    if n % 5:
        assert h[-1] == pytest.approx((n % 5) * 0.001, abs=1e-15)  # last step shortened
    assert np.all(r["cnt.gaps"] == 0)
    assert r.metrics["components"]["cnt"]["do_step"]["n_calls"] == (n + 4) // 5
    # ZOH integral of the ramp input sampled at the coarse points: sum_j t_j * h_j (GS: input
    # is src.y at t_j + base step, since src steps first)
    t_pts = np.arange(0, n, 5) * 0.001
    h_pts = np.minimum(5, n - np.arange(0, n, 5)) * 0.001
    assert r["cnt.acc"][-1] == pytest.approx(np.sum((t_pts + 0.001) * h_pts), rel=1e-12)


def test_format_time_is_exact_for_an_hour_at_one_millisecond():
    step_ns = 1_000_000
    ks = np.arange(0, 3_600_001, 997)
    for k in ks.tolist() + [3_600_000, 3_599_999, 1, 10, 100]:
        s = format_time_s(k, step_ns)
        whole, _, frac = s.partition(".")
        assert int(whole) * 1000 + (int(frac.ljust(3, "0")) if frac else 0) == k
    assert format_time_s(3_600_000, step_ns) == "3600"
    assert format_time_s(3_599_999, step_ns) == "3599.999"
    assert format_time_s(1, 2_500_000) == "0.0025"
    # float accumulation would have drifted; the master's t is k*step_ns/1e9, correctly rounded
    acc = 0.0
    for _ in range(3_600_000 // 100):
        acc += 0.1
    assert acc != 3600.0 and 3_600_000 * step_ns / 1e9 == 3600.0


ONE = """
[simulation]
step_size_s = 0.01
stop_time_s = 3600.0
[components.cnt]
fmu = "{counter}"
[record]
signals = ["cnt.last_time_s", "cnt.gaps"]
interval_s = 1.0
"""


def test_time_column_exact_over_an_hour_of_simulated_time(write_system, tmp_path):
    r = run_system(write_system(ONE), out_dir=tmp_path / "out", progress=False)
    assert r.step_index[-1] == 360_000 and r.time_s[-1] == 3600.0
    with open(tmp_path / "out" / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time_s", "cnt.last_time_s", "cnt.gaps"]
    assert [row[0] for row in rows[1:]] == [str(i) for i in range(3601)]
    # the FMU was told t = k * 0.01 exactly (correctly rounded), last call at k = 359_999
    assert float(rows[-1][1]) == 359_999 * 10_000_000 / 1e9
    assert float(rows[-1][2]) == 0.0


COARSE_SOURCE = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.2
algorithm = "{algorithm}"
[components.osc]
fmu = "{osc}"
step_size_s = 0.005
[components.cnt]
fmu = "{counter}"
[[connections]]
from = "osc.x_m"
to = "cnt.u"
[record]
signals = ["osc.x_m", "osc.n_steps", "cnt.acc"]
"""


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_what_a_fine_component_sees_of_a_coarse_one(write_system, c_oscillator_fmu, algorithm):
    """The C oscillator steps every 5 ms into the 1 ms counter, whose acc integrates what it
    was given (ZOH). Gauss-Seidel: over base step j the counter holds the oscillator's output
    of the end of its current step, t at ((j // 5) + 1) * 5; Jacobi: that of its last completed
    step, as recorded in row j."""
    text = (COARSE_SOURCE.replace("{osc}", c_oscillator_fmu.as_posix())
            .replace("{algorithm}", algorithm))
    r = run_system(write_system(text), progress=False)
    x = r["osc.x_m"]  # row k: the value at the oscillator's last completed step <= t_k
    k = r.step_index
    np.testing.assert_array_equal(r["osc.n_steps"], k // 5)
    j = np.arange(200)
    seen = x[(j // 5 + 1) * 5] if algorithm == "gauss-seidel" else x[j]
    np.testing.assert_allclose(r["cnt.acc"][1:], np.cumsum(seen) * 0.001, rtol=1e-12,
                               atol=1e-15)
    assert np.ptp(x) > 0.1  # it oscillates: the two readings differ


def test_the_final_state_is_recorded_when_the_stop_time_falls_between_record_points(
        write_system, tmp_path):
    text = ONE.replace("stop_time_s = 3600.0", "stop_time_s = 0.1").replace(
        "interval_s = 1.0", "interval_s = 0.03")  # rows at 0, 0.03, 0.06, 0.09 and 0.1
    r = run_system(write_system(text), out_dir=tmp_path / "out", progress=False)
    np.testing.assert_array_equal(r.step_index, [0, 3, 6, 9, 10])
    # the counter's last doStep started at 0.09 s: its output is the final state
    np.testing.assert_allclose(r["cnt.last_time_s"], [-1.0, 0.02, 0.05, 0.08, 0.09],
                               atol=1e-12)
    with open(tmp_path / "out" / "results.csv", newline="") as fh:
        times = [row[0] for row in list(csv.reader(fh))[1:]]
    assert times == ["0", "0.03", "0.06", "0.09", "0.1"]
