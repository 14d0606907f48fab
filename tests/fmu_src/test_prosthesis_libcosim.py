"""The shipped prosthesis systems (``systems/prosthesis.toml``, ``prosthesis_baseline.toml``)
with this project's four FMUs, run by an independent engine: libcosim (Open Simulation
Platform, via libcosimpy), against our master.

libcosim's fixed-step algorithm is Jacobi (every connection adds one communication step), so it
is compared with our ``algorithm = "jacobi"``. Stated tolerance: 1e-9 absolute plus 1e-9
relative on every recorded Real signal, the Integer status word exactly. Measured on 3 s of
walking: at most 2e-12 (the actuator's angle; libcosim passes the time as ``ns * 1e-9``, we
as ``ns / 1e9``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("libcosimpy")

from cosim.libcosim_engine import run_with_libcosim  # noqa: E402
from cosim.master import run_system  # noqa: E402

pytestmark = pytest.mark.fmu

SYSTEMS = Path(__file__).resolve().parents[2] / "systems"
ATOL = RTOL = 1e-9
STOP_S = 3.0


def _system_with(built_fmus, name: str, tmp_path: Path) -> Path:
    """The shipped system file with its FMU paths pointing at this session's build."""
    text = (SYSTEMS / name).read_text(encoding="utf-8")
    for fmu_name, path in built_fmus.fmus.items():
        text = text.replace(f"../out/fmus/{fmu_name}.fmu", path.as_posix())
    assert "../out/fmus" not in text
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", ["prosthesis.toml", "prosthesis_baseline.toml"])
def test_libcosim_runs_the_prosthesis_system_as_our_jacobi_mode(built_fmus, tmp_path, name):
    system = _system_with(built_fmus, name, tmp_path)
    lc = run_with_libcosim(system, stop_time_s=STOP_S)
    ours = run_system(system, stop_time_s=STOP_S, progress=False, algorithm="jacobi")
    np.testing.assert_array_equal(lc["time_ns"], ours.step_index * 1_000_000)
    compared = [s for s in lc if not s.startswith("time_")]
    assert {"gait.ankle_angle_deg", "controller.ankle_angle_cmd_deg",
            "plant.ankle_angle_deg", "plant.motor_current_A"} <= set(compared)
    for s in compared:
        np.testing.assert_allclose(lc[s], ours[s], rtol=RTOL, atol=ATOL, err_msg=s)
    if "controller.status" in compared:
        np.testing.assert_array_equal(lc["controller.status"], ours["controller.status"])
    # not vacuous: the prosthesis walks (the ankle swings through tens of degrees)
    assert np.ptp(ours["plant.ankle_angle_deg"]) > 15.0


def test_libcosim_runs_the_prosthesis_system_from_its_ssp_export(built_fmus, tmp_path):
    """The same system exported by ``pipcosim export-ssp`` and read by libcosim itself
    (components, start values, connections and step from the archive)."""
    import dataclasses

    from cosim.libcosim_engine import run_ssp_with_libcosim
    from cosim.ssp import export_ssp
    from cosim.system import load_system

    system = load_system(_system_with(built_fmus, "prosthesis.toml", tmp_path))
    # 3 s of it, without the tracking metric that starts at 5 s
    system = dataclasses.replace(system.with_stop_time(STOP_S), metrics=())
    ssp = export_ssp(system, tmp_path / "prosthesis.ssp")
    lc = run_ssp_with_libcosim(ssp)
    ours = run_system(system, progress=False, algorithm="jacobi")
    for s in ("gait.ankle_angle_deg", "controller.ankle_angle_cmd_deg", "plant.ankle_angle_deg"):
        np.testing.assert_allclose(lc[s], ours[s], rtol=RTOL, atol=ATOL, err_msg=s)
    assert np.ptp(ours["plant.ankle_angle_deg"]) > 15.0
