"""The online estimator on the synthetic walker: heel-strike anchoring and its defences."""

import numpy as np
import pytest

from pip_model import online
from pip_model.config import PIPConfig
from pip_model.evaluation import stream_recording
from pip_model.io import Recording
from pip_model.phase import phase_difference
from pip_model.primitive import PeriodicInteractionPrimitive
from plant_models.gait import SpeedProfile, simulate_walk
from plant_models.population import draw_subject, draw_subjects

CHANNELS = {
    "observed": [
        "shank_angle_deg",
        "shank_velocity_dps",
        "thigh_angle_deg",
        "thigh_velocity_dps",
        "heel_pressure_mbar",
        "toe_pressure_mbar",
    ],
    "latent": ["ankle_angle_deg"],
    "control": ["ankle_angle_deg"],
    "phase": ["shank_angle_deg", "shank_velocity_dps"],
}


@pytest.fixture(scope="module")
def walker_model():
    recs = [
        simulate_walk(s, SpeedProfile.constant(v), 30.0, 100.0, seed=10 * i + j)
        for i, s in enumerate(draw_subjects(3, 5))
        for j, v in enumerate((0.8, 1.2))
    ]
    return PeriodicInteractionPrimitive(PIPConfig.from_dict({"channels": CHANNELS})).fit(recs)


@pytest.fixture(scope="module")
def spiky_walk():
    rec = simulate_walk(draw_subject(4321), SpeedProfile.constant(1.0), 30.0, 100.0, seed=3)
    rng = np.random.default_rng(0)
    data = rec.data.copy()
    ih = rec.index("heel_pressure_mbar")
    hits = np.flatnonzero((rng.random(rec.n_samples) < 0.04) & (rec.time_s >= 10.0))
    data[hits, ih] += 3000.0  # single-sample spikes, 4 per second
    spiky = Recording(rec.time_s, data, rec.channel_names, rec.gait_event, rec.phase_pct, "x")
    return rec, spiky


def _phase_rmse(model, rec, truth):
    res = stream_recording(model, rec, "pip")
    w = rec.time_s >= 10.0
    return float(np.sqrt(np.mean(phase_difference(res.phase_pct[w], truth.phase_pct[w]) ** 2)))


def test_heel_strike_anchoring_keeps_phase_on_an_unseen_walker(walker_model, spiky_walk):
    clean, _ = spiky_walk
    assert _phase_rmse(walker_model, clean, clean) < 8.0  # % of the cycle (a small model)


def test_pressure_spikes_make_no_heel_strikes(walker_model, spiky_walk, monkeypatch):
    clean, spiky = spiky_walk
    defended = _phase_rmse(walker_model, spiky, clean)
    # without debounce and plausibility every spike re-anchors the phase
    monkeypatch.setattr(online, "HEEL_STRIKE_MAX_INNOVATION_PCT", 100.0)
    monkeypatch.setattr(online, "HEEL_STRIKE_DEBOUNCE_S", 0.0)
    monkeypatch.setattr(online.OnlineEstimator, "_MIN_DEBOUNCE", 1)
    undefended = _phase_rmse(walker_model, spiky, clean)
    assert undefended > 3.0 * defended, (defended, undefended)
    clean_rmse = _phase_rmse(walker_model, clean, clean)
    assert defended < 1.5 * clean_rmse, (defended, clean_rmse)


def test_acquisition_sets_cadence_and_phase_within_two_strides(walker_model):
    """Started on a slow walker (the prior's mean cadence is 50 % fast), the first measured
    stride sets the cadence and, until then, heel strikes anchor the phase fully: the second
    stride is already tracked (blending both in at the steady-state gains: 14 % RMSE)."""
    rec = simulate_walk(draw_subject(77), SpeedProfile.constant(0.5), 12.0, 100.0, seed=2)
    est = walker_model.start_estimator(sample_period_s=0.01)
    steps = [est.step(row) for row in rec.select(walker_model.observed_names)]
    hs = np.flatnonzero(rec.gait_event)
    true_rate = 100.0 / (np.diff(hs[:4]).mean() * 0.01)
    prior_rate = 100.0 / walker_model.mean_cycle_duration_s_
    assert prior_rate > 1.3 * true_rate  # a real acquisition problem
    second = slice(hs[1], hs[2])
    err = phase_difference(np.array([s.phase_pct for s in steps[second]]), rec.phase_pct[second])
    assert np.sqrt(np.mean(err**2)) < 8.0
    assert abs(steps[hs[2]].phase_rate_pct_per_s - true_rate) < 0.04 * true_rate
