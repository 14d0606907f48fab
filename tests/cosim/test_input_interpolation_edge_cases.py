"""Edge cases of interpolated inputs (``input_interpolation = "linear"``, cosim/input_lines.py):
connection transforms that depend on time, fault windows, and the combinations the main tests
(``test_input_interpolation.py``, whose system builder this reuses) do not reach.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_input_interpolation import SLOPE, STEP_S, _system

from cosim.errors import CosimValueError
from cosim.master import run_system
from cosim.system import parse_system

DRIFT_START_S = 0.3
DRIFT_RATE_PER_S = 5.0


@pytest.mark.parametrize("a_multiple,b_multiple", [(1, 1), (3, 3), (1, 2)])
def test_a_drift_fault_acts_on_each_sample_at_its_own_time(c_integrator_fmu, a_multiple,
                                                           b_multiple):
    # Gauss-Seidel, a first: b's line interpolates between a's outputs of its step's start
    # and end. The drift is a line in time too, so b integrates 1 + 2 t + r (t - s) exactly.
    # It was off by r * h_a per unit of time (worse than held): each sample was transformed
    # at the earlier step it reached b in, h_a before its own time.
    fault = {"signal": "a.source", "kind": "drift", "rate_per_s": DRIFT_RATE_PER_S,
             "start_s": DRIFT_START_S}
    result = run_system(_system(c_integrator_fmu, a_multiple=a_multiple,
                                b_multiple=b_multiple, faults=[fault]), None, progress=False)
    rows = (result.step_index % b_multiple == 0) | (result.step_index == result.step_index[-1])
    t = result.time_s[rows]
    drift = np.where(t > DRIFT_START_S, DRIFT_RATE_PER_S * (t - DRIFT_START_S) ** 2 / 2, 0.0)
    np.testing.assert_allclose(result["b.y"][rows], t + t**2 + drift, rtol=0, atol=1e-12)
    settled = t > DRIFT_START_S + 0.05
    np.testing.assert_allclose(result["b.du_seen"][rows][settled], SLOPE + DRIFT_RATE_PER_S,
                               rtol=1e-9)


def test_a_fault_on_a_line_from_a_coarser_source_is_refused(c_integrator_fmu):
    # its transforms would act on a's samples only (every 3 base steps), where held they act
    # at each of b's steps: a window or delay between two samples would act otherwise
    fault = {"signal": "a.source", "kind": "delay", "delay_s": 0.01}
    with pytest.raises(CosimValueError, match=r"components.b.input_interpolation: connection "
                                              r"a.source -> b.u carries a fault, and its "
                                              r"source steps every 3 base steps"):
        run_system(_system(c_integrator_fmu, a_multiple=3, faults=[fault]), None,
                   progress=False)
    # without the fault the same line runs
    run_system(_system(c_integrator_fmu, a_multiple=3, stop_s=0.1), None, progress=False)


@pytest.mark.parametrize("algorithm,b_first", [("gauss-seidel", False),
                                               ("gauss-seidel", True), ("jacobi", False)])
@pytest.mark.parametrize("b_multiple", [1, 2])
def test_a_nan_window_reaches_b_in_the_steps_it_does_held(c_integrator_fmu, algorithm,
                                                           b_first, b_multiple):
    # with the samples transformed at their own times, a line into the window (a finite and
    # a NaN sample) holds the sample nearest to b's step start: b gets NaN in the same steps
    # as held, whether the line would interpolate or extrapolate
    fault = {"signal": "a.source", "kind": "dropout", "mode": "nan", "start_s": 0.3,
             "end_s": 0.5}

    def nan_rows(interpolation):
        result = run_system(_system(c_integrator_fmu, algorithm=algorithm, b_first=b_first,
                                    b_multiple=b_multiple, interpolation=interpolation,
                                    faults=[fault]), None, progress=False)
        return result.step_index[np.isnan(result["b.u_end"])]

    held = nan_rows("hold")
    assert held.size > 0
    np.testing.assert_array_equal(nan_rows("linear"), held)


def _clock_system(integrator_fmu, clock_fmu, **clock):
    """a (source 1 + 2 t) -> the clock's u_mm, which it holds at each tick (every 15 ms, so
    inside the 10 ms communication steps)."""
    return parse_system({
        "simulation": {"step_size_s": STEP_S, "stop_time_s": 0.3},
        "components": {
            "a": {"fmu": str(integrator_fmu), "start": {"offset": 1.0, "slope_per_s": SLOPE}},
            "b": {"fmu": str(clock_fmu), "input_interpolation": "linear",
                  "start": {"period_s": 0.015, "first_tick_s": 0.015}, **clock}},
        "connections": [{"from": "a.source", "to": "b.u_mm"}],
        "record": {"signals": ["b.held_mm", "b.last_tick_s", "b.interface_kind"]}})


def test_an_fmu_with_both_interfaces_is_pointed_to_model_exchange(c_integrator_fmu,
                                                                  c_dual_clock_fmu):
    # its co-simulation interface takes no input derivatives (the default interface): the
    # refusal names the interface that would give b its lines, which then works
    with pytest.raises(CosimValueError, match=r'canInterpolateInputs.*use "hold", or '
                                              r'interface = "model-exchange"'):
        run_system(_clock_system(c_integrator_fmu, c_dual_clock_fmu), None, progress=False)
    result = run_system(_clock_system(c_integrator_fmu, c_dual_clock_fmu,
                                      interface="model-exchange"), None, progress=False)
    assert result["b.interface_kind"][-1] == 1  # model exchange
    ticked = result["b.last_tick_s"] > 0
    assert ticked.sum() > 10
    # each tick, a time event inside a step, holds the line's value at its own time
    np.testing.assert_allclose(result["b.held_mm"][ticked],
                               1 + SLOPE * result["b.last_tick_s"][ticked], rtol=0, atol=1e-12)
