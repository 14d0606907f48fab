"""Cross-check against an independent engine: libcosim (Open Simulation Platform).

libcosim's fixed-step algorithm is Jacobi-like (all slaves step from t_k, outputs are
transferred after the step), so it is compared with our master's Jacobi mode, where the
trajectories must agree to rounding (tolerance 1e-12 absolute + 1e-12 relative; measured
difference ~1e-17, from t being passed as ns * 1e-9 vs ns / 1e9). Against our Gauss-Seidel mode
the trajectories differ by exactly one communication step per forward connection on the path.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("libcosimpy")

from cosim.libcosim_engine import run_with_libcosim  # noqa: E402
from cosim.master import run_system  # noqa: E402

pytestmark = pytest.mark.fmu

ATOL = RTOL = 1e-12

SYSTEM = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.5
[components.sensor]
fmu = "{source}"
start = { step_time_s = 0.1, amplitude = 2.0, ramp_per_s = 0.5, offset = -0.25 }
[components.can]
fmu = "{delay}"
start = { delay_steps = 7, gain = 1.5 }
[components.actuator]
fmu = "{delay}"
start = { gain = -0.5 }
[components.load]
fmu = "{counter}"
[[connections]]
from = "sensor.y"
to = "can.u"
[[connections]]
from = "sensor.y_int"
to = "can.u_int"
[[connections]]
from = "can.y"
to = "actuator.u"
[[connections]]
from = "can.y_int"
to = "actuator.u_int"
[[connections]]
from = "actuator.y"
to = "load.u"
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory, cosim_fmus):
    text = SYSTEM
    for key, path in cosim_fmus.items():
        text = text.replace("{" + key + "}", path.as_posix())
    path = tmp_path_factory.mktemp("lc") / "system.toml"
    path.write_text(text)
    return (run_with_libcosim(path), run_system(path, progress=False, algorithm="jacobi"),
            run_system(path, progress=False))


def test_libcosim_times_are_integer_nanoseconds_on_our_grid(runs):
    lc, ours, _ = runs
    np.testing.assert_array_equal(lc["time_ns"], np.arange(501, dtype=np.int64) * 1_000_000)
    np.testing.assert_array_equal(lc["time_s"], ours.time_s)


def test_libcosim_agrees_with_our_jacobi_mode(runs):
    lc, ours, _ = runs
    compared = [s for s in lc if not s.startswith("time_")]
    assert {"sensor.y", "can.y", "actuator.y", "load.acc", "can.y_int", "load.calls"} <= set(
        compared)
    assert not any(s.endswith("_bool") for s in compared)  # libcosim records no Booleans
    for s in compared:
        np.testing.assert_allclose(lc[s], ours[s], atol=ATOL, rtol=RTOL, err_msg=s)
    # the comparison is not vacuous: signals move
    assert np.ptp(lc["actuator.y"]) > 1.0 and lc["load.acc"][-1] != 0.0


def test_gauss_seidel_leads_jacobi_by_one_step_per_connection(runs):
    lc, _, gs = runs
    # sensor -> can -> actuator: two connections, so GS is 2 steps ahead of Jacobi there
    # (after the delay line has filled: Jacobi's first can output is sensor(t_0), which
    # Gauss-Seidel never passes on because can's first step already sees sensor(t_1))
    start = 8 + 2
    np.testing.assert_allclose(gs["actuator.y"][start:-2], lc["actuator.y"][start + 2:],
                               atol=ATOL)
    np.testing.assert_allclose(gs["can.y"][start:-1], lc["can.y"][start + 1:], atol=ATOL)
    assert not np.allclose(gs["actuator.y"], lc["actuator.y"], atol=1e-6)


def test_libcosim_agrees_with_our_jacobi_mode_on_a_c_fmu(write_system, c_oscillator_fmu):
    """The same on an FMU with no Python inside, fed by Real, Integer and Boolean connections
    (``test_master_c_fmu.py``: the step source drives the C oscillator into the counter)."""
    from test_master_c_fmu import DRIVEN

    path = write_system(DRIVEN.replace("{osc}", c_oscillator_fmu.as_posix()))
    lc = run_with_libcosim(path)
    ours = run_system(path, progress=False, algorithm="jacobi")
    np.testing.assert_array_equal(lc["time_ns"], ours.step_index * 1_000_000)
    for s in ("src.y", "osc.x_m", "osc.v_mps", "osc.n_steps", "cnt.acc"):
        np.testing.assert_allclose(lc[s], ours[s], rtol=RTOL, atol=ATOL, err_msg=s)
    assert np.ptp(ours["osc.x_m"]) > 0.5  # the force did move it
