"""FMI 3.0 model-exchange FMUs in the master (:mod:`cosim.fmi3_model`): integrated by the
same CVode stepper as FMI 2.0 ones, alone, with inputs, in groups and with lines.

The C test FMU ``cosimtest_fmi3_ball`` is the FMI 2.0 ``cosimtest_ball`` ported to FMI 3.0
(the same model and arithmetic, the FMI 3.0 state machine enforced), so each system run with
either must give the same numbers to the last bit, and the FMI 2.0 ball's closed-form checks
(``test_master_model_exchange``) hold for both.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_master_model_exchange import _exact_ball

from cosim.errors import CosimRuntimeError
from cosim.master import read_fmu_info, run_system
from cosim.system import parse_system

SIGNALS = ["ball.h_m", "ball.v_mps", "ball.bounces", "ball.h_sampled_m", "ball.n_samples"]


def _ball(fmu, start=None, stop_s=2.0, **extra):
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": stop_s},
           "components": {"ball": {"fmu": str(fmu), "relative_tolerance": 1e-10,
                                   "start": start or {}}},
           "record": {"signals": list(SIGNALS)}}
    for key, value in extra.items():
        doc[key] = value
    return doc


def _both(c_ball_fmu, c_fmi3_ball_fmu, make):
    """Run the system ``make(fmu)`` with the FMI 2.0 and the FMI 3.0 ball."""
    return [run_system(parse_system(make(fmu)), None, progress=False)
            for fmu in (c_ball_fmu, c_fmi3_ball_fmu)]


def _assert_same(a, b, signals):
    for s in signals:
        np.testing.assert_array_equal(a[s], b[s], err_msg=s)


def test_the_fmu_is_read_as_fmi3_model_exchange(c_fmi3_ball_fmu):
    info = read_fmu_info(c_fmi3_ball_fmu)
    assert info.fmi_version == "3.0" and not info.co_simulation
    assert info.model_exchange.n_states == 2 and info.model_exchange.n_event_indicators == 1
    assert info.model_exchange.needs_completed_integrator_step
    assert dict(info.model_exchange.output_inputs)["h_m"] == ()  # a state


def test_bounces_and_time_events_match_the_fmi2_ball_to_the_bit(c_ball_fmu, c_fmi3_ball_fmu):
    fmi2, fmi3 = _both(c_ball_fmu, c_fmi3_ball_fmu,
                       lambda fmu: _ball(fmu, {"sample_period_s": 0.0035}))
    _assert_same(fmi2, fmi3, SIGNALS)
    h, _v, bounces = _exact_ball(fmi3.time_s)
    assert np.array_equal(fmi3["ball.bounces"], bounces)
    assert np.max(np.abs(fmi3["ball.h_m"] - h)) < 1e-5
    m = fmi3.metrics["components"]["ball"]
    assert m["fmi_version"] == "3.0" and m["interface"] == "model-exchange"
    assert m["model_exchange"] == fmi2.metrics["components"]["ball"]["model_exchange"]
    assert m["model_exchange"]["time_events"] == 571


def test_inputs_from_a_co_simulation_fmu_continuous_and_discrete(c_ball_fmu, c_fmi3_ball_fmu,
                                                                  c_oscillator_fmu):
    # the oscillator's position raises the floor (continuous, held over each step, set in
    # event mode when it changes) and its Integer step counter kicks the ball (a discrete
    # input, event mode only)
    def make(fmu):
        doc = _ball(fmu, {"kick_mps": 0.001}, stop_s=1.5)
        doc["components"]["osc"] = {"fmu": str(c_oscillator_fmu), "start": {"x0_m": 0.2}}
        doc["connections"] = [{"from": "osc.x_m", "to": "ball.floor_m"},
                              {"from": "osc.n_steps", "to": "ball.kicks"}]
        return doc

    fmi2, fmi3 = _both(c_ball_fmu, c_fmi3_ball_fmu, make)
    _assert_same(fmi2, fmi3, ["ball.h_m", "ball.v_mps", "ball.bounces"])
    assert fmi3["ball.bounces"][-1] >= 2
    assert fmi3.metrics["components"]["ball"]["model_exchange"]["input_events"] > 1000


def test_the_fmu_ending_the_simulation_ends_the_run(c_fmi3_ball_fmu):
    r = run_system(parse_system(_ball(c_fmi3_ball_fmu, {"stop_after_bounces": 2})), None,
                   progress=False)
    assert r.time_s[-1] == pytest.approx(1.173)
    ended = r.metrics["terminated"]
    assert ended["component"] == "ball"
    assert ended["last_successful_time_s"] == pytest.approx(1.17396, abs=1e-5)


def test_in_a_group_with_an_fmi2_component(c_ball_fmu, c_fmi3_ball_fmu, c_mass_fmu):
    # the ball bounces on a mass (its floor follows the mass's position, inside the group)
    def make(fmu):
        doc = _ball(fmu, {"h0_m": 1.0}, stop_s=1.5)
        doc["components"]["mass"] = {"fmu": str(c_mass_fmu), "start": {"x0_m": 0.05}}
        doc["connections"] = [{"from": "mass.x_m", "to": "ball.floor_m"}]
        doc["groups"] = {"both": {"components": ["ball", "mass"], "relative_tolerance": 1e-10}}
        del doc["components"]["ball"]["relative_tolerance"]  # the group's
        doc["record"]["signals"].append("mass.x_m")
        return doc

    fmi2, fmi3 = _both(c_ball_fmu, c_fmi3_ball_fmu, make)
    _assert_same(fmi2, fmi3, ["ball.h_m", "ball.bounces", "mass.x_m"])
    assert fmi3["ball.bounces"][-1] >= 2
    assert np.all(fmi3["ball.h_m"] >= fmi3["mass.x_m"] - 1e-6)


def test_an_input_can_follow_a_line(c_ball_fmu, c_fmi3_ball_fmu, c_integrator_fmu):
    # accelerated by 1 + 2 t from a co-simulation source, Gauss-Seidel, source first: the
    # line interpolates, h = h0 + (1 - g) t^2 / 2 + t^3 / 3 to the integrator's tolerance
    def make(fmu):
        doc = _ball(fmu, {"h0_m": 10.0}, stop_s=1.0)
        doc["simulation"]["step_size_s"] = 0.02
        doc["components"]["ball"]["input_interpolation"] = "linear"
        doc["components"] = {"src": {"fmu": str(c_integrator_fmu),
                                     "start": {"offset": 1.0, "slope_per_s": 2.0}},
                             **doc["components"]}
        doc["connections"] = [{"from": "src.source", "to": "ball.accel_in_mps2"}]
        return doc

    fmi2, fmi3 = _both(c_ball_fmu, c_fmi3_ball_fmu, make)
    _assert_same(fmi2, fmi3, ["ball.h_m"])
    t = fmi3.time_s
    assert np.max(np.abs(fmi3["ball.h_m"] - (10 + (1 - 9.81) * t**2 / 2 + t**3 / 3))) < 1e-6


def test_a_refused_call_names_the_fmi3_function(c_fmi3_ball_fmu, c_integrator_fmu):
    # a NaN dropout on the floor input: the FMU refuses a non-finite input
    doc = _ball(c_fmi3_ball_fmu, stop_s=0.5)
    doc["components"]["src"] = {"fmu": str(c_integrator_fmu)}
    doc["connections"] = [{"from": "src.source", "to": "ball.floor_m"}]
    doc["faults"] = [{"signal": "src.source", "kind": "dropout", "mode": "nan",
                      "start_s": 0.2}]
    with pytest.raises(CosimRuntimeError, match=r"component 'ball': fmi3SetFloat64 failed at "
                                                r"t=0.2"):
        run_system(parse_system(doc), None, progress=False)
