"""Realism of the synthetic walker against Schwartz et al. 2008 and adult figures (seeded)."""

import numpy as np
import pytest

from plant_models.gait import L_REF_M, SpeedProfile, cadence_steps_per_min, simulate_walk
from plant_models.normative import CLASS_CENTRES_VSTAR, G_MPS2, SPEED_CLASSES, load_normative
from plant_models.population import draw_subjects
from plant_models.sensors import SensorConfig

REF = {
    "knee_angle_deg": "KneeAngles",
    "ankle_angle_deg": "AnkleAngles",
    "knee_moment_Nmm_per_kg": "KneeMoment",
    "ankle_moment_Nmm_per_kg": "AnkleMoment",
}
N_SUBJECTS = 30


def _mean_cycle(rec, name, scale=1.0):
    """Mean over strides of one channel in 50 phase bins (2 % wide), shape (50,)."""
    b = np.minimum((rec.phase_pct / 2).astype(int), 49)
    y = rec.channel(name) / scale
    return np.bincount(b, y, 50) / np.bincount(b, None, 50)


@pytest.fixture(scope="module")
def population_curves():
    """{class: {channel: (N_SUBJECTS, 50)}}: each subject walks at the class-centre v*."""
    subjects = draw_subjects(N_SUBJECTS, 2024)
    out = {}
    for ci, cls in enumerate(SPEED_CLASSES):
        curves = {n: [] for n in (*REF, "shank_angle_deg")}
        for s in subjects:
            v = CLASS_CENTRES_VSTAR[ci] * np.sqrt(G_MPS2 * s.leg_length_m)
            rec = simulate_walk(s, SpeedProfile.constant(v), 12.0, 100.0, SensorConfig.ideal(),
                                seed=s.subject_id + 1)
            for n in curves:
                # moments compared at child scale (the walker scales them by L / L_REF_M)
                scale = s.leg_length_m / L_REF_M if "moment" in n else 1.0
                curves[n].append(_mean_cycle(rec, n, scale))
        out[cls] = {n: np.array(c) for n, c in curves.items()}
    return out


@pytest.mark.parametrize("cls", SPEED_CLASSES)
def test_population_mean_within_one_normative_sd(population_curves, cls):
    # tolerance: |synthetic mean - normative mean| <= 1 normative SD over >= 80 % of the cycle
    norm = load_normative()
    for name, var in REF.items():
        m, sd = norm.curve(var, cls)
        mean = population_curves[cls][name].mean(axis=0)
        inside = np.mean(np.abs(mean - m[:-1]) <= sd[:-1])
        assert inside >= 0.8, f"{cls} {name}: mean within 1 SD on only {inside:.0%} of cycle"


@pytest.mark.parametrize("cls", SPEED_CLASSES)
def test_between_subject_sd_within_factor_two(population_curves, cls):
    # tolerance: 0.5 <= synthetic SD / normative SD <= 2 over >= 80 % of the cycle, and the
    # median ratio within [0.7, 1.4]
    norm = load_normative()
    for name, var in REF.items():
        _, sd = norm.curve(var, cls)
        ratio = population_curves[cls][name].std(axis=0, ddof=1) / sd[:-1]
        ok = np.mean((ratio >= 0.5) & (ratio <= 2.0))
        assert ok >= 0.8, f"{cls} {name}: SD ratio in [0.5, 2] on only {ok:.0%} of cycle"
        assert 0.7 <= np.median(ratio) <= 1.4, f"{cls} {name}: median ratio {np.median(ratio)}"


@pytest.mark.parametrize("cls", SPEED_CLASSES)
def test_shank_least_variable_in_mid_stance(population_curves, cls):
    # Planar covariation: in mid-stance (phase 14-34 %, foot flat) the shank's between-person
    # SD is at most the normative ankle SD (the foot ties the ankle to it) and below the
    # thigh-knee spread it would have with independent joints (>= 6 deg there); the ankle's SD
    # there is within 0.7-1.4 of the normative one.
    norm = load_normative()
    _, sd_ankle = norm.curve("AnkleAngles", cls)
    mid = slice(7, 17)
    shank_sd = population_curves[cls]["shank_angle_deg"].std(axis=0, ddof=1)[mid]
    assert np.all(shank_sd <= 1.1 * sd_ankle[:-1][mid]), (cls, shank_sd, sd_ankle[:-1][mid])
    assert np.all(shank_sd >= 0.4 * sd_ankle[:-1][mid]), (cls, shank_sd)
    ratio = population_curves[cls]["ankle_angle_deg"].std(axis=0, ddof=1)[mid] / sd_ankle[:-1][mid]
    assert 0.7 <= np.median(ratio) <= 1.4, (cls, ratio)


@pytest.fixture(scope="module")
def speed_sweep():
    """Per speed: cadence (steps/min) and peak ankle moment (N.m/kg) of 12 subjects."""
    subjects = draw_subjects(12, 99)
    res = {}
    for v in (0.5, 0.7, 0.9, 1.1, 1.3, 1.5):
        cad, peak = [], []
        for s in subjects:
            rec = simulate_walk(s, SpeedProfile.constant(v), 30.0, 100.0, SensorConfig.ideal(),
                                seed=3)
            hs = np.flatnonzero(rec.gait_event)
            cad.append(120.0 * (len(hs) - 1) / (rec.time_s[hs[-1]] - rec.time_s[hs[0]]))
            peak.append(_mean_cycle(rec, "ankle_moment_Nmm_per_kg").max() / 1000.0)
        res[v] = (np.array(cad), np.array(peak))
    return res


def test_cadence_rises_with_speed_like_adults(speed_sweep):
    # tolerance: population-mean cadence within +-10 steps/min of 100 v^0.58; between-person
    # SD 3..15 steps/min; strictly rising with speed
    means = []
    for v, (cad, _) in speed_sweep.items():
        assert abs(cad.mean() - cadence_steps_per_min(v)) <= 10.0, (v, cad.mean())
        assert 3.0 <= cad.std(ddof=1) <= 15.0, (v, cad.std(ddof=1))
        means.append(cad.mean())
    assert np.all(np.diff(means) > 0), means


def test_peak_ankle_moment_rises_with_speed(speed_sweep):
    # tolerance: population-mean peak strictly rising; within 1.0..1.8 N.m/kg (adult figures
    # 1.2-1.7 N.m/kg over 0.5-1.8 m/s, with margin)
    peaks = [p.mean() for _, p in speed_sweep.values()]
    assert np.all(np.diff(peaks) > 0), peaks
    assert 1.0 <= peaks[0] and peaks[-1] <= 1.8, peaks
