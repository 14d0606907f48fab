"""A short end-to-end run of ``cosim.demo.run_demo`` (tiny data, 5 s walk)."""

from __future__ import annotations

import json
import math

import pytest


@pytest.mark.fmu
def test_demo_quick(tmp_path):
    from cosim.demo import run_demo

    out = tmp_path / "demo"
    summary = run_demo(out, duration_s=20.0, seed=0, progress=False, walk_duration_s=5.0,
                       speeds=(0.7, 1.1), plots=True, n_subjects=4, n_train_subjects=3)
    assert (out / "report.md").is_file()
    assert (out / "model.npz").is_file()
    data = json.loads((out / "summary.json").read_text())
    for key in ("seed", "training", "walk", "controllers", "plots", "wall_time_s"):
        assert key in data
    assert set(data["controllers"]) == {"pip", "baseline"}
    assert data["walk"]["subject_seed"] not in data["training"]["subject_ids"]
    for ctrl in ("pip", "baseline"):
        r = data["controllers"][ctrl]
        for k in ("rmse", "mae", "max"):
            assert math.isfinite(r["tracking"][k])
        assert r["tracking"]["n"] > 0
        assert math.isfinite(r["command_tracking"]["rmse"])
        assert math.isfinite(r["actuator_tracking"]["rmse"])
        assert math.isfinite(r["first_steps"]["rmse"])
        assert 0 <= r["first_steps"]["phase_rmse_pct"] <= 50
        assert r["real_time_factor"] > 0
        assert math.isfinite(r["controller_do_step_us"]["p99_us"])
    for name in data["plots"].values():
        assert (out / name).is_file()
    text = (out / "report.md").read_text()
    assert "| pip |" in text and "| baseline |" in text
    assert summary["controllers"]["pip"]["tracking"] == data["controllers"]["pip"]["tracking"]
    # the PIP's closed loop as one SSP archive, which runs here as the system file did
    from cosim.master import run_system
    from cosim.ssp import load_ssp

    ssp = out / "systems" / "prosthesis_pip.ssp"
    assert data["controllers"]["pip"]["ssp"] == str(ssp) and "prosthesis_pip.ssp" in text
    again = run_system(load_ssp(ssp, tmp_path / "ssp"), progress=False)
    assert again.metrics["metrics"]["tracking"]["rmse"] == data["controllers"]["pip"][
        "tracking"]["rmse"]
