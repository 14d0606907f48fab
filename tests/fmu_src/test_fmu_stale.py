"""FMUs built from older FMU scripts than the installed fmu_src are flagged by the master."""

from __future__ import annotations

import zipfile

import pytest

from cosim.master import run_system
from cosim.stale import StaleFmuWarning, stale_script

pytestmark = pytest.mark.fmu


def _with_edited_script(src, dst, script):
    """Copy of the FMU ``src`` whose embedded ``script`` has one more line."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == f"resources/{script}":
                data += b"\n# an older build\n"
            zout.writestr(item, data)
    return dst


def test_a_fresh_build_is_current_and_an_edited_script_is_stale(built_fmus, tmp_path):
    fmu = built_fmus.fmus["BaselineController"]
    assert stale_script(fmu) is None
    old = _with_edited_script(fmu, tmp_path / "BaselineController.fmu",
                              "fmu_baseline_controller.py")
    msg = stale_script(old)
    assert msg is not None and "fmu_baseline_controller.py" in msg and "build-fmus" in msg
    assert stale_script(tmp_path / "missing.fmu") is None  # the loader reports that instead


def test_the_master_warns_and_notes_a_stale_fmu(built_fmus, tmp_path):
    old = _with_edited_script(built_fmus.fmus["BaselineController"],
                              tmp_path / "BaselineController.fmu", "fmu_baseline_controller.py")
    system = tmp_path / "system.toml"
    system.write_text(f"""
[simulation]
step_size_s = 0.001
stop_time_s = 0.02
[components.gait]
fmu = "{built_fmus.fmus['GaitSource'].as_posix()}"
[components.controller]
fmu = "{old.as_posix()}"
[[connections]]
from = "gait.heel_pressure_mbar"
to = "controller.heel_pressure_mbar"
""")
    with pytest.warns(StaleFmuWarning, match="other .likely older. FMU code"):
        res = run_system(system, progress=False)
    assert any("fmu_baseline_controller.py" in n for n in res.metrics["notes"])
