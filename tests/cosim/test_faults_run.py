"""Faults through the master on the cosim test FMUs: the sink sees the faulted connection."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.errors import CosimValueError
from cosim.master import run_system

pytestmark = pytest.mark.fmu

SYS = """
[simulation]
step_size_s = 0.01
stop_time_s = 0.1
[components.src]
fmu = "{source}"
start = { amplitude = 2.0, step_time_s = 0.0, ramp_per_s = 10.0 }
[components.dly]
fmu = "{delay}"
[[connections]]
from = "src.y"
to = "dly.u"
[record]
signals = ["src.y", "dly.y"]
"""


def test_bias_and_dropout_on_a_connection_change_the_sink(write_system):
    clean = run_system(write_system(SYS), progress=False)
    np.testing.assert_allclose(clean["dly.y"][1:], clean["src.y"][1:], atol=1e-12)

    faults = ('[[faults]]\nsignal = "src.y"\nkind = "bias"\noffset = 1.0\n'
              'start_s = 0.03\nend_s = 0.06\n'
              '[[faults]]\nsignal = "src.y->dly.u"\nkind = "dropout"\nmode = "zero"\n'
              'start_s = 0.08\n')
    res = run_system(write_system(SYS + faults), progress=False)
    # Gauss-Seidel: dly stepping t_k -> t_k+1 sees src at t_k+1, transformed at t_s = t_k;
    # row k+1 of dly.y is that value. Bias for k = 3, 4, 5; dropout from k = 8 on.
    expected = clean["src.y"].copy()
    expected[0] = clean["dly.y"][0]
    expected[4:7] += 1.0
    expected[9:] = 0.0
    np.testing.assert_allclose(res["dly.y"], expected, atol=1e-12)
    np.testing.assert_allclose(res["src.y"], clean["src.y"], atol=0)  # the source is untouched


def test_fault_on_unconnected_signal_is_refused_before_the_run(write_system):
    path = write_system(SYS + '[[faults]]\nsignal = "dly.y"\nkind = "bias"\noffset = 1.0\n')
    with pytest.raises(CosimValueError, match=r"unknown signal 'dly.y'.*\['src.y', 'src.y->dly.u'"):
        run_system(path, progress=False)


def test_can_fault_on_a_component_without_can_parameters(write_system):
    path = write_system(SYS + '[[faults]]\nsignal = "dly"\nkind = "can_latency"\n'
                              'latency_s = 0.01\n')
    with pytest.raises(CosimValueError, match=r"no parameter 'can_latency_s'.*'delay_steps'"):
        run_system(path, progress=False)


@pytest.mark.parametrize("kind,settings", [("noise", {"sd": 0.5, "seed": 3}),
                                           ("spikes", {"rate_hz": 20.0, "amplitude": 2.0,
                                                       "seed": 3}),
                                           ("delay", {"delay_s": 0.03})])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_faulted_source_is_one_signal_for_all_its_consumers(c_integrator_fmu, kind, settings,
                                                              algorithm):
    # a source's fault is one faulty signal: two consumers see the same values, and adding
    # the second does not change what the first sees (each had drawn its own noise)
    from cosim.system import parse_system

    def run(consumers):
        comps = {"a": {"fmu": str(c_integrator_fmu),
                       "start": {"offset": 1.0, "slope_per_s": 5.0}}}
        comps.update({n: {"fmu": str(c_integrator_fmu)} for n in consumers})
        return run_system(parse_system({
            "simulation": {"step_size_s": 0.01, "stop_time_s": 0.5, "algorithm": algorithm},
            "components": comps,
            "connections": [{"from": "a.source", "to": f"{n}.u"} for n in consumers],
            "faults": [{"signal": "a.source", "kind": kind, **settings}],
            "record": {"signals": [f"{n}.u_end" for n in consumers]}}), None, progress=False)

    both, alone = run(["b", "c"]), run(["b"])
    np.testing.assert_array_equal(both["b.u_end"], both["c.u_end"])
    np.testing.assert_array_equal(both["b.u_end"], alone["b.u_end"])
    if kind != "delay":
        assert not np.array_equal(both["b.u_end"], 1.0 + 5.0 * both.time_s)  # it acted
