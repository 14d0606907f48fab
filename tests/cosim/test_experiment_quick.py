"""``pipcosim experiment paper --quick``: results.json layout, finite numbers, figures."""

from __future__ import annotations

import json
import math

from cosim.cli import main
from cosim.experiment import FAILURE_ORDER
from plant_models.channels import LATENT_CHANNELS, OBSERVED_CHANNELS

CHANNELS = (*OBSERVED_CHANNELS, *LATENT_CHANNELS)
PNGS = ("phase_manifold.png", "prediction_bands.png", "phase_over_time.png", "degradation.png")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def test_experiment_paper_quick(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["experiment", "paper", "--out", str(out), "--quick", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert _finite(summary["ankle_mae_deg"]["pip_test"])

    res = json.loads((out / "results.json").read_text())
    assert res["seed"] == 0 and res["quick"] is True
    assert res["config"]["speeds_mps"] == [0.7, 1.1]
    assert _finite(res["promp_eval_seconds_per_recording"])

    # Table I: 5 subjects (3 train, 2 test) x 14 channels.
    assert sorted(res["table1"]) == [f"subject{i}" for i in range(5)]
    for subj, row in res["table1"].items():
        assert set(row) == set(CHANNELS), subj
        assert all(_finite(v) and v >= 0 for v in row.values()), subj

    # Table II: the three methods of the paper, every channel.
    for method in ("pip_train", "pip_test", "promp_test"):
        assert set(res["table2"][method]) == set(CHANNELS), method
        assert all(_finite(v) and v >= 0 for v in res["table2"][method].values()), method
    # Sanity: on held-out training strides the ankle angle is predicted to within 15 deg.
    assert res["table2"]["pip_train"]["ankle_angle_deg"] < 15.0

    for method in ("pip", "dtw"):
        p = res["phase"][method]
        assert _finite(p["rmse_pct"]) and 0 <= p["rmse_pct"] < 50
        assert _finite(p["step_us"]) and p["step_us"] > 0
        for v in ("0.7", "1.1"):
            assert _finite(res["phase_by_speed"][v][method]["rmse_pct"])
            assert _finite(res["phase_by_speed"][v][method]["step_us"])

    deg = res["degradation"]
    assert len(deg) == 7
    for k, d in enumerate(deg):
        assert d["n_failed"] == k
        assert d["failed"] == list(FAILURE_ORDER[:k])
        assert _finite(d["ankle_mae_deg"]) and _finite(d["ankle_mean_sd_deg"])
        assert d["ankle_mean_sd_deg"] > 0
    # Losing sensors never makes the model more confident (a little slack for noise).
    assert deg[-1]["ankle_mean_sd_deg"] >= 0.95 * deg[0]["ankle_mean_sd_deg"]

    assert _finite(res["timing"]["total_s"])
    for name in PNGS:
        png = out / name
        assert png.is_file() and png.stat().st_size > 5000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    tables = (out / "tables.md").read_text()
    assert "Table I" in tables and "Table II" in tables and "first 10 s" in tables
