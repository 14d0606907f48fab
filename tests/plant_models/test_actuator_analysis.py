"""Linear analysis targets, walking tracking, latency sweep and the ``pipcosim plant`` report."""

import json
import warnings

import numpy as np
import pytest

from cosim.cli import main
from plant_models.actuator_linear import analyse
from plant_models.actuator_params import ActuatorParameters
from plant_models.actuator_report import walking_reference, walking_tracking


@pytest.fixture(scope="module")
def lin():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return analyse(ActuatorParameters())


def test_bandwidth_and_margins(lin):
    assert lin["closed_loop_stable"]
    assert lin["bandwidth_hz"] >= 6.0
    assert lin["gain_margin_db"] > 0.0 and lin["phase_margin_deg"] > 0.0
    assert lin["step_overshoot_pct"] < 25.0


def test_walking_reference_shapes_and_sign():
    t, ang, load, source = walking_reference(2.0, 1000.0)
    assert t.shape == ang.shape == load.shape == (2000,)
    assert source
    # stance: the external load is dorsiflexing (positive), ~1.2 N.m/kg x 75 kg at its peak
    assert 60.0 < load.max() < 130.0 and load.min() > -20.0
    assert -30.0 < ang.min() < -10.0 and 5.0 < ang.max() < 20.0


def test_walking_tracking_rmse_at_1ms_latency():
    r = walking_tracking(latency_s=0.001, duration_s=4.0)
    assert r["all_finite"]
    assert r["rmse_deg"] <= 1.0
    assert r["peak_spring_torque_Nm"] > 60.0  # the walking load was really carried


def test_latency_sweep_smooth_and_stable():
    lat_ms = [0, 2, 4, 6, 8, 10]
    rmse = np.array([walking_tracking(latency_s=m / 1000, duration_s=3.0)["rmse_deg"]
                     for m in lat_ms])
    assert np.all(np.isfinite(rmse)) and rmse.max() < 2.0  # stays stable, no blow-up
    assert rmse[-1] > rmse[0]  # grows with latency overall
    # A few ms of latency may help a little: the position loop (8 % overshoot) leads the
    # command slightly at gait frequencies, and a delay cancels part of that lead. No latency
    # may help by more than 0.2 deg, and the best one is at most 5 ms.
    assert rmse.min() > rmse[0] - 0.2 and lat_ms[int(np.argmin(rmse))] <= 5
    # smooth: no jump - the sweep stays within 0.05 deg of a quadratic in the latency
    fit = np.polyval(np.polyfit(lat_ms, rmse, 2), lat_ms)
    assert np.max(np.abs(rmse - fit)) < 0.05, rmse


def test_cli_report(tmp_path):
    out = tmp_path / "rep"
    code = main(["plant", "--report", str(out), "--latency-ms", "0", "1", "10",
                 "--walk-duration", "2"])
    assert code == 0
    rep = json.loads((out / "actuator_report.json").read_text())
    for key in ("bandwidth_hz", "gain_margin_db", "phase_margin_deg", "step_overshoot_pct",
                "step_rise_time_s", "sinusoid_tracking_1ms_latency",
                "walking_tracking_vs_latency"):
        assert key in rep
    assert [s["latency_ms"] for s in rep["walking_tracking_vs_latency"]] == [0, 1, 10]
    for png in ("actuator_bode.png", "actuator_step.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
