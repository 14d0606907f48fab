"""Edge cases of algebraic loops in strongly coupled groups, found in an audit: each test
failed before its fix (see the commit that added it).

The loop of :mod:`test_group_loops`: a mass whose coupling spring's far end is placed by a
static gain of that spring's force (``a.spring_force_N -> g.u``, ``g.y -> a.x_other_m``), so
``F = kc (G F + offset - x)``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import CosimRuntimeError, CosimValueError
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


def _with_model_description(fmu: Path, out: Path, old: bytes, new: bytes) -> Path:
    """A copy of ``fmu`` at ``out`` whose model description has ``old`` replaced by ``new``."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                assert data.count(old) == 1
                data = data.replace(old, new)
            dst.writestr(item, data)
    return out


@pytest.mark.parametrize("first", ["continuous loop", "discrete loop"])
def test_every_loop_through_a_discrete_value_is_refused(c_mass_fmu, c_gain_fmu, c_clock_fmu,
                                                        tmp_path, first):
    # a's spring force declared to depend on every input (no dependencies given), so the
    # continuous loop a.F -> g.u, g.y -> a.x_other_m shares the link a.F -> g.u with one through
    # the clock's held value: g.y -> clk.u_mm, clk.held_mm -> a.ground_offset_m. With the
    # continuous loop's links listed first, the search tore a.F -> g.u on it and then took
    # the torn link as the end of the other loop, whose discrete value it never looked at:
    # the group ran, the same system listed the other way round was refused
    mass = _with_model_description(c_mass_fmu, tmp_path / "mass.fmu",
                                   b'<Unknown index="13" dependencies="1 11"/>',
                                   b'<Unknown index="13"/>')
    doc = _loop(mass, c_gain_fmu, stop_time_s=0.1)
    doc["components"]["clk"] = {"fmu": str(c_clock_fmu),
                                "start": {"period_s": 0.05, "first_tick_s": 0.05}}
    through_clock = [{"from": "g.y", "to": "clk.u_mm"},
                     {"from": "clk.held_mm", "to": "a.ground_offset_m"}]
    doc["connections"] = (doc["connections"] + through_clock if first == "continuous loop"
                          else through_clock + doc["connections"])
    doc["groups"]["loop"]["components"].append("clk")
    with pytest.raises(CosimValueError, match=r"groups.loop: algebraic loop .* it passes "
                                              r"discrete values \(clk.held_mm->"
                                              r"a.ground_offset_m\)"):
        run_system(parse_system(doc), None, progress=False)


def test_an_unsolved_loop_names_its_own_components_and_connection(c_mass_fmu, c_gain_fmu):
    # the loop is between g1 and g2 (y1 = u1, y2 = u2: gain product 1, singular); the group's
    # first component, the mass, is not in it, but the error was raised as the mass's
    doc = {"simulation": {"step_size_s": 0.01, "stop_time_s": 0.1},
           "components": {"a": {"fmu": str(c_mass_fmu)},
                          "g1": {"fmu": str(c_gain_fmu), "start": {"offset": 1.0}},
                          "g2": {"fmu": str(c_gain_fmu)}},
           "connections": [{"from": "g1.y", "to": "g2.u"}, {"from": "g2.y", "to": "g1.u"},
                           {"from": "g2.y", "to": "a.x_other_m"}],
           "groups": {"loop": {"components": ["a", "g1", "g2"]}}}
    with pytest.raises(CosimRuntimeError, match=r"^component 'g(1|2)': the algebraic loop "
                                                r"torn at g(1|2).y -> g(1|2).u failed at "
                                                r"t=0.0 s \(its Jacobian is singular"):
        run_system(parse_system(doc), None, progress=False)


def test_a_loop_far_from_the_origin_is_solved_to_the_rounding_of_its_values(c_mass_fmu,
                                                                            c_gain_fmu):
    # 1e5 m from the origin the torn force (near 0 N) carries the positions' rounding noise,
    # ~1e-9 N: scaled by the force alone that is above the tolerance, and the run had failed
    # "not solved in 50 Newton iterations"; scaled by the loop's values it is rounding
    offset_m = 1e5
    doc = _loop(c_mass_fmu, c_gain_fmu, mass={"x0_m": offset_m + 0.1, "k_ground_N_per_m": 0.0},
                gain={"offset": offset_m}, stop_time_s=0.5)
    result = run_system(parse_system(doc), None, progress=False)
    t = result.time_s
    np.testing.assert_allclose(result["a.x_m"], offset_m + 0.1 * np.cos(np.sqrt(200.0) * t),
                               rtol=0, atol=1e-6)
