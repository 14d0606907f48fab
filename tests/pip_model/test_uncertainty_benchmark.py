"""``benchmarks/measure_uncertainty.py``: its scores, and a small run end to end."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench():
    return runpy.run_path(str(ROOT / "benchmarks" / "measure_uncertainty.py"), run_name="bench")


def test_scores_match_a_gaussian_with_the_right_sd_and_flag_a_wrong_one(bench):
    rng = np.random.default_rng(3)
    sd = rng.uniform(0.5, 3.0, 200_000)
    err = sd * rng.normal(size=sd.size)
    right = bench["_scores"](err, sd)
    assert right["coverage"]["1sd"] == pytest.approx(0.683, abs=0.005)
    assert right["coverage"]["2sd"] == pytest.approx(0.954, abs=0.003)
    assert right["coverage"]["3sd"] == pytest.approx(0.997, abs=0.001)
    assert right["z_rms"] == pytest.approx(1.0, abs=0.01)
    np.testing.assert_allclose(right["reliability"], bench["NOMINAL_LEVELS"], atol=0.006)
    too_small = bench["_scores"](err, sd / 2)  # an overconfident SD
    assert too_small["z_rms"] == pytest.approx(2.0, abs=0.02)
    assert too_small["coverage"]["2sd"] == pytest.approx(0.683, abs=0.005)
    # NaN or non-positive SDs (no prediction) are left out, not counted as inside
    holes = bench["_scores"](np.r_[err[:10], 1.0, np.nan], np.r_[sd[:10], 0.0, 1.0])
    assert holes["n"] == 10


def test_a_small_run_writes_every_score_and_the_plot(bench, tmp_path, small_walker_model_path):
    from pip_model.primitive import PeriodicInteractionPrimitive

    model_path = small_walker_model_path
    model = PeriodicInteractionPrimitive.load(model_path)
    out = tmp_path / "u.json"
    assert bench["main"](["--model", str(model_path), "--subjects", "2000", "--duration", "12",
                          "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert out.with_suffix(".png").stat().st_size > 10_000
    latent = [c for c in model.channel_names if c not in model.observed_names]
    assert set(doc["scored"]) == {*latent, "ankle_angle_deg 0.04 s ahead"}
    assert set(doc["cold_start"]) == set(latent)
    for cell in doc["scored"].values():
        cov = cell["coverage"]
        assert 0.0 <= cov["1sd"] <= cov["2sd"] <= cov["3sd"] <= 1.0
        assert cell["n"] == 900 or cell["n"] == 896  # 9 s scored; 4 samples fewer ahead
        assert np.all(np.diff(cell["reliability"]) >= 0)
    assert len(doc["ankle_by_phase"]) == 10
    assert list(doc["ankle_per_subject"]) == ["2000"]
    with pytest.raises(SystemExit):
        bench["main"](["--model", str(model_path), "--lookahead-s", "0.015"])
