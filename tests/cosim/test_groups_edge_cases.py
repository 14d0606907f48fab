"""Edge cases of strongly coupled groups (``[groups.NAME]``), found in an audit: each test
failed before its fix (see the commit that added it)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from cosim.errors import CosimRuntimeError
from cosim.master import run_system
from cosim.system import parse_system


def test_an_outside_input_does_not_overwrite_a_link_into_the_same_component(
        c_mass_fmu, c_clock_fmu, c_integrator_fmu):
    # b's x_other_m is fed inside the group by the clock's held value (a discrete link, in
    # mm -> m, passed at the clock's ticks), its force_in_N from outside, changing at every
    # communication point; setting the outside input must not set the link's target too
    # (with the value it had at initialization)
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 0.35},
           "components": {
               "src": {"fmu": str(c_integrator_fmu),
                       "start": {"offset": 1.0, "slope_per_s": 40.0}},
               "clk": {"fmu": str(c_clock_fmu), "start": {"period_s": 0.1, "first_tick_s": 0.1}},
               "b": {"fmu": str(c_mass_fmu), "start": {"k_coupling_N_per_m": 10.0}}},
           "connections": [{"from": "src.source", "to": "clk.u_mm"},
                           {"from": "src.source", "to": "b.force_in_N"},
                           {"from": "clk.held_mm", "to": "b.x_other_m"}],
           "groups": {"g": {"components": ["clk", "b"]}},
           "record": {"signals": ["clk.held_mm", "b.x_other_m", "clk.ticks"]}}
    result = run_system(parse_system(doc), None, progress=False)
    assert result["clk.ticks"][-1] == 3
    assert np.all(result["clk.held_mm"][-10:] > 10.0)  # u at 0.3 s: 13 mm
    np.testing.assert_allclose(result["b.x_other_m"], result["clk.held_mm"] * 1e-3, rtol=1e-12)
    # the master sets only the outside inputs (src.source -> clk.u_mm, b.force_in_N)
    n = len(result.time_s) - 1
    assert result.metrics["components"]["clk"]["n_set_calls"] == 2 * n


K1, K2, M1, M2, X0, KC = 100.0, 50.0, 1.0, 0.5, 0.1, 20.0


@pytest.mark.parametrize("listed", [["a", "b"], ["b", "a"]])
def test_links_join_the_right_components_whatever_order_the_group_lists(c_mass_fmu, listed):
    # a.spring_force_N -> b.force_in_N and b.x_m -> a.x_other_m: the group's list in another
    # order than the components had each link read and set the other component's variable
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 1.0},
           "components": {
               "a": {"fmu": str(c_mass_fmu), "start": {"m_kg": M1, "k_ground_N_per_m": K1,
                                                       "k_coupling_N_per_m": KC, "x0_m": X0}},
               "b": {"fmu": str(c_mass_fmu), "start": {"m_kg": M2, "k_ground_N_per_m": K2}}},
           "connections": [{"from": "a.spring_force_N", "to": "b.force_in_N"},
                           {"from": "b.x_m", "to": "a.x_other_m"}],
           "groups": {"chain": {"components": listed, "relative_tolerance": 1e-10}},
           "record": {"signals": ["a.x_m", "b.x_m"]}}
    result = run_system(parse_system(doc), None, progress=False)
    a = np.array([[0, 1, 0, 0], [-(K1 + KC) / M1, 0, KC / M1, 0],
                  [0, 0, 0, 1], [-KC / M2, 0, -(K2 - KC) / M2, 0]])
    exact = np.array([scipy.linalg.expm(a * ti) @ [X0, 0, 0, 0] for ti in result.time_s])
    np.testing.assert_allclose(result["a.x_m"], exact[:, 0], atol=1e-7)
    np.testing.assert_allclose(result["b.x_m"], exact[:, 2], atol=1e-7)


def test_the_integrator_giving_up_on_discards_names_the_component_that_discarded(
        c_mass_fmu, c_ball_fmu):
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 1.0},
           "components": {"mass": {"fmu": str(c_mass_fmu), "start": {"x0_m": 0.05}},
                          "ball": {"fmu": str(c_ball_fmu),
                                   "start": {"h0_m": 1.0, "discard_at_s": 0.3}}},
           "connections": [{"from": "mass.x_m", "to": "ball.floor_m"}],
           "groups": {"both": {"components": ["mass", "ball"]}}}
    with pytest.raises(CosimRuntimeError, match=r"component 'ball': CVode .* failed at "
                                                r"t=0\.3 s .*fmi2GetDerivatives returned "
                                                r"fmi2Discard"):
        run_system(parse_system(doc), None, progress=False)


def test_a_next_event_time_that_does_not_advance_names_its_component(c_mass_fmu, c_clock_fmu):
    # the clock (the group's second component) asks for a time event at the current time,
    # again and again: the error is the clock's, not the group's first component's
    doc = {"simulation": {"step_size_s": 0.01, "stop_time_s": 0.1},
           "components": {"mass": {"fmu": str(c_mass_fmu), "start": {"x0_m": 0.05}},
                          "clk": {"fmu": str(c_clock_fmu), "start": {"next_mode": 2}}},
           "connections": [{"from": "mass.x_m", "to": "clk.u_mm"}],
           "groups": {"g": {"components": ["mass", "clk"]}}}
    with pytest.raises(CosimRuntimeError, match=r"component 'clk': fmi2NewDiscreteStates failed "
                                                r"at t=0\.0 s \(nextEventTime=0\.0 s, the "
                                                r"current time"):
        run_system(parse_system(doc), None, progress=False)


@pytest.mark.parametrize("listed_first", ["c1", "c2"])
def test_members_with_events_at_one_instant_see_each_others_new_values(c_clock_fmu,
                                                                        c_integrator_fmu,
                                                                        listed_first):
    # c1 and c2 tick at the same instants; c2 holds c1's held value (c1.held_mm -> c2.u_mm).
    # At a common tick c2 must take the value c1 takes at that tick, whichever comes first
    # in the file (the event iteration goes upstream first, passing each one's links)
    clocks = {"c1": {"fmu": str(c_clock_fmu), "start": {"period_s": 0.25, "first_tick_s": 0.25}},
              "c2": {"fmu": str(c_clock_fmu), "start": {"period_s": 0.25, "first_tick_s": 0.25}}}
    order = [listed_first] + [n for n in clocks if n != listed_first]
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 1.1},
           "components": {"src": {"fmu": str(c_integrator_fmu),
                                  "start": {"offset": 1.0, "slope_per_s": 4.0}},
                          **{n: clocks[n] for n in order}},
           "connections": [{"from": "src.source", "to": "c1.u_mm"},
                           {"from": "c1.held_mm", "to": "c2.u_mm"}],
           "groups": {"clocks": {"components": ["c1", "c2"]}},
           "record": {"signals": ["c1.held_mm", "c2.held_mm", "c1.ticks", "c2.ticks"]}}
    result = run_system(parse_system(doc), None, progress=False)
    assert result["c1.ticks"][-1] == result["c2.ticks"][-1] == 4
    ticked = result.time_s >= 0.25  # before the first tick each holds its initial value
    np.testing.assert_array_equal(result["c2.held_mm"][ticked], result["c1.held_mm"][ticked])
    assert result["c1.held_mm"][-1] > 4.9  # u at 1.0 s: 5 mm (held from the step before)


def test_a_continuous_output_into_a_discrete_input_is_sampled_at_communication_points(
        c_mass_fmu):
    # a.x_m (continuous) anchors b's ground spring (ground_offset_m, a discrete input, set in
    # event mode only). A group samples it at each communication point, as a Jacobi master
    # passes it between components that are not grouped (a does not depend on b, so both
    # runs give a the same motion and b the same samples)
    def run(grouped):
        doc = {"simulation": {"step_size_s": 0.01, "stop_time_s": 1.0,
                              "algorithm": "gauss-seidel" if grouped else "jacobi"},
               "components": {"a": {"fmu": str(c_mass_fmu), "start": {"x0_m": 0.1}},
                              "b": {"fmu": str(c_mass_fmu)}},
               "connections": [{"from": "a.x_m", "to": "b.ground_offset_m"}],
               "record": {"signals": ["a.x_m", "b.x_m"]}}
        if grouped:
            doc["groups"] = {"g": {"components": ["a", "b"], "relative_tolerance": 1e-10}}
        else:
            for c in doc["components"].values():
                c["relative_tolerance"] = 1e-10
        return run_system(parse_system(doc), None, progress=False)

    together, apart = run(True), run(False)
    assert np.max(np.abs(together["b.x_m"])) > 0.05  # b follows a's anchor
    np.testing.assert_allclose(together["b.x_m"], apart["b.x_m"], atol=1e-8)
    assert together.metrics["components"]["a"]["model_exchange"]["input_events"] >= 99


def test_a_nan_on_a_link_is_passed_once_not_iterated_forever(c_clock_fmu, c_integrator_fmu):
    # a NaN dropout on the outside input: c1 holds NaN at its tick and passes it to c2; NaN
    # is not equal to itself, and a link that compared so had counted as changing in every
    # round of the event iteration until its limit
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 0.6},
           "components": {"src": {"fmu": str(c_integrator_fmu), "start": {"offset": 1.0}},
                          "c1": {"fmu": str(c_clock_fmu),
                                 "start": {"period_s": 0.25, "first_tick_s": 0.25}},
                          "c2": {"fmu": str(c_clock_fmu),
                                 "start": {"period_s": 0.1, "first_tick_s": 0.1}}},
           "connections": [{"from": "src.source", "to": "c1.u_mm"},
                           {"from": "c1.held_mm", "to": "c2.u_mm"}],
           "faults": [{"signal": "src.source", "kind": "dropout", "mode": "nan",
                       "start_s": 0.2, "end_s": 0.3}],
           "groups": {"clocks": {"components": ["c1", "c2"]}},
           "record": {"signals": ["c1.held_mm", "c2.held_mm", "c2.ticks"]}}
    result = run_system(parse_system(doc), None, progress=False)
    t = result.time_s
    assert np.all(np.isnan(result["c1.held_mm"][(t >= 0.25) & (t < 0.5)]))
    assert np.all(np.isnan(result["c2.held_mm"][(t >= 0.3) & (t < 0.5)]))
    assert result["c2.held_mm"][-1] == 1.0 and result["c2.ticks"][-1] == 6


@pytest.mark.parametrize("interpolation", ["hold", "linear"])
def test_outside_inputs_of_a_group_can_follow_lines(c_mass_fmu, c_integrator_fmu,
                                                    interpolation):
    # both masses of an uncoupled group pushed by F = 1 + 2 t from outside: with lines the
    # group's integrator sees F exactly, x = F / k + (x0 - F0 / k) cos(w t) - F' / (k w) sin(w t)
    doc = {"simulation": {"step_size_s": 0.01, "stop_time_s": 1.0},
           "components": {
               "src": {"fmu": str(c_integrator_fmu), "start": {"offset": 1.0, "slope_per_s": 2.0}},
               "a": {"fmu": str(c_mass_fmu), "input_interpolation": interpolation},
               "b": {"fmu": str(c_mass_fmu), "input_interpolation": interpolation,
                     "start": {"k_ground_N_per_m": 25.0, "x0_m": 0.05}}},
           "connections": [{"from": "src.source", "to": "a.force_in_N"},
                           {"from": "src.source", "to": "b.force_in_N"},
                           {"from": "a.x_m", "to": "b.x_other_m"}],
           "groups": {"g": {"components": ["a", "b"], "relative_tolerance": 1e-10}},
           "record": {"signals": ["a.x_m", "b.x_m"]}}
    result = run_system(parse_system(doc), None, progress=False)
    t = result.time_s
    errors = []
    for name, k, x0 in (("a", 100.0, 0.0), ("b", 25.0, 0.05)):
        w = np.sqrt(k)
        exact = (1 + 2 * t) / k + (x0 - 1 / k) * np.cos(w * t) - 2 / (k * w) * np.sin(w * t)
        errors.append(np.max(np.abs(result[f"{name}.x_m"] - exact)))
    if interpolation == "linear":
        assert max(errors) < 1e-8
        assert result.metrics["components"]["a"]["interpolated_inputs"] == 1
        assert result.metrics["components"]["b"]["interpolated_inputs"] == 1  # not x_other
    else:
        assert min(errors) > 1e-5
