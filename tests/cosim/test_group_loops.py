"""Algebraic loops in strongly coupled groups: solved by Newton's method on a torn link.

A mass whose coupling spring's far end is placed by a static gain of that spring's force
(``a.spring_force_N -> g.u``, ``g.y -> a.x_other_m``; both outputs depend on their inputs at
once) is a loop: ``F = kc (x_other - x)``, ``x_other = G F + offset``, so ``F = kc (offset -
x) / (1 - kc G)``. With kc = 100 N/m and G = 0.005 m/N that is a 200 N/m spring to the
offset: ``x = x_e + (x0 - x_e) cos(sqrt(300) t)``, ``x_e = 200 offset / 300``.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.errors import CosimValueError
from cosim.master import run_system
from cosim.system import parse_system

OFFSET_M, X0_M = 0.02, 0.1


def _loop(mass_fmu, gain_fmu, gain=0.005, **simulation):
    return {"simulation": {"step_size_s": 0.01, "stop_time_s": 1.0, **simulation},
            "components": {
                "a": {"fmu": str(mass_fmu), "start": {"k_coupling_N_per_m": 100.0,
                                                      "x0_m": X0_M}},
                "g": {"fmu": str(gain_fmu), "start": {"gain": gain, "offset": OFFSET_M}}},
            "connections": [{"from": "a.spring_force_N", "to": "g.u"},
                            {"from": "g.y", "to": "a.x_other_m"}],
            "groups": {"loop": {"components": ["a", "g"], "relative_tolerance": 1e-10}},
            "record": {"signals": ["a.x_m", "a.spring_force_N", "g.y"]}}


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_an_algebraic_loop_is_solved_wherever_the_group_is_evaluated(c_mass_fmu, c_gain_fmu,
                                                                     algorithm):
    result = run_system(parse_system(_loop(c_mass_fmu, c_gain_fmu, algorithm=algorithm)),
                        None, progress=False)
    t = result.time_s
    x_e = 200.0 * OFFSET_M / 300.0
    np.testing.assert_allclose(result["a.x_m"], x_e + (X0_M - x_e) * np.cos(np.sqrt(300.0) * t),
                               rtol=0, atol=1e-8)
    # the loop's equations hold at every recorded point
    np.testing.assert_allclose(result["a.spring_force_N"], 200.0 * (OFFSET_M - result["a.x_m"]),
                               rtol=0, atol=1e-7)
    loops = result.metrics["components"]["a"]["model_exchange"]["algebraic_loops"]
    assert loops["torn_connections"] == 1
    # linear: one Newton step per solve
    assert loops["newton_iterations"] <= loops["solves"]


def test_a_loop_without_a_solution_is_reported(c_mass_fmu, c_gain_fmu):
    # kc G = 1: F = kc (G F + offset - x) has no solution for offset != x
    with pytest.raises(Exception, match=r"component 'g': the algebraic loop torn at "
                                        r"a.spring_force_N -> g.u failed at t=0.0 s \(its "
                                        r"Jacobian is singular"):
        run_system(parse_system(_loop(c_mass_fmu, c_gain_fmu, gain=0.01)), None,
                   progress=False)


def test_a_loop_through_a_discrete_value_is_refused(c_clock_fmu, c_gain_fmu):
    # the clock's held value depends on its input (no dependencies declared): held_mm -> g.u,
    # g.y -> clk.u_mm is a loop through a discrete output
    doc = {"simulation": {"step_size_s": 0.01, "stop_time_s": 0.1},
           "components": {"clk": {"fmu": str(c_clock_fmu),
                                  "start": {"period_s": 0.05, "first_tick_s": 0.05}},
                          "g": {"fmu": str(c_gain_fmu)}},
           "connections": [{"from": "clk.held_mm", "to": "g.u"},
                           {"from": "g.y", "to": "clk.u_mm"}],
           "groups": {"loop": {"components": ["clk", "g"]}}}
    with pytest.raises(CosimValueError, match=r"groups.loop: algebraic loop .* it passes "
                                              r"discrete values \(clk.held_mm->g.u\)"):
        run_system(parse_system(doc), None, progress=False)
