"""Session fixtures of the cosim tests: the test FMUs are built once per session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FMU_SCRIPTS = {
    "source": "cosimtest_step_source.py",
    "delay": "cosimtest_delay.py",
    "counter": "cosimtest_counter.py",
    "lapack": "cosimtest_lapack.py",
    "fatal": "cosimtest_fatal.py",
}
FMU_FILES = {
    "source": "CosimtestStepSource.fmu",
    "delay": "CosimtestDelay.fmu",
    "counter": "CosimtestCounter.fmu",
    "lapack": "CosimtestLapack.fmu",
    "fatal": "CosimtestFatal.fmu",
}


def _build(script: Path, out_dir: Path) -> None:
    try:  # the FMU engineer's builder, when it exists
        from fmu_src.build import build_fmu  # type: ignore[attr-defined]
    except ImportError:
        build_fmu = None
    if build_fmu is not None:
        build_fmu(script, out_dir)
        return
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                    str(out_dir)], check=True, capture_output=True, text=True)


@pytest.fixture(scope="session")
def cosim_fmus(tmp_path_factory) -> dict[str, Path]:
    """Paths of the built test FMUs: ``{"source", "delay", "counter", "lapack", "fatal"}``."""
    out = tmp_path_factory.mktemp("cosim_fmus")
    here = Path(__file__).parent / "fmus"
    for script in FMU_SCRIPTS.values():
        _build(here / script, out)
    paths = {key: out / name for key, name in FMU_FILES.items()}
    for p in paths.values():
        assert p.is_file(), f"test FMU not built: {p}"
    return paths


@pytest.fixture(scope="session")
def plant_fmus(tmp_path_factory) -> dict[str, Path]:
    """The project's GaitSource and AnkleActuator FMUs (they need no model file), built once
    per session: ``{"GaitSource", "AnkleActuator"}``."""
    from fmu_src.build_all import build_all_fmus

    out = tmp_path_factory.mktemp("plant_fmus")
    return build_all_fmus(out / "no_model.npz", out, ("GaitSource", "AnkleActuator"))


PLANT_SYSTEM = """
[simulation]
step_size_s = 0.001
stop_time_s = 0.01
[components.gait]
fmu = "{GaitSource}"
start = {{ GAIT }}
[components.act]
fmu = "{AnkleActuator}"
start = {{ ACT }}
[[connections]]
from = "gait.load_torque_Nm"
to = "act.load_torque_Nm"
"""
"""The walker's load torque into the actuator (``GAIT`` / ``ACT``: their start values)."""


@pytest.fixture
def write_plant_system(tmp_path, plant_fmus):
    """Write ``tmp_path/system.toml``, :data:`PLANT_SYSTEM` with the given start values of
    ``gait`` and ``act`` (TOML inline-table text). Returns the file's path."""

    def write(gait: str = "subject_seed = 1", act: str = "seed = 1") -> Path:
        text = PLANT_SYSTEM.format(**{k: p.as_posix() for k, p in plant_fmus.items()})
        path = tmp_path / "system.toml"
        path.write_text(text.replace("GAIT", gait).replace("ACT", act), encoding="utf-8")
        return path

    return write


@pytest.fixture
def write_system(tmp_path, cosim_fmus):
    """Write a system file into ``tmp_path``; ``{source}``/``{delay}``/``{counter}`` in the
    text (and ``{lapack}``) are replaced by the FMU paths. Returns the file's path."""

    def write(text: str, name: str = "system.toml") -> Path:
        for key, path in cosim_fmus.items():
            text = text.replace("{" + key + "}", path.as_posix())
        p = tmp_path / name
        p.write_text(text, encoding="utf-8")
        return p

    return write


def _c_fmu(model_identifier: str, out_dir: Path) -> Path:
    """A C test FMU of ``tests/cosim/c_fmus`` built into ``out_dir`` (skips without gcc)."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    from c_fmu_build import build_c_fmu

    return build_c_fmu(model_identifier, out_dir)


@pytest.fixture(scope="session")
def c_oscillator_fmu(tmp_path_factory) -> Path:
    """The C test FMU (no Python inside): ``tests/cosim/c_fmus/cosimtest_oscillator.c``."""
    return _c_fmu("cosimtest_oscillator", tmp_path_factory.mktemp("c_fmus"))


@pytest.fixture(scope="session")
def c_ball_fmu(tmp_path_factory) -> Path:
    """The C model-exchange test FMU: ``tests/cosim/c_fmus/cosimtest_ball.c``."""
    return _c_fmu("cosimtest_ball", tmp_path_factory.mktemp("c_me_fmus"))


@pytest.fixture(scope="session")
def c_fmi3_fmu(tmp_path_factory) -> Path:
    """The C FMI 3.0 co-simulation test FMU: ``tests/cosim/c_fmus/cosimtest_fmi3.c``."""
    return _c_fmu("cosimtest_fmi3", tmp_path_factory.mktemp("c_fmi3_fmus"))


@pytest.fixture(scope="session")
def c_fmi3_ball_fmu(tmp_path_factory) -> Path:
    """The C FMI 3.0 model-exchange test FMU (a bouncing ball):
    ``tests/cosim/c_fmus/cosimtest_fmi3_ball.c``."""
    return _c_fmu("cosimtest_fmi3_ball", tmp_path_factory.mktemp("c_fmi3_ball_fmus"))


@pytest.fixture(scope="session")
def c_integrator_fmu(tmp_path_factory) -> Path:
    """The C co-simulation test FMU that takes input derivatives (an exact integrator of its
    interpolated input, and a polynomial source): ``tests/cosim/c_fmus/cosimtest_integrator.c``."""
    return _c_fmu("cosimtest_integrator", tmp_path_factory.mktemp("c_integrator_fmus"))


@pytest.fixture(scope="session")
def c_mass_fmu(tmp_path_factory) -> Path:
    """The C model-exchange test FMU of one mass of a chain of masses and springs (for
    groups): ``tests/cosim/c_fmus/cosimtest_mass.c``."""
    return _c_fmu("cosimtest_mass", tmp_path_factory.mktemp("c_mass_fmus"))


@pytest.fixture(scope="session")
def c_gain_fmu(tmp_path_factory) -> Path:
    """The C model-exchange test FMU of a static gain with direct feedthrough (algebraic
    loops in groups): ``tests/cosim/c_fmus/cosimtest_gain.c``."""
    return _c_fmu("cosimtest_gain", tmp_path_factory.mktemp("c_gain_fmus"))


@pytest.fixture(scope="session")
def c_clock_fmu(tmp_path_factory) -> Path:
    """The C model-exchange test FMU without continuous states or event indicators (time
    events only): ``tests/cosim/c_fmus/cosimtest_clock.c``."""
    return _c_fmu("cosimtest_clock", tmp_path_factory.mktemp("c_clock_fmus"))


@pytest.fixture(scope="session")
def c_dual_clock_fmu(c_clock_fmu, tmp_path_factory) -> Path:
    """The clock FMU with both interfaces, each its own model identifier: co-simulation
    ``cosimtest_clock_cs`` and model exchange ``cosimtest_clock`` (one binary under both
    names; its output ``interface_kind`` says which one was instantiated)."""
    import zipfile

    out = tmp_path_factory.mktemp("c_dual_fmus") / "cosimtest_clock_dual.fmu"
    with zipfile.ZipFile(c_clock_fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"<ModelExchange ", b'<CoSimulation modelIdentifier='
                                    b'"cosimtest_clock_cs" canHandleVariableCommunicationStep'
                                    b'Size="true" canNotUseMemoryManagementFunctions="true"/>'
                                    b"\n  <ModelExchange ")
            dst.writestr(item, data)
            if item.filename == "binaries/linux64/cosimtest_clock.so":
                dst.writestr("binaries/linux64/cosimtest_clock_cs.so", data)
    return out
