"""Edge cases of algebraic loops in strongly coupled groups, found in an audit: each test
failed before its fix (see the commit that added it).

The loop of :mod:`test_group_loops`: a mass whose coupling spring's far end is placed by a
static gain of that spring's force (``a.spring_force_N -> g.u``, ``g.y -> a.x_other_m``), so
``F = kc (G F + offset - x)``.
"""

from __future__ import annotations

import numpy as np

from cosim.master import run_system
from cosim.system import parse_system


def _loop(mass_fmu, gain_fmu, mass=None, gain=None, stop_time_s=1.0):
    return {"simulation": {"step_size_s": 0.01, "stop_time_s": stop_time_s},
            "components": {
                "a": {"fmu": str(mass_fmu), "start": {"k_coupling_N_per_m": 100.0, "x0_m": 0.1,
                                                      **(mass or {})}},
                "g": {"fmu": str(gain_fmu), "start": {"gain": 0.005, "offset": 0.02,
                                                      **(gain or {})}}},
            "connections": [{"from": "a.spring_force_N", "to": "g.u"},
                            {"from": "g.y", "to": "a.x_other_m"}],
            "groups": {"loop": {"components": ["a", "g"], "relative_tolerance": 1e-10}},
            "record": {"signals": ["a.x_m", "a.spring_force_N", "g.y"]}}


def test_a_loop_solved_to_its_rounding_noise_ends_the_event_iteration(c_mass_fmu, c_gain_fmu):
    # a mass 1 km from the origin, its spring's far end 1 km + G F away: F = kc (x_other - x)
    # is a difference of two 1 km values, so the torn value F has a residual of ~1e-12 N
    # (rounding, below LOOP_TOLERANCE but above LOOP_ROUNDING). Every solve took a Newton
    # step from the last solution, moving it by that noise, which the event iteration counted
    # as a change: "the group's connections still changing after 1000 event iterations" at
    # t = 0. With k_ground = 0 it is a 200 N/m spring to the offset: x = offset + 0.1 cos(w t)
    offset_m = 1000.0
    doc = _loop(c_mass_fmu, c_gain_fmu, mass={"x0_m": offset_m + 0.1, "k_ground_N_per_m": 0.0},
                gain={"offset": offset_m}, stop_time_s=0.5)
    result = run_system(parse_system(doc), None, progress=False)
    t = result.time_s
    np.testing.assert_allclose(result["a.x_m"], offset_m + 0.1 * np.cos(np.sqrt(200.0) * t),
                               rtol=0, atol=1e-7)
