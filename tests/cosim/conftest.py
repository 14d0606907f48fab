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


@pytest.fixture(scope="session")
def c_oscillator_fmu(tmp_path_factory) -> Path:
    """The C test FMU (no Python inside): ``tests/cosim/c_fmus/cosimtest_oscillator.c``."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    from c_fmu_build import build_c_fmu

    return build_c_fmu("cosimtest_oscillator", tmp_path_factory.mktemp("c_fmus"))
