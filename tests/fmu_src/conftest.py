"""One session-scoped build of all four FMUs (from a small synthetic-gait model)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from fmu_harness import upstream_missing


@dataclass(frozen=True)
class BuiltFmus:
    """Paths of the session's model file and FMUs."""

    model: Path
    fmus: dict[str, Path]
    pip: object


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> BuiltFmus:
    """Fit a small PIP on synthetic recordings and build every FMU once per session."""
    for module in ("pip_model.primitive", "pip_model.online", "pip_model.model_file"):
        reason = upstream_missing(module)
        if reason:
            pytest.skip(reason)
    from fmu_synthetic_gait import fit_model

    from fmu_src.build_all import build_all_fmus

    root = tmp_path_factory.mktemp("fmus")
    model = root / "model.npz"
    pip = fit_model(model)
    return BuiltFmus(model=model, fmus=build_all_fmus(model, root / "fmus"), pip=pip)
