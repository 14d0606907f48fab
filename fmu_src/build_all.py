"""Build all four FMUs of the project from one trained model file."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from fmu_src.build import build_fmu
from fmu_src.errors import FmuBuildError

HERE = Path(__file__).resolve().parent

FMU_SCRIPTS: dict[str, str] = {
    "PipController": "fmu_pip_controller.py",
    "BaselineController": "fmu_baseline_controller.py",
    "AnkleActuator": "fmu_ankle_actuator.py",
    "GaitSource": "fmu_gait_source.py",
}
"""FMU model name -> script in :mod:`fmu_src` (each script a unique module name)."""

PIP_MODEL_RESOURCE = "pip_controller_model.npz"
BASELINE_RESOURCE = "baseline_trajectory.npz"
BASELINE_POINTS = 200
"""Samples of the mean ankle trajectory over 0..100 % phase in the baseline resource."""


def _load_model(model_path: Path):
    from pip_model.primitive import PeriodicInteractionPrimitive

    if not model_path.is_file():
        raise FmuBuildError(f"model file not found: expected a .npz PIP model, got {model_path}")
    try:
        return PeriodicInteractionPrimitive.load(model_path)
    except (ValueError, OSError, KeyError) as exc:
        raise FmuBuildError(f"model file {model_path} is not a valid PIP model: {exc}") from exc


def write_baseline_trajectory(pip, path: Path, n_points: int = BASELINE_POINTS) -> Path:
    """Write the baseline controller's resource from a fitted PIP.

    Parameters
    ----------
    pip : PeriodicInteractionPrimitive
        Fitted model; its first control channel is played back.
    path : Path
        Output ``.npz`` (arrays ``ankle_angle_deg`` shape (n_points,) over phase
        ``linspace(0, 100, n_points, endpoint=False)`` and scalar ``mean_stride_duration_s``).
    n_points : int
        Number of phase samples.

    Returns
    -------
    Path
        ``path``.
    """
    channel = pip.control_names[0]
    traj = np.asarray(pip.predict_mean_trajectory(channel, n_points), dtype=float)
    np.savez(path, ankle_angle_deg=traj,
             phase_pct=np.linspace(0.0, 100.0, n_points, endpoint=False),
             mean_stride_duration_s=np.float64(pip.mean_stride_duration_s),
             channel=np.array(channel))
    return path


def build_all_fmus(model_path: Path | str, out_dir: Path | str,
                   names: tuple[str, ...] | None = None) -> dict[str, Path]:
    """Build PipController, BaselineController, AnkleActuator and GaitSource.

    Parameters
    ----------
    model_path : Path
        Trained PIP model file (``.npz``), embedded in PipController and used to derive the
        baseline's mean trajectory.
    out_dir : Path
        Output directory; each FMU is ``out_dir/<Name>.fmu``.
    names : tuple of str, optional
        Subset of :data:`FMU_SCRIPTS` to build (default all).

    Returns
    -------
    dict of str to Path
        FMU name -> path of the validated FMU.
    """
    model_path = Path(model_path)
    out_dir = Path(out_dir)
    wanted = tuple(FMU_SCRIPTS) if names is None else tuple(names)
    unknown = [n for n in wanted if n not in FMU_SCRIPTS]
    if unknown:
        raise FmuBuildError(f"unknown FMU names {unknown}; expected some of {list(FMU_SCRIPTS)}")
    needs_model = {"PipController", "BaselineController"} & set(wanted)
    pip = _load_model(model_path) if needs_model else None
    built: dict[str, Path] = {}
    with tempfile.TemporaryDirectory(prefix="pipcosim_res_") as tmp:
        tmp = Path(tmp)
        for name in wanted:
            resources: list[Path] = []
            if name == "PipController":
                staged = tmp / PIP_MODEL_RESOURCE
                shutil.copy2(model_path, staged)
                resources.append(staged)
            elif name == "BaselineController":
                resources.append(write_baseline_trajectory(pip, tmp / BASELINE_RESOURCE))
            built[name] = build_fmu(HERE / FMU_SCRIPTS[name], out_dir, resources)
    return built
