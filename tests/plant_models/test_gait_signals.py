"""Signals of the synthetic walker: derivatives, continuity, insoles, stream == batch, errors."""

import numpy as np
import pytest

from plant_models.channels import LATENT_CHANNELS, OBSERVED_CHANNELS
from plant_models.errors import PlantValueError
from plant_models.gait import (
    CHANNEL_NAMES,
    GaitStream,
    SpeedProfile,
    load_torque_Nm,
    simulate_walk,
)
from plant_models.population import Subject, draw_subject, draw_subjects
from plant_models.sensors import SensorConfig


@pytest.fixture(scope="module")
def subject():
    return draw_subjects(3, 5)[1]


@pytest.fixture(scope="module")
def ramp_rec(subject):
    """1 kHz ideal recording over a speed ramp 0.5 -> 1.4 m/s and a step."""
    prof = SpeedProfile("ramp", (0.5, 1.4, 1.4), (2.0, 14.0, 20.0))
    return simulate_walk(subject, prof, 20.0, 1000.0, SensorConfig.ideal(), seed=4)


def test_columns_and_metadata(ramp_rec):
    assert ramp_rec.channel_names == (*OBSERVED_CHANNELS, *LATENT_CHANNELS, "load_torque_Nm")
    assert ramp_rec.channel_names == CHANNEL_NAMES
    assert ramp_rec.phase_pct is not None and ramp_rec.gait_event is not None
    assert np.all(np.isfinite(ramp_rec.data))
    assert np.all((ramp_rec.phase_pct >= 0) & (ramp_rec.phase_pct < 100))
    # heel strikes exactly where the true phase wraps
    wraps = np.flatnonzero(np.diff(ramp_rec.phase_pct) < -50) + 1
    assert np.array_equal(wraps, np.flatnonzero(ramp_rec.gait_event))


def test_velocity_channels_are_time_derivatives(ramp_rec):
    # tolerance: central difference of the 1 kHz angle vs the velocity channel, RMS < 0.5 deg/s
    # (velocities reach +-400 deg/s)
    t = ramp_rec.time_s
    for seg in ("shank", "thigh"):
        ang = ramp_rec.channel(f"{seg}_angle_deg")
        vel = ramp_rec.channel(f"{seg}_velocity_dps")
        num = np.gradient(ang, t)
        err = (num - vel)[5:-5]
        assert np.sqrt(np.mean(err**2)) < 0.5, seg
        assert np.ptp(vel) > 150.0


def test_ground_truth_continuous_across_strides(ramp_rec):
    # tolerance: per-ms changes of angles < 1 deg, moments < 60 N.mm/kg, forces < 2 N/kg,
    # and no larger at heel strike than in the rest of the cycle (x1.5)
    hs = np.flatnonzero(ramp_rec.gait_event)
    bounds = {"ankle_angle_deg": 1.0, "knee_angle_deg": 1.0, "shank_angle_deg": 1.0,
              "thigh_angle_deg": 1.0, "ankle_moment_Nmm_per_kg": 60.0,
              "knee_moment_Nmm_per_kg": 60.0, "ankle_force_N_per_kg": 2.0,
              "knee_force_N_per_kg": 2.0}
    for name, bound in bounds.items():
        d = np.abs(np.diff(ramp_rec.channel(name)))
        assert d.max() < bound, (name, d.max())
        at_hs = d[hs - 1].max()
        assert at_hs <= 1.5 * np.percentile(d, 99.5) + 1e-9, (name, at_hs)


def test_ankle_follows_shank_in_foot_flat(subject):
    # in midstance (15-30 % of the cycle) ankle deviation is -shank deviation: across strides
    # of one subject at steady speed, corr(ankle, shank) < -0.9 at 25 % phase across subjects
    subs = draw_subjects(20, 8)
    a, s = [], []
    for sub in subs:
        rec = simulate_walk(sub, SpeedProfile.constant(1.0), 10.0, 100.0, SensorConfig.ideal())
        m = (rec.phase_pct > 22) & (rec.phase_pct < 28)
        a.append(rec.channel("ankle_angle_deg")[m].mean())
        s.append(rec.channel("shank_angle_deg")[m].mean())
    assert np.corrcoef(a, s)[0, 1] < -0.9


def test_insoles_zero_in_swing_and_peaks_in_readme_ranges():
    # README: heel 1500-3000 mbar, meta 1000-3000, toe 1000-2500, ~0 in swing (62-100 %).
    # tolerance: population-median peak within the range; swing (70-100 %) < 5 mbar
    ranges = {"heel_pressure_mbar": (1500, 3000, (2, 18)), "meta1_pressure_mbar":
              (1000, 3000, (38, 54)), "meta4_pressure_mbar": (1000, 3000, (30, 54)),
              "toe_pressure_mbar": (1000, 2500, (48, 62))}
    peaks = {k: [] for k in ranges}
    at = {k: [] for k in ranges}
    for sub in draw_subjects(15, 31):
        rec = simulate_walk(sub, SpeedProfile.constant(1.1), 10.0, 100.0, SensorConfig.ideal())
        swing = rec.phase_pct > 70
        for k in ranges:
            p = rec.channel(k)
            assert p[swing].max() < 5.0, k
            assert p.min() >= 0.0
            b = np.minimum((rec.phase_pct / 2).astype(int), 49)
            cyc = np.bincount(b, p, 50) / np.bincount(b, None, 50)
            peaks[k].append(cyc.max())
            at[k].append(2 * cyc.argmax())
    for k, (lo, hi, (p0, p1)) in ranges.items():
        assert lo <= np.median(peaks[k]) <= hi, (k, np.median(peaks[k]))
        assert p0 <= np.median(at[k]) <= p1, (k, np.median(at[k]))


def test_vertical_load_in_body_weights():
    # ankle force minus muscle part is the vertical GRF; check via a mean subject that the
    # stance GRF peaks in 1.0..1.5 BW (README 1.1-1.4) through the walker's internals
    from plant_models.gait import _Walker

    w = _Walker(Subject.mean_subject(), SpeedProfile.constant(1.2), 0.01, SensorConfig.ideal(), 0)
    phi = np.linspace(0, 1, 200, endpoint=False)
    out = w.evaluate(phi, np.zeros_like(phi))
    assert 1.05 <= out["grf_bw"].max() <= 1.45
    assert out["grf_bw"][phi > 0.7].max() == 0.0


def test_sensor_noise_only_on_observed(subject):
    prof = SpeedProfile.constant(1.0)
    clean = simulate_walk(subject, prof, 5.0, 100.0, SensorConfig.ideal(), seed=2)
    noisy = simulate_walk(subject, prof, 5.0, 100.0, SensorConfig(), seed=2)
    n_obs = len(OBSERVED_CHANNELS)
    np.testing.assert_array_equal(clean.data[:, n_obs:], noisy.data[:, n_obs:])
    np.testing.assert_array_equal(clean.phase_pct, noisy.phase_pct)
    d = noisy.data[:, :n_obs] - clean.data[:, :n_obs]
    assert 0.1 < np.std(d[:, 0]) < 3.0  # shank angle: 0.3 deg noise + hold at 200 Hz / 100 Hz
    # insole lag: reading peaks after the true pressure
    heel_true, heel = clean.channel("heel_pressure_mbar"), noisy.channel("heel_pressure_mbar")
    lag = np.argmax(np.correlate(heel - heel.mean(), heel_true - heel_true.mean(), "full"))
    assert lag - (heel.size - 1) >= 1


def test_stream_equals_batch_and_state_roundtrip(subject):
    prof = SpeedProfile.steps((0.8, 1.2), (0.0, 1.5), transition_s=0.5)
    rec = simulate_walk(subject, prof, 2.5, 1000.0, SensorConfig(), seed=9)
    st = GaitStream(subject, prof, sample_period_s=0.001, sensor_config=SensorConfig(), seed=9)
    rows = [st.step() for _ in range(rec.n_samples)]
    for j, name in enumerate(CHANNEL_NAMES):
        np.testing.assert_array_equal([r[name] for r in rows], rec.data[:, j], err_msg=name)
    np.testing.assert_array_equal([r["phase_pct"] for r in rows], rec.phase_pct)
    np.testing.assert_array_equal([r["gait_event"] for r in rows], rec.gait_event)
    np.testing.assert_allclose([r["time_s"] for r in rows], rec.time_s)
    # state round trip mid-chunk
    st2 = GaitStream(subject, prof, 0.001, SensorConfig(), seed=9)
    for _ in range(1234):
        st2.step()
    state = st2.get_state()
    a = [st2.step() for _ in range(900)]
    st3 = GaitStream(subject, prof, 0.001, SensorConfig(), seed=9)
    st3.set_state(state)
    b = [st3.step() for _ in range(900)]
    assert a == b


def test_load_torque(ramp_rec, subject):
    np.testing.assert_allclose(
        ramp_rec.channel("load_torque_Nm"),
        load_torque_Nm(ramp_rec.channel("ankle_moment_Nmm_per_kg"), subject.body_mass_kg),
    )
    assert ramp_rec.channel("load_torque_Nm").max() > 50.0  # ~1.3 N.m/kg x ~70 kg


def test_determinism_and_unseen_subjects():
    a = draw_subjects(5, 1)
    assert a == draw_subjects(5, 1)
    b = draw_subjects(5, 2)
    fa, fb = np.array([s.factors for s in a]), np.array([s.factors for s in b])
    assert not np.any(np.isin(fb, fa))
    assert draw_subject(3) == draw_subject(3)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: SpeedProfile.constant(-0.5), "speed_mps"),
        (lambda s: SpeedProfile.constant(0.0), "speed_mps"),
        (lambda s: simulate_walk(s, SpeedProfile.constant(1.0), 0.0), "duration_s"),
        (lambda s: simulate_walk(s, SpeedProfile.constant(1.0), -3.0), "duration_s"),
        (lambda s: simulate_walk(s, SpeedProfile.constant(1.0), 1.0, seed=-1), "seed"),
        (lambda s: SpeedProfile("ramp", (1.0, 1.2), (3.0, 1.0)), "times_s"),
        (lambda s: SpeedProfile.parse("ramp:x", 10.0), "speed profile"),
        (lambda s: SensorConfig(imu_angle_noise_sd_deg=-1.0), "imu_angle_noise_sd_deg"),
        (lambda s: draw_subjects(0, 1), "n:"),
        (lambda s: Subject(0, 10.0, 0.9, (0.0,) * 9, 0), "body_mass_kg"),
    ],
)
def test_bad_inputs_raise_plant_value_error(subject, call, match):
    with pytest.raises(PlantValueError, match=match):
        call(subject)
    assert issubclass(PlantValueError, ValueError)


def _same(a, b) -> bool:
    """Two results of :meth:`GaitStream.advance` (row, event) are the same."""
    return np.array_equal(a[0], b[0]) and a[1] == b[1]


def test_prefetching_stream_gives_the_same_samples_and_reports_a_failed_chunk(subject):
    prof = SpeedProfile.steps((0.8, 1.2), (0.0, 1.5), transition_s=0.5)
    ref = GaitStream(subject, prof, 0.001, SensorConfig(), seed=9)
    ahead = GaitStream(subject, prof, 0.001, SensorConfig(), seed=9, prefetch=True)
    # across three chunk boundaries, in steps of 1 and several samples at once
    for n in (1, 7, 1, 333, 1, 998, 1, 1, 1000, 3):
        assert _same(ahead.advance(n), ref.advance(n))
    state = ahead.get_state()
    after = [ahead.advance(1) for _ in range(1500)]
    ahead.set_state(state)  # waits for the chunk being computed ahead, then restarts there
    assert all(_same(ahead.advance(1), a) for a in after)
    ahead.close()
    # still usable after close (the row only: ref's event spans its 1501 samples)
    assert np.array_equal(ahead.advance(1)[0], ref.advance(1 + 1500)[0])

    # A chunk that fails on the thread fails the step that needs it, with its own error.
    failing = GaitStream(subject, prof, 0.001, SensorConfig(), seed=9, prefetch=True)
    failing.close()
    walker_chunk = failing._walker.chunk

    def chunk(c, carry):
        if c == 1:
            raise FloatingPointError("chunk 1 failed")
        return walker_chunk(c, carry)

    failing._walker.chunk = chunk
    failing.set_state(failing.get_state())  # restart: chunk 1 is now computed ahead, and fails
    failing.advance(1000)  # the whole of chunk 0
    with pytest.raises(FloatingPointError, match="chunk 1 failed"):
        failing.advance(1)


def test_precomputed_stream_gives_the_same_samples_and_states(subject):
    prof = SpeedProfile.steps((0.8, 1.2), (0.0, 1.5), transition_s=0.5)
    ref = GaitStream(subject, prof, 0.001, SensorConfig(), seed=9)
    pre = GaitStream(subject, prof, 0.001, SensorConfig(), seed=9)
    assert pre.precompute(2.5) == 2  # chunks 1 and 2 (chunk 0 is the current one)
    assert pre.precompute(2.5) == 0
    computed = []
    pre._walker.chunk = lambda c, carry: computed.append(c)  # noqa: ARG005 - must not run
    # across both precomputed chunk boundaries, in steps of 1 and several samples at once
    for n in (1, 7, 333, 998, 1, 1, 600):
        assert _same(pre.advance(n), ref.advance(n))
    state = pre.get_state()  # in chunk 1
    after = [pre.advance(1) for _ in range(900)]
    pre.set_state(state)  # the precomputed chunk again, not a new computation
    assert all(_same(pre.advance(1), a) for a in after)
    assert computed == []
    # Beyond the precomputed time the stream computes its chunks as before.
    del pre._walker.chunk
    ref.advance(900)
    for _ in range(3):
        assert _same(pre.advance(500), ref.advance(500))
    with pytest.raises(PlantValueError, match="until_s"):
        pre.precompute(float("nan"))
