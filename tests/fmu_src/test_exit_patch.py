"""The built FMUs' Linux binaries release pythonfmu's interpreter state once at exit."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu_src.exit_patch import ON_UNLOAD_SYMBOL, drop_unload_finalizer, finalizers, symbol_address

pytestmark = pytest.mark.fmu

PRISTINE = (Path(__import__("pythonfmu").__file__).parent / "resources" / "binaries" / "linux64"
            / "libpythonfmu-export.so")


def _binary(fmu: Path) -> bytes:
    with zipfile.ZipFile(fmu) as zf:
        (name,) = [n for n in zf.namelist() if n.startswith("binaries/linux64/")]
        return zf.read(name)


@pytest.mark.skipif(not PRISTINE.is_file(), reason="no pythonfmu Linux binary on this platform")
def test_pythonfmu_s_binary_has_the_finalizer_and_the_built_fmus_do_not(built_fmus):
    pristine = PRISTINE.read_bytes()
    target = symbol_address(pristine)
    assert target is not None and finalizers(pristine)[-1] == target
    patched, reason = drop_unload_finalizer(pristine)
    assert reason is None and len(patched) == len(pristine)
    assert finalizers(patched) == finalizers(pristine)[:-1]
    assert drop_unload_finalizer(patched)[1] is not None  # nothing left to drop
    for name, fmu in built_fmus.fmus.items():
        binary = _binary(fmu)
        assert target not in finalizers(binary), name
        assert len(finalizers(binary)) == len(finalizers(pristine)) - 1, name


def test_other_files_are_left_as_they_are():
    junk = b"not an ELF file at all"
    assert drop_unload_finalizer(junk) == (junk, drop_unload_finalizer(junk)[1])
    assert "not an ELF" in drop_unload_finalizer(junk)[1]
    python = Path(sys.executable).resolve().read_bytes()
    same, reason = drop_unload_finalizer(python)
    assert same == python and ON_UNLOAD_SYMBOL in reason


def test_a_host_that_exits_with_the_library_loaded_exits_cleanly(built_fmus, tmp_path):
    """Four BaselineController instances stepped over heel strikes, freed without unloading
    the library, then a garbage collection: with pythonfmu's binary as shipped 20 of 20 such
    processes aborted at exit ("corrupted double-linked list"). No scipy before the first
    FMU call (loading it first had hidden the abort)."""
    heel = np.zeros(3000)
    for k in range(0, 3000, 1100):  # a heel strike every 1.1 s, 0.6 s of stance
        heel[k : k + 600] = 300.0 * np.sin(np.linspace(0.0, np.pi, 600))
    np.save(tmp_path / "heel.npy", heel)
    script = tmp_path / "host.py"
    script.write_text(textwrap.dedent(f"""
        import gc, sys
        import numpy as np
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from fmu_harness import FmuInstance
        assert "scipy" not in sys.modules
        heel = np.load({str(tmp_path / "heel.npy")!r})
        for i in range(4):
            inst = FmuInstance({str(built_fmus.fmus["BaselineController"])!r}, f"b{{i}}")
            inst.instantiate()
            inst.initialize({{}})
            vr = inst.vr("heel_pressure_mbar")
            for k in range(heel.size):
                inst.fmu.setReal([vr], [float(heel[k])])
                inst.fmu.doStep(k * 0.001, 0.001)
                inst.get("ankle_angle_cmd_deg")
            inst.close()  # fmi2FreeInstance only: the library stays loaded
            del inst
        gc.collect()
        print("done", flush=True)
    """), encoding="utf-8")
    for _ in range(2):
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "done" in proc.stdout
