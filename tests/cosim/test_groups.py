"""Strongly coupled groups (``[groups.NAME]``): model-exchange components integrated as one
system by one CVode, their connections to each other passed inside the integrator.

Checked with the C mass FMU (``tests/cosim/c_fmus/cosimtest_mass.c``): two masses on ground
springs coupled by a spring, whose exact motion is ``expm(A t) x0`` of a linear system. Held
over communication steps (each mass its own integrator), a stiff coupling spring makes the
co-simulation diverge; as a group it is exact to the integrator's tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from cosim.errors import CosimValueError
from cosim.master import run_system
from cosim.system import parse_system

K1, K2, M1, M2, X0 = 100.0, 50.0, 1.0, 0.5, 0.1


def _chain(fmu, *, grouped=True, coupling=2000.0, step_s=0.001, stop_s=1.0,
           algorithm="gauss-seidel", tolerance=1e-10, extra=None):
    components = {
        "a": {"fmu": str(fmu), "start": {"m_kg": M1, "k_ground_N_per_m": K1,
                                         "k_coupling_N_per_m": coupling, "x0_m": X0}},
        "b": {"fmu": str(fmu), "start": {"m_kg": M2, "k_ground_N_per_m": K2,
                                         "k_coupling_N_per_m": coupling}}}
    doc = {"simulation": {"step_size_s": step_s, "stop_time_s": stop_s, "algorithm": algorithm},
           "components": components,
           "connections": [{"from": "a.x_m", "to": "b.x_other_m"},
                           {"from": "b.x_m", "to": "a.x_other_m"}],
           "record": {"signals": ["a.x_m", "b.x_m"]}}
    if grouped:
        doc["groups"] = {"chain": {"components": ["a", "b"], "relative_tolerance": tolerance}}
    else:
        for c in components.values():
            c["relative_tolerance"] = tolerance
    for key, value in (extra or {}).items():
        doc[key] = value
    return doc


def _exact(t, coupling):
    a = np.array([[0, 1, 0, 0], [-(K1 + coupling) / M1, 0, coupling / M1, 0],
                  [0, 0, 0, 1], [coupling / M2, 0, -(K2 + coupling) / M2, 0]])
    return np.array([scipy.linalg.expm(a * ti) @ [X0, 0, 0, 0] for ti in t])


def _error(result, exact):
    return max(np.max(np.abs(result["a.x_m"] - exact[:, 0])),
               np.max(np.abs(result["b.x_m"] - exact[:, 2])))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_stiff_chain_is_exact_as_a_group_and_diverges_loosely_coupled(c_mass_fmu, algorithm):
    # 1e5 N/m between 1 kg and 0.5 kg: 450 rad/s, far beyond a 10 ms coupling step
    doc = _chain(c_mass_fmu, coupling=1e5, step_s=0.01, algorithm=algorithm)
    grouped = run_system(parse_system(doc), None, progress=False)
    exact = _exact(grouped.time_s, 1e5)
    assert _error(grouped, exact) < 1e-6
    loose = run_system(parse_system(_chain(c_mass_fmu, grouped=False, coupling=1e5,
                                           step_s=0.01, algorithm=algorithm)), None,
                       progress=False)
    assert _error(loose, exact) > 0.5  # five times the amplitude: the coupling diverged


def test_a_soft_chain_loosely_coupled_is_first_order_off_and_exact_as_a_group(c_mass_fmu):
    grouped = run_system(parse_system(_chain(c_mass_fmu)), None, progress=False)
    exact = _exact(grouped.time_s, 2000.0)
    assert _error(grouped, exact) < 1e-7
    loose = [_error(run_system(parse_system(_chain(c_mass_fmu, grouped=False, step_s=h)),
                               None, progress=False), exact[::round(h / 0.001)])
             for h in (0.001, 0.002)]
    assert loose[0] > 1e-3
    assert 1.8 < loose[1] / loose[0] < 2.2  # the coupling's hold: first order in the step


def test_feedthrough_outputs_are_read_after_the_inputs_they_depend_on(c_mass_fmu):
    # b feels a's spring force as an external force: a.spring_force_N = kc (x_b - x_a)
    # depends on a.x_other_m, fed by b.x_m: that link must be passed first
    coupling = 20.0
    doc = _chain(c_mass_fmu, coupling=0.0)
    doc["components"]["a"]["start"]["k_coupling_N_per_m"] = coupling
    doc["connections"] = [{"from": "a.spring_force_N", "to": "b.force_in_N"},
                          {"from": "b.x_m", "to": "a.x_other_m"}]
    result = run_system(parse_system(doc), None, progress=False)
    # m2 x_b'' = -K2 x_b + kc (x_b - x_a)
    a = np.array([[0, 1, 0, 0], [-(K1 + coupling) / M1, 0, coupling / M1, 0],
                  [0, 0, 0, 1], [-coupling / M2, 0, -(K2 - coupling) / M2, 0]])
    exact = np.array([scipy.linalg.expm(a * ti) @ [X0, 0, 0, 0] for ti in result.time_s])
    assert _error(result, exact) < 1e-7
    assert result.metrics["components"]["a"]["model_exchange"]["connections"] == 2


def test_an_algebraic_loop_is_refused_before_the_run(c_ball_fmu):
    # the ball declares no output dependencies: its sampled height depends on every input
    # (FMI 2.0), so two balls whose samples raise each other's floor are a loop; their
    # heights, which are states, are not
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 0.01},
           "components": {"a": {"fmu": str(c_ball_fmu)}, "b": {"fmu": str(c_ball_fmu)}},
           "connections": [{"from": "a.h_sampled_m", "to": "b.floor_m"},
                           {"from": "b.h_sampled_m", "to": "a.floor_m"}],
           "groups": {"chain": {"components": ["a", "b"]}}}
    with pytest.raises(CosimValueError, match=r"groups.chain: algebraic loop .*"
                                              r"a.h_sampled_m->b.floor_m"):
        run_system(parse_system(doc), None, progress=False)
    doc["connections"][1]["from"] = "b.h_m"
    run_system(parse_system(doc), None, progress=False)


def test_events_of_a_group_equal_those_of_its_components_run_alone(c_mass_fmu):
    # uncoupled (kc = 0), a kicked periodically (time events) and b against a wall (state
    # events): the group must give what two separate integrators give
    def run(grouped):
        doc = _chain(c_mass_fmu, grouped=grouped, coupling=0.0, stop_s=2.0)
        doc["components"]["a"]["start"].update(kick_period_s=0.25, kick_N_s=0.2)
        doc["components"]["b"]["start"].update(x0_m=0.0, v0_mps=1.0, wall_m=0.05, e=0.9)
        doc["record"]["signals"] += ["a.kicks", "b.bounces"]
        return run_system(parse_system(doc), None, progress=False)

    together, alone = run(True), run(False)
    assert together["a.kicks"][-1] == alone["a.kicks"][-1] == 8
    assert together["b.bounces"][-1] == alone["b.bounces"][-1] >= 3
    # a: 0.1 cos(10 t) plus a 0.2 N.s kick response from each k * 0.25 s
    t = together.time_s
    exact = 0.1 * np.cos(10 * t) + sum(np.where(t >= 0.25 * k, 0.02 * np.sin(10 * (t - 0.25 * k)),
                                                0.0) for k in range(1, 9))
    np.testing.assert_allclose(together["a.x_m"], exact, atol=1e-8)
    np.testing.assert_allclose(alone["a.x_m"], exact, atol=1e-6)
    np.testing.assert_allclose(together["b.x_m"], alone["b.x_m"], atol=1e-6)
    summary = together.metrics["components"]["a"]["model_exchange"]
    assert summary["components"] == ["a", "b"]
    assert summary["time_events"] == 8
    assert summary["state_events"] == together["b.bounces"][-1]
    assert together.metrics["components"]["b"]["group"] == "chain"


def test_a_group_component_that_ends_the_simulation_is_named(c_mass_fmu, c_ball_fmu):
    # the ball bounces on the mass (its floor follows x_m); it ends the run at its 2nd bounce
    doc = {"simulation": {"step_size_s": 0.001, "stop_time_s": 5.0},
           "components": {"ball": {"fmu": str(c_ball_fmu),
                                   "start": {"h0_m": 1.0, "stop_after_bounces": 2}},
                          "mass": {"fmu": str(c_mass_fmu), "start": {"x0_m": 0.05}}},
           "connections": [{"from": "mass.x_m", "to": "ball.floor_m"}],
           "groups": {"both": {"components": ["ball", "mass"]}},
           "record": {"signals": ["ball.h_m", "ball.bounces", "mass.x_m"]}}
    result = run_system(parse_system(doc), None, progress=False)
    assert result.metrics["terminated"]["component"] == "ball"
    assert result["ball.bounces"][-1] == 1  # the row before the end
    # the ball never went through the moving floor
    assert np.all(result["ball.h_m"] >= result["mass.x_m"] - 1e-6)


def test_outside_connections_are_passed_at_communication_points(c_mass_fmu, c_integrator_fmu):
    # an outside source drives both masses of an uncoupled group: the same as ungrouped
    def run(grouped):
        doc = _chain(c_mass_fmu, grouped=grouped, coupling=0.0, stop_s=0.5)
        doc["components"]["src"] = {"fmu": str(c_integrator_fmu),
                                    "start": {"offset": 1.0, "slope_per_s": 4.0}}
        doc["connections"] = [{"from": "src.source", "to": "a.force_in_N"},
                              {"from": "src.source", "to": "b.force_in_N"}]
        return run_system(parse_system(doc), None, progress=False)

    together, alone = run(True), run(False)
    assert together.plan.order == alone.plan.order == ("src", "a", "b")
    np.testing.assert_allclose(together["a.x_m"], alone["a.x_m"], atol=1e-8)
    np.testing.assert_allclose(together["b.x_m"], alone["b.x_m"], atol=1e-8)


@pytest.mark.parametrize("change,message", [
    (lambda d: d["groups"]["chain"].update(components=["a"]),
     r"groups.chain.components: expected two or more different components"),
    (lambda d: d["groups"]["chain"].update(components=["a", "zz"]),
     r"groups.chain.components: unknown component 'zz'"),
    (lambda d: d["groups"].update(other={"components": ["b", "a"]}),
     r"groups.other.components: 'b' is in group 'chain' already"),
    (lambda d: d["components"]["a"].update(relative_tolerance=1e-6),
     r"components.a.relative_tolerance: 'a' is integrated by group 'chain'"),
    (lambda d: d["components"]["b"].update(step_size_s=0.002),
     r"groups.chain: its components have different communication steps"),
    (lambda d: d["groups"].update(a={"components": ["a", "b"]}),
     r"groups.a: the name is taken"),
    (lambda d: d["groups"]["chain"].update(solver="rk4"),
     r"groups.chain: unknown keys"),
    (lambda d: d.update(faults=[{"signal": "a.x_m", "kind": "bias", "offset": 0.1}]),
     r"groups.chain: connection a.x_m -> b.x_other_m inside the group carries a fault"),
])
def test_bad_groups_are_refused_before_the_run(c_mass_fmu, change, message):
    doc = _chain(c_mass_fmu, stop_s=0.01)
    change(doc)
    with pytest.raises(CosimValueError, match=message):
        run_system(parse_system(doc), None, progress=False)


def test_a_co_simulation_component_cannot_join_a_group(c_mass_fmu, c_integrator_fmu):
    doc = _chain(c_mass_fmu, stop_s=0.01)
    doc["components"]["b"]["fmu"] = str(c_integrator_fmu)
    doc["components"]["b"]["start"] = {}
    doc["connections"] = [{"from": "b.source", "to": "a.force_in_N"}]
    doc["record"]["signals"] = ["a.x_m"]
    with pytest.raises(CosimValueError, match=r"groups.chain.components: 'b' is run as "
                                              r"co-simulation"):
        run_system(parse_system(doc), None, progress=False)


def test_a_discrete_connection_is_passed_in_the_event_that_changes_it(c_ball_fmu):
    # ball a bounces; each bounce kicks ball b (a.bounces -> b.kicks, an Integer input) in
    # the same event iteration, at the bounce's own time, not at a communication point
    g, e, kick = 9.81, 0.8, 1.0
    doc = {"simulation": {"step_size_s": 0.01, "stop_time_s": 2.0},
           "components": {"a": {"fmu": str(c_ball_fmu), "start": {"h0_m": 1.0}},
                          "b": {"fmu": str(c_ball_fmu), "start": {"h0_m": 100.0}}},
           "connections": [{"from": "a.bounces", "to": "b.kicks"}],
           "groups": {"pair": {"components": ["a", "b"], "relative_tolerance": 1e-10}},
           "record": {"signals": ["a.bounces", "b.h_m"]}}
    result = run_system(parse_system(doc), None, progress=False)
    t1 = np.sqrt(2 * 1.0 / g)
    bounce_times = [t1 + sum(2 * e**n * g * t1 / g for n in range(1, j + 1)) for j in range(6)]
    bounce_times = [tb for tb in bounce_times if tb < 2.0]
    t = result.time_s
    exact = 100.0 - g * t**2 / 2 + sum(np.where(t > tb, kick * (t - tb), 0.0)
                                        for tb in bounce_times)
    assert result["a.bounces"][-1] == len(bounce_times) == 3
    np.testing.assert_allclose(result["b.h_m"], exact, atol=1e-7)


def test_an_ssp_export_keeps_the_groups(c_mass_fmu, tmp_path):
    from cosim.ssp import export_ssp
    from cosim.system import load_system

    system = parse_system(_chain(c_mass_fmu, coupling=1e5, step_s=0.01, stop_s=0.2))
    back = load_system(export_ssp(system, tmp_path / "chain.ssp"))
    assert back.groups == system.groups
    a, b = (run_system(s, None, progress=False) for s in (system, back))
    np.testing.assert_array_equal(a["b.x_m"], b["b.x_m"])
