"""Edge cases of interpolated inputs (``input_interpolation = "linear"``, cosim/input_lines.py):
connection transforms that depend on time, fault windows, and the combinations the main tests
(``test_input_interpolation.py``, whose system builder this reuses) do not reach.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_input_interpolation import SLOPE, _system

from cosim.master import run_system

DRIFT_START_S = 0.3
DRIFT_RATE_PER_S = 5.0


@pytest.mark.parametrize("a_multiple", [1, 3])
def test_a_drift_fault_acts_on_each_sample_at_its_own_time(c_integrator_fmu, a_multiple):
    # Gauss-Seidel, a first: b's line interpolates between a's outputs of its step's start
    # and end. The drift is a line in time too, so b integrates 1 + 2 t + r (t - s) exactly.
    # It was off by r * h_a per unit of time (worse than held): each sample was transformed
    # at the earlier step it reached b in, h_a before its own time.
    fault = {"signal": "a.source", "kind": "drift", "rate_per_s": DRIFT_RATE_PER_S,
             "start_s": DRIFT_START_S}
    result = run_system(_system(c_integrator_fmu, a_multiple=a_multiple, faults=[fault]),
                        None, progress=False)
    t = result.time_s
    drift = np.where(t > DRIFT_START_S, DRIFT_RATE_PER_S * (t - DRIFT_START_S) ** 2 / 2, 0.0)
    np.testing.assert_allclose(result["b.y"], t + t**2 + drift, rtol=0, atol=1e-12)
    settled = t > DRIFT_START_S + 0.05
    np.testing.assert_allclose(result["b.du_seen"][settled], SLOPE + DRIFT_RATE_PER_S,
                               rtol=1e-9)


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
