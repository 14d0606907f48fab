"""Interpolated inputs (``input_interpolation = "linear"``): input derivatives for FMUs that
declare ``canInterpolateInputs``, checked with the C integrator FMU, whose output is the exact
integral of the line it was given over each step.

A source ``a.source = 1 + 2 t`` (a line) integrated by ``b``: with the right line, ``b.y`` is
``t + t**2`` exactly once ``b`` has two samples of the source (the first steps hold the only
one there is), whatever the order, the algorithm and the two components' steps. With a
quadratic source the error halves with the step when held (first order) and quarters when
interpolated (second order).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cosim.errors import CosimValueError
from cosim.master import run_system
from cosim.system import parse_system

STEP_S = 0.01
SLOPE = 2.0


def _system(fmu, *, algorithm="gauss-seidel", a_multiple=1, b_multiple=1,
            interpolation="linear", b_first=False, curvature=0.0, stop_s=1.05, step_s=STEP_S,
            faults=()):
    a = {"fmu": str(fmu), "step_size_s": a_multiple * step_s,
         "start": {"offset": 1.0, "slope_per_s": SLOPE, "curvature_per_s2": curvature}}
    b = {"fmu": str(fmu), "step_size_s": b_multiple * step_s,
         "input_interpolation": interpolation}
    connections = [{"from": "a.source", "to": "b.u"}]
    if b_first:  # b.y -> a.u closes a cycle that the order breaks before a: b steps first
        connections.append({"from": "b.y", "to": "a.u"})
    components = {"b": b, "a": a} if b_first else {"a": a, "b": b}
    return parse_system({
        "simulation": {"step_size_s": step_s, "stop_time_s": stop_s, "algorithm": algorithm},
        "components": components, "connections": connections,
        "record": {"signals": ["a.source", "b.y", "b.u_end", "b.du_seen",
                               "b.n_derivative_sets"]},
        "faults": list(faults)})


def _at_b_points(result, b_multiple):
    """Rows at b's communication points (and the stop time), where b's outputs are of that
    time."""
    k = result.step_index
    return (k % b_multiple == 0) | (k == k[-1])


# the start-up error of the linear source: -slope * T**2 / 2 with T the time b integrates a
# held value before it has two samples (0 when the first line interpolates)
CASES = {
    # (algorithm, a multiple, b multiple, b first): T in base steps
    ("gauss-seidel", 1, 1, False): 0, ("gauss-seidel", 1, 1, True): 1,
    ("gauss-seidel", 3, 1, False): 0, ("gauss-seidel", 3, 1, True): 1,
    ("gauss-seidel", 1, 2, False): 0, ("gauss-seidel", 1, 2, True): 2,
    ("gauss-seidel", 3, 2, False): 0, ("gauss-seidel", 3, 2, True): 2,
    ("jacobi", 1, 1, False): 1, ("jacobi", 3, 1, False): 3, ("jacobi", 1, 2, False): 2,
    ("jacobi", 3, 2, False): 4,
}


@pytest.mark.parametrize("case", sorted(CASES), ids=lambda c: "-".join(map(str, c)))
def test_a_line_is_integrated_exactly_after_start_up(c_integrator_fmu, case):
    algorithm, a_multiple, b_multiple, b_first = case
    result = run_system(_system(c_integrator_fmu, algorithm=algorithm, a_multiple=a_multiple,
                                b_multiple=b_multiple, b_first=b_first), None, progress=False)
    assert result.plan.order == (("b", "a") if b_first else ("a", "b"))
    rows = _at_b_points(result, b_multiple)
    t = result.time_s[rows]
    error = result["b.y"][rows] - (t + t**2)
    start_up_s = CASES[case] * STEP_S
    settled = t > 0.1
    np.testing.assert_allclose(error[settled], -SLOPE * start_up_s**2 / 2, rtol=0, atol=1e-12)
    # the derivative b was given: the source's slope once it has two samples
    np.testing.assert_allclose(result["b.du_seen"][rows][settled], SLOPE, rtol=0, atol=1e-9)
    # one fmi2SetRealInputDerivatives per b step (105 base steps)
    assert result["b.n_derivative_sets"][-1] == -(-105 // b_multiple)


def test_the_same_systems_held_are_first_order_off_and_never_set_a_derivative(
        c_integrator_fmu):
    for algorithm, b_first in (("gauss-seidel", False), ("gauss-seidel", True), ("jacobi", False)):
        result = run_system(_system(c_integrator_fmu, algorithm=algorithm, b_first=b_first,
                                    interpolation="hold"), None, progress=False)
        t = result.time_s
        error = result["b.y"] - (t + t**2)
        # a held value one step early or late: off by slope * h / 2 per unit of time
        assert abs(abs(error[-1]) - SLOPE * STEP_S / 2 * t[-1]) < 2e-3, (algorithm, error[-1])
        assert result["b.n_derivative_sets"][-1] == 0
        assert np.all(result["b.du_seen"] == 0.0)


@pytest.mark.parametrize("algorithm,b_first", [("gauss-seidel", False),
                                               ("gauss-seidel", True), ("jacobi", False)])
def test_interpolation_is_second_order_where_holding_is_first(c_integrator_fmu, algorithm,
                                                             b_first):
    # source 1 + 2 t + 3 t^2, integral t + t^2 + t^3
    def error(interpolation, step_s):
        result = run_system(_system(c_integrator_fmu, algorithm=algorithm, b_first=b_first,
                                    interpolation=interpolation, curvature=3.0, stop_s=1.0,
                                    step_s=step_s), None, progress=False)
        return abs(result["b.y"][-1] - 3.0)

    for interpolation, order in (("hold", 1), ("linear", 2)):
        errors = [error(interpolation, h) for h in (0.02, 0.01, 0.005)]
        ratios = [errors[i] / errors[i + 1] for i in range(2)]
        assert all(abs(np.log2(r) - order) < 0.05 for r in ratios), (interpolation, errors)
    assert error("linear", 0.01) < error("hold", 0.01) / 20


def test_a_non_finite_sample_is_passed_held_with_derivative_zero(c_integrator_fmu):
    # a NaN dropout on the source: the FMU refuses a non-finite derivative with fmi2Error, so
    # the run ending shows none was set; the held NaN is what b integrates in the window
    fault = {"signal": "a.source", "kind": "dropout", "mode": "nan", "start_s": 0.3,
             "end_s": 0.5}
    result = run_system(_system(c_integrator_fmu, faults=[fault]), None, progress=False)
    t = result.time_s
    window = (t > 0.32) & (t < 0.5)
    assert np.all(result["b.du_seen"][window] == 0.0)
    assert np.all(np.isnan(result["b.u_end"][window]))
    before = t < 0.3
    np.testing.assert_allclose(result["b.y"][before], (t + t**2)[before], atol=1e-12)


def test_connection_transforms_apply_to_the_samples(c_integrator_fmu):
    # a connection transform (here a gain fault of 10) scales the samples, so the slope too
    fault = {"signal": "a.source", "kind": "gain", "factor": 10.0}
    result = run_system(_system(c_integrator_fmu, faults=[fault]), None, progress=False)
    t = result.time_s
    np.testing.assert_allclose(result["b.y"], 10 * (t + t**2), rtol=0, atol=1e-11)
    np.testing.assert_allclose(result["b.du_seen"][t > 0.05], 10 * SLOPE, rtol=1e-12)


def test_refused_where_it_cannot_work(c_integrator_fmu, c_oscillator_fmu, c_ball_fmu,
                                      c_fmi3_fmu):
    def system(comp, connections, **extra):
        return parse_system({"simulation": {"step_size_s": STEP_S, "stop_time_s": 0.1},
                             "components": {"a": {"fmu": str(c_integrator_fmu)},
                                            "b": {**comp, **extra}},
                             "connections": connections})

    with pytest.raises(CosimValueError, match="does not declare canInterpolateInputs"):
        run_system(system({"fmu": str(c_oscillator_fmu)}, [{"from": "a.source",
                                                             "to": "b.force_N"}],
                          input_interpolation="linear"), None, progress=False)
    with pytest.raises(CosimValueError, match="no connection reaches a continuous Real input"):
        run_system(system({"fmu": str(c_ball_fmu)}, [], input_interpolation="linear"), None,
                   progress=False)
    with pytest.raises(CosimValueError, match="an FMI 3.0 co-simulation FMU"):
        run_system(system({"fmu": str(c_fmi3_fmu)}, [], input_interpolation="linear"), None,
                   progress=False)
    with pytest.raises(CosimValueError, match="no connection reaches a continuous Real input"):
        run_system(system({"fmu": str(c_integrator_fmu)}, [], input_interpolation="linear"),
                   None, progress=False)
    with pytest.raises(CosimValueError, match=r"input_interpolation: expected one of \['hold', "
                                              r"'linear'\], got 'cubic'"):
        system({"fmu": str(c_integrator_fmu)}, [], input_interpolation="cubic")


def test_the_run_notes_which_inputs_are_interpolated(c_integrator_fmu):
    result = run_system(_system(c_integrator_fmu, stop_s=0.05), None, progress=False)
    assert any('input_interpolation = "linear"' in n and "a.source->b.u" in n
               for n in result.plan.notes)


def test_ssp_export_keeps_the_setting(c_integrator_fmu, tmp_path):
    from cosim.ssp import export_ssp
    from cosim.system import load_system

    ssp = export_ssp(_system(c_integrator_fmu, stop_s=0.2), tmp_path / "lines.ssp")
    back = load_system(ssp)
    assert back.component("b").input_interpolation == "linear"
    assert back.component("a").input_interpolation == "hold"
    t = run_system(back, None, progress=False)
    assert abs(t["b.y"][-1] - (0.2 + 0.04)) < 1e-12


def test_the_libcosim_cross_check_refuses_interpolated_inputs(c_integrator_fmu):
    pytest.importorskip("libcosimpy")
    from cosim.libcosim_engine import run_with_libcosim

    with pytest.raises(CosimValueError, match="input derivatives"):
        run_with_libcosim(_system(c_integrator_fmu, stop_s=0.05))


def test_every_combination_of_order_and_steps_runs(c_integrator_fmu):
    # the newest-sample bookkeeping over mixed steps, stop times not a multiple of either
    for a_m, b_m, stop_s in itertools.product((1, 2, 5), (1, 3), (0.07, 0.1)):
        result = run_system(_system(c_integrator_fmu, a_multiple=a_m, b_multiple=b_m,
                                    stop_s=stop_s), None, progress=False)
        t = result.time_s[-1]
        assert abs(result["b.y"][-1] - (t + t**2)) < 1e-12, (a_m, b_m, stop_s)


G_MPS2 = 9.81


def _ball_error(ball_fmu, integrator_fmu, algorithm, interpolation, step_s):
    """Max error of the model-exchange ball's height, accelerated by ``1 + 2 t`` from the
    integrator's source: ``h = 10 + (1 - g) t**2 / 2 + t**3 / 3`` (no bounce within 1 s)."""
    result = run_system(parse_system({
        "simulation": {"step_size_s": step_s, "stop_time_s": 1.0, "algorithm": algorithm},
        "components": {
            "a": {"fmu": str(integrator_fmu), "start": {"offset": 1.0, "slope_per_s": SLOPE}},
            "b": {"fmu": str(ball_fmu), "relative_tolerance": 1e-10,
                  "input_interpolation": interpolation,
                  "start": {"h0_m": 10.0, "g_mps2": G_MPS2}}},
        "connections": [{"from": "a.source", "to": "b.accel_in_mps2"}],
        "record": {"signals": ["b.h_m"]}}), None, progress=False)
    t = result.time_s
    return np.max(np.abs(result["b.h_m"] - (10 + (1 - G_MPS2) * t**2 / 2 + t**3 / 3)))


def test_a_model_exchange_input_follows_the_line_inside_the_step(c_ball_fmu, c_integrator_fmu):
    # Gauss-Seidel, source first: the line interpolates, so the ball sees 1 + 2 t exactly
    # and its height is off by the integrator's tolerance only; held, by a first-order error
    held = _ball_error(c_ball_fmu, c_integrator_fmu, "gauss-seidel", "hold", 0.02)
    line = _ball_error(c_ball_fmu, c_integrator_fmu, "gauss-seidel", "linear", 0.02)
    assert held > 9e-3
    assert line < 1e-6
    # Jacobi: extrapolated lines; what is left is the first step's held value, slope h^2 / 2
    # in velocity, second order in the step
    errors = [_ball_error(c_ball_fmu, c_integrator_fmu, "jacobi", "linear", h)
              for h in (0.02, 0.01)]
    np.testing.assert_allclose(errors, [SLOPE * h**2 / 2 for h in (0.02, 0.01)], rtol=0.02)
    assert _ball_error(c_ball_fmu, c_integrator_fmu, "jacobi", "hold", 0.02) > 9e-3
