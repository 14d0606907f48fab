"""PipController.fmu in a C host (no Python host): same outputs as through fmpy."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from fmu_harness import run_controller
from fmu_synthetic_gait import synthetic_recording

pytestmark = pytest.mark.fmu

HERE = Path(__file__).resolve().parent
PROJECT_ROOT = HERE.parents[1]


def libpython() -> Path | None:
    """The shared libpython of this interpreter, or None if Python was built statically."""
    libdir = sysconfig.get_config_var("LIBDIR")
    name = sysconfig.get_config_var("LDLIBRARY")
    if not (libdir and name and name.endswith(".so")):
        return None
    path = Path(libdir) / name
    return path if path.is_file() else None


def fmpy_include() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def host_environment() -> dict[str, str]:
    """What a non-Python host process needs for our pythonfmu FMUs (see docs/FMUS.md)."""
    import numpy

    site_packages = Path(numpy.__file__).resolve().parents[1]
    env = dict(os.environ)
    env["LD_PRELOAD"] = str(libpython())
    env["PYTHONHOME"] = sys.base_prefix
    env["PYTHONPATH"] = os.pathsep.join([str(site_packages), str(PROJECT_ROOT)])
    env["PYTHONNOUSERSITE"] = "1"
    return env


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
@pytest.mark.skipif(libpython() is None, reason="this Python has no shared libpython")
@pytest.mark.parametrize("step_thread", ["main", "thread"])
def test_c_host_gives_the_same_outputs_as_fmpy(built_fmus, tmp_path, step_thread):
    """Stepped from the host's main thread or from a worker thread (as hosts that step FMUs in
    parallel do): the same outputs, and the process exits cleanly."""
    from fmpy import extract, read_model_description

    fmu = built_fmus.fmus["PipController"]
    exe = tmp_path / "host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Werror", "-I", str(fmpy_include()), "-o",
                    str(exe), str(HERE / "c_host" / "host.c"), "-ldl", "-lpthread"], check=True)
    rec = synthetic_recording(seed=11, duration_s=3.0, sample_period_s=0.001)
    inputs = rec.data[:, :8].copy()
    inputs[1000:1100, 4] = np.nan  # missing data must travel through C as well
    csv = tmp_path / "inputs.csv"
    np.savetxt(csv, inputs, delimiter=",", fmt="%.17g",
               header=",".join(rec.channel_names[:8]), comments="")

    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    in_names = [v.name for v in md.modelVariables if v.causality == "input"]
    out_names = [v.name for v in md.modelVariables
                 if v.causality == "output" and v.type == "Real"]
    unzip = Path(extract(str(fmu), str(tmp_path / "fmu")))
    result = subprocess.run(
        [str(exe), str(unzip), md.coSimulation.modelIdentifier, md.guid, str(csv), "0.001",
         ",".join(str(by_name[n].valueReference) for n in in_names),
         ",".join(str(by_name[n].valueReference) for n in out_names), step_thread],
        env=host_environment(), capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    c_out = np.loadtxt(result.stdout.splitlines(), delimiter=",", ndmin=2)

    _, py_out = run_controller(fmu, inputs, outputs=out_names)
    assert c_out.shape == py_out.shape == (3000, len(out_names))
    np.testing.assert_allclose(c_out, py_out, rtol=0, atol=1e-9)
    assert np.ptp(c_out[:, out_names.index("phase_pct")]) > 50  # it really walked


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
@pytest.mark.skipif(libpython() is None, reason="this Python has no shared libpython")
@pytest.mark.parametrize("name", ["GaitSource", "AnkleActuator", "BaselineController"])
def test_every_fmu_lets_a_c_host_exit_cleanly(built_fmus, tmp_path, name):
    """200 steps, terminate, free, exit: scipy's _uarray module (imported by the plant models)
    had freed an exception type twice when the embedded interpreter finalized, so a C host
    crashed at exit (GaitSource 6 of 6 runs, AnkleActuator 2 of 6; the PipController's run
    is the test above). Three runs each."""
    from fmpy import extract, read_model_description

    fmu = built_fmus.fmus[name]
    exe = tmp_path / "host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Werror", "-I", str(fmpy_include()), "-o",
                    str(exe), str(HERE / "c_host" / "host.c"), "-ldl", "-lpthread"], check=True)
    md = read_model_description(str(fmu))
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    csv = tmp_path / "inputs.csv"
    rows = np.zeros((200, max(len(inputs), 1)))
    np.savetxt(csv, rows, delimiter=",", fmt="%g",
               header=",".join(v.name for v in inputs) or "none", comments="")
    unzip = Path(extract(str(fmu), str(tmp_path / "fmu")))
    for _ in range(3):
        result = subprocess.run(
            [str(exe), str(unzip), md.coSimulation.modelIdentifier, md.guid, str(csv), "0.001",
             ",".join(str(v.valueReference) for v in inputs),
             ",".join(str(v.valueReference) for v in outputs)],
            env=host_environment(), capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, (result.returncode, result.stderr[-2000:])
        assert len(result.stdout.splitlines()) == 200
