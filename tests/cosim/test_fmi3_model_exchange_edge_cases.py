"""Edge cases of FMI 3.0 model-exchange FMUs in the master (:mod:`cosim.fmi3_model`), found
in an audit: each test failed before its fix (see the commit that added it)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.errors import CosimRuntimeError, CosimValueError
from cosim.master import run_system
from cosim.system import parse_system


def test_boolean_links_of_a_group_reach_and_leave_an_fmi3_component(c_fmi3_ball_fmu,
                                                                     c_clock_fmu):
    # inside a group the links pass one value by reference (not an array): the FMI 3.0
    # Boolean getter and setter, which copy through a C bool buffer, had indexed that
    # reference and raised a TypeError. The ball's odd_bounces (true from its first bounce,
    # at 0.4515 s, on) enables the clock (ticking every 0.25 s: at 0.5 and 0.75 s, not at
    # 0.25 s); the clock's odd (true from its tick at 0.5 s to the one at 0.75 s) holds the
    # ball's samples (every 0.1 s) at 0.5, 0.6 and 0.7 s.
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 0.8},
           "components": {
               "clk": {"fmu": str(c_clock_fmu), "start": {"period_s": 0.25,
                                                          "first_tick_s": 0.25}},
               "ball": {"fmu": str(c_fmi3_ball_fmu), "start": {"sample_period_s": 0.1}}},
           "connections": [{"from": "clk.odd", "to": "ball.hold_samples"},
                           {"from": "ball.odd_bounces", "to": "clk.enable"}],
           "groups": {"g": {"components": ["clk", "ball"], "relative_tolerance": 1e-10}},
           "record": {"signals": ["ball.h_m", "ball.h_sampled_m", "ball.n_samples",
                                  "ball.odd_bounces", "clk.odd", "clk.ticks"]}}
    r = run_system(parse_system(doc), None, progress=False)
    t = r.time_s

    def at(signal, t_s):
        return r[signal][np.argmin(np.abs(t - t_s))]

    assert at("ball.odd_bounces", 0.451) == 0 and at("ball.odd_bounces", 0.452) == 1
    assert at("clk.ticks", 0.499) == 0 and at("clk.ticks", 0.5) == 1
    assert at("clk.odd", 0.749) == 1 and at("clk.odd", 0.75) == 0
    assert r["clk.ticks"][-1] == 2 and r["ball.n_samples"][-1] == 8
    held = (t >= 0.4) & (t < 0.8)
    assert np.all(r["ball.h_sampled_m"][held] == at("ball.h_m", 0.4))
    assert at("ball.h_sampled_m", 0.8) == at("ball.h_m", 0.8)


def test_an_instance_that_returned_fmi3_error_is_freed_without_fmi3_terminate(
        c_fmi3_ball_fmu, c_integrator_fmu, monkeypatch):
    # FMI 3.0: after fmi3Error "fmi3FreeInstance or fmi3Reset must be called"; the master had
    # called fmi3Terminate first, which the (strict) ball refuses, unseen behind the run's error
    import cosim.master as master

    logged = []
    add = master._Logs.add
    monkeypatch.setattr(master._Logs, "add", lambda self, name, status, message: (
        logged.append(message.decode()), add(self, name, status, message)))
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 0.5},
           "components": {"src": {"fmu": str(c_integrator_fmu)},
                          "ball": {"fmu": str(c_fmi3_ball_fmu)}},
           "connections": [{"from": "src.source", "to": "ball.floor_m"}],
           "faults": [{"signal": "src.source", "kind": "dropout", "mode": "nan",
                       "start_s": 0.2}]}
    with pytest.raises(CosimRuntimeError, match=r"component 'ball': fmi3SetFloat64 failed at "
                                                r"t=0.2"):
        run_system(parse_system(doc), None, progress=False)
    assert logged == ["ball: fmi3SetFloat64: not a finite value"]


def test_an_input_clock_of_a_model_exchange_fmu_is_refused_before_the_run(c_fmi3_ball_fmu,
                                                                          tmp_path):
    # FMI 3.0 model exchange leaves an input clock to the importer (fmi3SetClock in event
    # mode, at its ticks), which this master never activates: the partitions it clocks would
    # silently never run. The run had gone ahead, the clock unused.
    from test_fmi3_edge_cases import _patched

    fmu = _patched(c_fmi3_ball_fmu, tmp_path / "clocked.fmu", (
        "  </ModelVariables>",
        '    <Clock name="tick" valueReference="30" causality="input" '
        'intervalVariability="constant" intervalDecimal="0.1"/>\n  </ModelVariables>'))
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 0.1},
           "components": {"ball": {"fmu": str(fmu)}}}
    with pytest.raises(CosimValueError, match=r"components.ball: its FMU \(FMI 3.0 model "
                                              r"exchange\) has input clocks \['tick'\]"):
        run_system(parse_system(doc), None, progress=False)


def test_the_integrator_giving_up_on_discards_names_the_fmi3_function_and_status(
        c_fmi3_ball_fmu):
    # the detail of CVode's failure named FMI 2.0's fmi2GetDerivatives and fmi2Discard
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 1.0},
           "components": {"ball": {"fmu": str(c_fmi3_ball_fmu),
                                   "start": {"discard_at_s": 0.3}}}}
    with pytest.raises(CosimRuntimeError) as err:
        run_system(parse_system(doc), None, progress=False)
    msg = str(err.value)
    assert msg.startswith("component 'ball': CVode (SUNDIALS, BDF, dense) failed at t=0.3 s "
                          "integrating from t=0.3 s"), msg
    assert "after fmi3GetContinuousStateDerivatives returned fmi3Discard, last at t=0.3" in msg
    assert "fmi2" not in msg


def test_lines_refused_for_fmi3_co_simulation_suggest_model_exchange_only_if_it_has_it(
        c_fmi3_fmu, c_fmi3_ball_fmu, c_integrator_fmu, tmp_path):
    # the refusal had suggested model exchange to an FMU without that interface
    from test_fmi3_edge_cases import _patched

    dual = _patched(c_fmi3_ball_fmu, tmp_path / "dual.fmu", (
        "<ModelExchange ", '<CoSimulation modelIdentifier="cosimtest_fmi3_ball"/>\n  '
                           '<ModelExchange '))
    for fmu, target, hint in ((c_fmi3_fmu, "u", False), (dual, "floor_m", True)):
        doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 0.01},
               "components": {"src": {"fmu": str(c_integrator_fmu)},
                              "c": {"fmu": str(fmu), "input_interpolation": "linear"}},
               "connections": [{"from": "src.source", "to": f"c.{target}"}]}
        with pytest.raises(CosimValueError, match="this component is an FMI 3.0 co-simulation "
                                                  "FMU") as err:
            run_system(parse_system(doc), None, progress=False)
        assert ('interface = "model-exchange"' in str(err.value)) == hint, str(err.value)
