"""The online estimator on the synthetic walker: heel-strike anchoring and its defences."""

from dataclasses import replace

import numpy as np
import pytest
from walker_channels import CHANNELS

from pip_model import online
from pip_model.config import PIPConfig
from pip_model.errors import PIPValueError
from pip_model.evaluation import stream_recording
from pip_model.io import Recording
from pip_model.phase import phase_difference
from pip_model.phase_fallback import PhaseFallback
from pip_model.primitive import PeriodicInteractionPrimitive
from plant_models.gait import SpeedProfile, simulate_walk
from plant_models.population import draw_subject, draw_subjects


@pytest.fixture(scope="module")
def walker_recordings():
    return [
        simulate_walk(s, SpeedProfile.constant(v), 30.0, 100.0, seed=10 * i + j)
        for i, s in enumerate(draw_subjects(3, 5))
        for j, v in enumerate((0.8, 1.2))
    ]


@pytest.fixture(scope="module")
def walker_model(walker_recordings):
    cfg = PIPConfig.from_dict({"channels": CHANNELS})
    return PeriodicInteractionPrimitive(cfg).fit(walker_recordings)


@pytest.fixture(scope="module")
def thigh_fallback_model(walker_recordings):
    """The walker model with the thigh IMU as its fallback phase pair."""
    channels = {**CHANNELS, "phase_fallback": ["thigh_angle_deg", "thigh_velocity_dps"]}
    cfg = PIPConfig.from_dict({"channels": channels})
    return PeriodicInteractionPrimitive(cfg).fit(walker_recordings)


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


@pytest.mark.parametrize("speed_mps", [0.5, 1.3])
def test_heel_unload_sets_cadence_in_the_first_stride(walker_model, speed_mps):
    """Between the first two heel strikes no stride has been measured; the heel's unload after
    the first one measures the cadence from a known part of the stride (about 28 %), so the
    rest of that stride is tracked instead of drifting with the prior's mean cadence."""
    rec = simulate_walk(draw_subject(78), SpeedProfile.constant(speed_mps), 8.0, 100.0, seed=4)
    x = rec.select(walker_model.observed_names)
    hs = np.flatnonzero(rec.gait_event)
    true_rate = 100.0 / (np.diff(hs[:4]).mean() * 0.01)
    first = slice(hs[0] + 10, hs[1])

    def run(use_unload):
        tracker = replace(walker_model.config.tracker, unload_cadence=use_unload,
                          toe_off_cadence=False)  # the unload cue alone
        est = walker_model.start_estimator(sample_period_s=0.01, tracker=tracker)
        out = [(r.phase_pct, r.phase_rate_pct_per_s) for r in map(est.step, x)]
        phase, rate = np.array(out).T
        err = phase_difference(phase[first], rec.phase_pct[first])
        return float(np.sqrt(np.mean(err**2))), rate[hs[1] - 1]

    with_cue, rate = run(True)
    without_cue, _ = run(False)
    assert abs(rate - true_rate) < 0.12 * true_rate, (rate, true_rate)
    assert with_cue < 6.0, with_cue
    prior_rate = 100.0 / walker_model.mean_cycle_duration_s_
    if prior_rate > 1.3 * true_rate:  # slow walking: the prior is far off, the cue is the fix
        assert with_cue < 0.4 * without_cue, (with_cue, without_cue)
    else:  # near the prior's cadence: no harm
        assert with_cue < without_cue, (with_cue, without_cue)


def test_toe_off_refines_the_first_cadence(walker_model):
    """Toe-off, about 2/3 of the stride after the first strike, measures the cadence again
    before the second strike, more precisely than the heel unload at about 1/4 (over 18
    starts: 6 unseen people x 3 speeds); a toe sensor that reads NaN leaves the unload's."""
    rate_err, phase_err = {True: [], False: []}, {True: [], False: []}
    for subject in range(90, 96):
        for speed_mps in (0.6, 0.9, 1.2):
            rec = simulate_walk(draw_subject(subject), SpeedProfile.constant(speed_mps), 6.0,
                                100.0, seed=subject)
            x = rec.select(walker_model.observed_names)
            hs = np.flatnonzero(rec.gait_event)
            true_rate = 100.0 / (np.diff(hs[:4]).mean() * 0.01)
            last_quarter = slice(hs[0] + int(0.75 * (hs[1] - hs[0])), hs[1])
            for toe_off in (True, False):
                tracker = replace(walker_model.config.tracker, toe_off_cadence=toe_off)
                est = walker_model.start_estimator(sample_period_s=0.01, tracker=tracker)
                out = np.array([(r.phase_pct, r.phase_rate_pct_per_s) for r in map(est.step, x)])
                rate_err[toe_off].append(out[hs[1] - 1, 1] / true_rate - 1.0)
                err = phase_difference(out[last_quarter, 0], rec.phase_pct[last_quarter])
                phase_err[toe_off].append(np.sqrt(np.mean(err**2)))

    def rms(v):
        return float(np.sqrt(np.mean(np.square(v))))

    assert rms(rate_err[True]) < 0.85 * rms(rate_err[False]), rate_err
    assert rms(rate_err[True]) < 0.04
    assert rms(phase_err[True]) <= 1.02 * rms(phase_err[False]), phase_err
    # NaN on the toe channel: no toe-off, the unload's cadence
    x_nan = x.copy()
    x_nan[:, walker_model.observed_names.index("toe_pressure_mbar")] = np.nan
    tracker = replace(walker_model.config.tracker, toe_off_cadence=False)
    est = walker_model.start_estimator(sample_period_s=0.01, tracker=tracker)
    unload_only = np.array([est.step(row).phase_rate_pct_per_s for row in x_nan])
    est = walker_model.start_estimator(sample_period_s=0.01)
    rates = np.array([est.step(row).phase_rate_pct_per_s for row in x_nan])
    np.testing.assert_array_equal(rates[: hs[1]], unload_only[: hs[1]])


def test_acquisition_gain_pulls_a_start_out_of_an_ambiguous_cell(walker_model):
    """Started at arbitrary points of a slow walk (stance and late swing overlap in the
    lookup), the raised lookup gain before the first heel strike cuts the phase error of
    the start's first second by over 30 % (measured: 2.7 against 4.8 %)."""
    rec = simulate_walk(draw_subject(79), SpeedProfile.constant(0.6), 6.0, 100.0, seed=5)
    x = rec.select(walker_model.observed_names)
    base = walker_model.config.tracker

    def start_error(gain):
        errs = []
        for offset in range(0, 150, 15):
            est = walker_model.start_estimator(
                sample_period_s=0.01, tracker=replace(base, acquisition_phase_gain=gain)
            )
            phase = np.array([est.step(row).phase_pct for row in x[offset : offset + 150]])
            errs.append(phase_difference(phase[30:100], rec.phase_pct[offset + 30 : offset + 100]))
        return float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))

    raised, plain = start_error(0.2), start_error(0.0)
    assert raised < 0.7 * plain, (raised, plain)


def test_observation_noise_is_raised_until_a_heel_strike_anchors_the_phase(walker_model):
    """Before the first heel strike the phase rests on the ambiguous lookup, and the
    observations count as if their noise were ``acquisition_noise_scale`` times larger: up to
    the strike the posterior equals that of an estimator with that much observation noise;
    once strikes anchor the phase the scale no longer applies, and its effect fades with the
    forgetting."""
    rec = simulate_walk(draw_subject(79), SpeedProfile.constant(0.6), 8.0, 100.0, seed=5)
    x = rec.select(walker_model.observed_names)
    j = walker_model.channel_names.index("ankle_angle_deg")
    scale = walker_model.config.filter.acquisition_noise_scale
    assert scale > 1

    for offset in (0, 40, 80, 120):
        acquiring = walker_model.start_estimator(sample_period_s=0.01)
        noisy = walker_model.start_estimator(
            sample_period_s=0.01, noise_scale=scale, acquisition_noise_scale=1.0
        )
        plain = walker_model.start_estimator(sample_period_s=0.01, acquisition_noise_scale=1.0)
        n_before = 0
        late = []
        for row in x[offset : offset + 600]:
            a, b, c = acquiring.step(row), noisy.step(row), plain.step(row)
            if not acquiring._anchored:
                n_before += 1
                np.testing.assert_allclose(acquiring.mean, noisy.mean, rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(a.mean[j], b.mean[j], atol=1e-9)
            late.append((a.mean[j], c.mean[j]))
        assert n_before >= 20  # the strike came after some lookups
        assert not np.allclose(acquiring.mean, noisy.mean)  # and then the scale stopped
        late = np.array(late[-100:])
        np.testing.assert_allclose(late[:, 0], late[:, 1], atol=1e-6)


def test_a_heel_dropout_after_the_first_strike_sets_no_cadence(walker_model):
    """A heel-pressure dropout 0.2 s after the first strike looks like an early unload (a
    cadence twice too fast); it is outside the training range and is not used (the real
    unload later sets the cadence)."""
    rec = simulate_walk(draw_subject(78), SpeedProfile.constant(0.9), 8.0, 100.0, seed=4)
    x = rec.select(walker_model.observed_names).copy()
    hs = np.flatnonzero(rec.gait_event)
    ih = walker_model.observed_names.index("heel_pressure_mbar")
    x[hs[0] + 19 : hs[0] + 22, ih] = 0.0
    est = walker_model.start_estimator(sample_period_s=0.01)
    rates = [est.step(row).phase_rate_pct_per_s for row in x[: hs[1]]]
    dropout_end = hs[0] + 22
    assert max(rates[dropout_end : hs[1]]) < 1.3 * 100.0 / walker_model.mean_cycle_duration_s_


def test_acquiring_flag_marks_the_start_and_clears_once_a_stride_is_measured(walker_model):
    rec = simulate_walk(draw_subject(78), SpeedProfile.constant(1.0), 10.0, 100.0, seed=4)
    est = walker_model.start_estimator(sample_period_s=0.01)
    flags = np.array([
        bool(est.step(row).status & online.Status.ACQUIRING)
        for row in rec.select(walker_model.observed_names)
    ])
    hs = np.flatnonzero(rec.gait_event)
    assert flags[0]
    assert not flags[hs[1] + 10 :].any()  # the second strike measured a stride
    # without heel strikes it clears by itself after 1.5 strides
    x = rec.select(walker_model.observed_names).copy()
    x[:, walker_model.observed_names.index("heel_pressure_mbar")] = np.nan
    est = walker_model.start_estimator(sample_period_s=0.01)
    flags = np.array([bool(est.step(row).status & online.Status.ACQUIRING) for row in x])
    stride = int(round(walker_model.mean_cycle_duration_s_ * 100))
    assert flags[:stride].all() and not flags[2 * stride :].any()


def test_auto_cross_shrinkage_groups_the_walkers_cycles_by_person():
    from pip_model.primitive import recording_groups

    recs = [
        simulate_walk(s, SpeedProfile.constant(v), 20.0, 100.0, seed=10 * i + j)
        for i, s in enumerate(draw_subjects(4, 5))
        for j, v in enumerate((0.8, 1.2))
    ]
    assert recording_groups(recs) == [f"subject {i}" for i in range(4) for _ in range(2)]
    cfg = PIPConfig.from_dict({"channels": CHANNELS, "model": {"control_cross_shrinkage": "auto"}})
    by_person = PeriodicInteractionPrimitive(cfg).fit(recs)
    by_recording = PeriodicInteractionPrimitive(cfg).fit(recs, groups=list(range(len(recs))))
    lam_person = by_person.report_.control_cross_shrinkage["ankle_angle_deg"]
    lam_recording = by_recording.report_.control_cross_shrinkage["ankle_angle_deg"]
    assert 0 < lam_recording < lam_person <= 1  # fewer clusters, less is known between them
    with pytest.raises(PIPValueError, match="groups"):
        PeriodicInteractionPrimitive(cfg).fit(recs, groups=[0, 1])
    assert PIPConfig.from_dict(cfg.to_dict()) == cfg


def test_start_match_uses_the_insoles_to_place_a_cold_start(walker_model):
    """The first phase from all sensors against the prior beats the shank lookup alone,
    which confuses stance with late swing."""
    rec = simulate_walk(draw_subject(80), SpeedProfile.constant(0.7), 6.0, 100.0, seed=6)
    x = rec.select(walker_model.observed_names)
    base = walker_model.config.tracker

    def first_phase_error(match):
        errs = []
        for offset in range(0, 200, 7):
            est = walker_model.start_estimator(
                sample_period_s=0.01, tracker=replace(base, start_match=match)
            )
            r = est.step(x[offset])
            errs.append(phase_difference(r.phase_pct, rec.phase_pct[offset]))
        return float(np.sqrt(np.mean(np.square(errs))))

    matched, lookup = first_phase_error(True), first_phase_error(False)
    assert matched < 0.7 * lookup, (matched, lookup)


def test_channel_noise_scale_weighs_one_channel_down(walker_model):
    """A huge noise scale on one sensor makes the filter ignore it, as if it were missing;
    the configured scale multiplies that channel's noise and no other."""
    import copy

    rec = simulate_walk(draw_subject(77), SpeedProfile.constant(1.0), 12.0, 100.0, seed=8)
    x = rec.select(walker_model.observed_names)
    iv = walker_model.observed_names.index("thigh_velocity_dps")

    def with_scales(scales):
        model = copy.copy(walker_model)
        model.config = replace(
            walker_model.config, filter=replace(walker_model.config.filter,
                                                channel_noise_scale=scales)
        )
        return model

    def ankle(model, rows):
        est = model.start_estimator(sample_period_s=0.01)
        return np.array([est.step(row).mean[model.channel_names.index("ankle_angle_deg")]
                         for row in rows])[500:]

    x_missing = x.copy()
    x_missing[:, iv] = np.nan
    missing = ankle(walker_model, x_missing)
    used = ankle(walker_model, x)
    ignored = ankle(with_scales({"thigh_velocity_dps": 1e8}), x)
    assert np.max(np.abs(used - missing)) > 1.0  # the channel matters at scale 1
    assert np.max(np.abs(ignored - missing)) < 1e-3 * np.max(np.abs(used - missing))
    factors = with_scales({"thigh_velocity_dps": 4.0}).config.channel_noise_factors()
    expected = np.ones(walker_model.n_channels)
    expected[walker_model.channel_names.index("thigh_velocity_dps")] = 4.0
    np.testing.assert_array_equal(factors, expected)


def test_channel_noise_scale_config_is_validated_and_round_trips():
    cfg = PIPConfig.from_dict({"channels": CHANNELS,
                               "filter": {"channel_noise_scale": {"shank_velocity_dps": 10}}})
    assert cfg.filter.channel_noise_scale == (("shank_velocity_dps", 10.0),)
    assert PIPConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(PIPValueError, match="not observed channels"):
        PIPConfig.from_dict({"channels": CHANNELS,
                             "filter": {"channel_noise_scale": {"ankle_angle_deg": 2.0}}})
    for bad in (0.0, -1.0, float("nan"), "x"):
        with pytest.raises(PIPValueError, match="channel_noise_scale"):
            PIPConfig.from_dict({"channels": CHANNELS,
                                 "filter": {"channel_noise_scale": {"shank_velocity_dps": bad}}})
    with pytest.raises(PIPValueError, match="channel_noise_scale"):
        PIPConfig.from_dict({"channels": CHANNELS, "filter": {"channel_noise_scale": 3.0}})


def test_heel_strikes_start_the_phase_when_the_phase_sensors_are_dead_from_the_start(
        walker_model):
    """A shank IMU dead at power-up: no phase lookup ever. The first heel strike starts the
    phase (it used to wait for the lookup forever: no update, the prior's mean at 0 %), and
    the strikes then carry it."""
    rec = simulate_walk(draw_subject(79), SpeedProfile.constant(1.0), 20.0, 100.0, seed=6)
    x = rec.select(walker_model.observed_names).copy()
    for name in CHANNELS["phase"]:
        x[:, walker_model.observed_names.index(name)] = np.nan
    est = walker_model.start_estimator(sample_period_s=0.01)
    steps = [est.step(row) for row in x]
    hs = np.flatnonzero(rec.gait_event)
    assert all(s.status & online.Status.NO_UPDATE for s in steps[: hs[0]])
    # from the strike's detection on (its debounce and threshold, < 0.1 s)
    assert not any(s.status & online.Status.NO_UPDATE for s in steps[hs[0] + 10:])
    # the phase then rests on the heel: no channel's lag against it is a delay
    assert not any(s.status & online.Status.DELAYED_INPUT for s in steps)
    later = slice(hs[2], None)
    err = phase_difference(np.array([s.phase_pct for s in steps[later]]), rec.phase_pct[later])
    assert np.sqrt(np.mean(err**2)) < 5.0, np.sqrt(np.mean(err**2))
    ia = walker_model.channel_names.index("ankle_angle_deg")
    truth = rec.data[later, rec.index("ankle_angle_deg")]
    ankle = np.array([s.mean[ia] for s in steps[later]])
    live = walker_model.start_estimator(sample_period_s=0.01)
    ankle_live = np.array([live.step(r).mean[ia]
                           for r in rec.select(walker_model.observed_names)])[later]
    rmse = float(np.sqrt(np.mean((ankle - truth) ** 2)))
    rmse_live = float(np.sqrt(np.mean((ankle_live - truth) ** 2)))
    assert rmse < rmse_live + 2.0, (rmse, rmse_live)


def test_a_phase_restart_clears_delay_flags_that_would_keep_it_from_restarting(walker_model):
    """No insole, and the shank IMU 100 ms late for 6 s: the delayed-input check flags the
    phase sensors, the gate finds them missing and restarts the phase, and the restart waits
    for a usable lookup. The check used to run only on a started phase, so its flags stood and
    the phase never restarted (no update for the rest of the walk, phase RMSE 29 %). A restart
    now forgets the lags measured against the phase it discards."""
    rec = simulate_walk(draw_subject(79), SpeedProfile.constant(1.0), 30.0, 100.0, seed=6)
    x = rec.select(walker_model.observed_names).copy()
    for name in ("heel_pressure_mbar", "toe_pressure_mbar"):
        x[:, walker_model.observed_names.index(name)] = np.nan
    for name in CHANNELS["phase"]:
        j = walker_model.observed_names.index(name)
        x[800:1400, j] = x[790:1390, j]  # 10 samples late from 8 to 14 s
    est = walker_model.start_estimator(sample_period_s=0.01, delayed_input_s=0.03)
    steps = [est.step(row) for row in x]
    assert any(s.status & online.Status.DELAYED_INPUT for s in steps[800:1400])
    later = slice(2000, None)
    assert not any(s.status & online.Status.NO_UPDATE for s in steps[later])
    err = phase_difference(np.array([s.phase_pct for s in steps[later]]), rec.phase_pct[later])
    assert np.sqrt(np.mean(err**2)) < 5.0, np.sqrt(np.mean(err**2))


def test_acquisition_rate_gain_finds_the_cadence_without_heel_strikes(walker_model):
    """No insole, a slow walker: the rate starts at the prior's mean cadence. A higher rate
    gain at the start, decaying to the steady one, finds the walker's cadence sooner; once it
    has decayed, the tracker runs at the steady gain."""
    rec = simulate_walk(draw_subject(79), SpeedProfile.constant(0.6), 20.0, 100.0, seed=6)
    x = rec.select(walker_model.observed_names).copy()
    for name in ("heel_pressure_mbar", "toe_pressure_mbar"):
        x[:, walker_model.observed_names.index(name)] = np.nan
    strides_s = np.diff(np.flatnonzero(rec.gait_event)) / 100.0
    true_rate = 100.0 / strides_s.mean()
    rates = {}
    for boost in (0.0, 1.0):
        tracker = replace(walker_model.config.tracker, rate_gain=0.2,
                          acquisition_rate_gain=boost, acquisition_rate_tau_s=2.0)
        est = walker_model.start_estimator(sample_period_s=0.01, tracker=tracker)
        rates[boost] = np.array([est.step(row).phase_rate_pct_per_s for row in x])
    start_error = abs(rates[0.0][0] - true_rate) / true_rate
    assert start_error > 0.1, start_error  # the prior's mean cadence is far off
    err = {b: np.abs(r[200:600] - true_rate).mean() for b, r in rates.items()}  # 2-6 s
    assert err[1.0] < 0.5 * err[0.0], err
    # after 20 time constants the boost is gone: each innovation moves the rate as much
    late = slice(1800, None)
    assert np.std(np.diff(rates[1.0][late])) < 1.2 * np.std(np.diff(rates[0.0][late]))


@pytest.mark.parametrize("field,value", [("acquisition_rate_gain", -0.1),
                                         ("acquisition_rate_gain", float("nan")),
                                         ("acquisition_rate_gain", float("inf")),
                                         ("acquisition_rate_gain", "1.0"),
                                         ("rate_gain", float("inf")),
                                         ("acquisition_rate_tau_s", 0.0),
                                         ("acquisition_rate_tau_s", float("inf")),
                                         ("acquisition_rate_tau_s", True)])
def test_acquisition_rate_gain_settings_are_validated(field, value):
    with pytest.raises(PIPValueError, match=field):
        PIPConfig.from_dict({"channels": CHANNELS, "tracker": {field: value}})


def test_missing_phase_sensors_do_not_restart_the_phase(walker_model):
    """No insole, the shank IMU missing for 5 s: the phase runs on at its cadence. Missing
    sensors are no evidence against the running phase; the gate used to count them as
    implausible and restart the phase after 1.5 strides, which then stood still, waiting for
    a lookup, until the sensors came back (phase RMSE over the dropout's second half 25 %)."""
    rec = simulate_walk(draw_subject(79), SpeedProfile.constant(1.0), 25.0, 100.0, seed=6)
    x = rec.select(walker_model.observed_names).copy()
    for name in ("heel_pressure_mbar", "toe_pressure_mbar"):
        x[:, walker_model.observed_names.index(name)] = np.nan
    for name in CHANNELS["phase"]:
        x[1000:1500, walker_model.observed_names.index(name)] = np.nan
    est = walker_model.start_estimator(sample_period_s=0.01)
    steps = [est.step(row) for row in x]
    late = slice(1250, 1500)  # the dropout's second half
    phase = np.array([s.phase_pct for s in steps[late]])
    err = phase_difference(phase, rec.phase_pct[late])
    assert np.sqrt(np.mean(err**2)) < 8.0, np.sqrt(np.mean(err**2))
    assert all(s.status & online.Status.PHASE_EXTRAPOLATED for s in steps[late])


def _imu_only_phase_rmse(model, rec, shank_missing, window):
    """Phase RMSE (%) over ``window`` (a slice) without the insole, the shank pair missing on
    ``shank_missing`` (a slice), and the steps."""
    x = rec.select(model.observed_names).copy()
    for name in ("heel_pressure_mbar", "toe_pressure_mbar"):
        x[:, model.observed_names.index(name)] = np.nan
    for name in CHANNELS["phase"]:
        x[shank_missing, model.observed_names.index(name)] = np.nan
    est = model.start_estimator(sample_period_s=0.01)
    steps = [est.step(row) for row in x]
    err = phase_difference(np.array([s.phase_pct for s in steps[window]]),
                           rec.phase_pct[window])
    return float(np.sqrt(np.mean(err**2))), steps


def test_the_thigh_fallback_starts_and_tracks_the_phase_with_the_shank_dead_from_power_up(
        walker_model, thigh_fallback_model):
    """No insole and no shank IMU: without a fallback nothing can start the phase (every
    sample extrapolated, no update); the thigh's lookup starts it and tracks it."""
    rec = simulate_walk(draw_subject(83), SpeedProfile.ramp(0.7, 1.2, 0.0, 25.0), 25.0, 100.0,
                        seed=8)
    window = slice(500, None)
    rmse, steps = _imu_only_phase_rmse(thigh_fallback_model, rec, slice(None), window)
    assert rmse < 10.0, rmse
    # At 100 Hz every sample is an update sample (the training sample period).
    assert all(s.status & online.Status.PHASE_FALLBACK for s in steps[window])
    assert not any(s.status & online.Status.PHASE_EXTRAPOLATED for s in steps[window])
    _, plain = _imu_only_phase_rmse(walker_model, rec, slice(None), window)
    assert all(s.status & online.Status.PHASE_EXTRAPOLATED for s in plain[window])
    assert not any(s.status & online.Status.PHASE_FALLBACK for s in plain)


def test_the_thigh_fallback_tracks_the_phase_through_a_shank_dropout(
        walker_model, thigh_fallback_model):
    """No insole, the shank IMU missing for 10 s: the phase runs on at its last cadence
    without a fallback, and drifts; the thigh's lookup keeps it. With the shank present, the
    fallback is not used (also not where the gate holds the shank out: the thigh's own bias
    pulling the phase would keep the shank out)."""
    rec = simulate_walk(draw_subject(84), SpeedProfile.constant(1.0), 30.0, 100.0, seed=9)
    dropout, window = slice(1000, 2000), slice(1500, 2000)
    with_fallback, steps = _imu_only_phase_rmse(thigh_fallback_model, rec, dropout, window)
    without, _ = _imu_only_phase_rmse(walker_model, rec, dropout, window)
    assert with_fallback < 0.5 * without, (with_fallback, without)
    assert all(s.status & online.Status.PHASE_FALLBACK for s in steps[dropout])
    # Not while the shank is there, also not where the gate holds it out.
    assert not any(s.status & online.Status.PHASE_FALLBACK for s in steps[:1000] + steps[2000:])


def test_the_thigh_fallback_is_calibrated_to_the_person_while_the_shank_is_there(
        thigh_fallback_model, monkeypatch):
    """The thigh's lookup is biased by each person's own thigh timing; measured against the
    phase the shank sets before the dropout, the bias is taken out during it. Over 5 people
    (on this small model the gain is uneven: 2 of the 5 lose up to 0.5 %, one gains 4 %)."""
    walks = [simulate_walk(draw_subject(s), SpeedProfile.constant(1.0), 20.0, 100.0, seed=9)
             for s in range(84, 89)]
    dropout = slice(1000, 2000)

    def rms_over_people():
        return np.sqrt(np.mean([
            _imu_only_phase_rmse(thigh_fallback_model, rec, dropout, dropout)[0] ** 2
            for rec in walks]))

    calibrated = rms_over_people()
    monkeypatch.setattr(PhaseFallback, "calibrate", lambda self, *args: None)
    raw = rms_over_people()
    assert calibrated < 0.9 * raw, (calibrated, raw)


def test_estimator_state_carries_the_fallback_calibration(thigh_fallback_model):
    rec = simulate_walk(draw_subject(85), SpeedProfile.constant(1.1), 20.0, 100.0, seed=4)
    x = rec.select(thigh_fallback_model.observed_names).copy()
    for name in CHANNELS["phase"]:
        x[1200:, thigh_fallback_model.observed_names.index(name)] = np.nan
    a = thigh_fallback_model.start_estimator(sample_period_s=0.01)
    for row in x[:1000]:
        a.step(row)
    state = a.get_state()
    assert state["fallback"].shape == (2, 20) and state["fallback"][0].any()
    b = thigh_fallback_model.start_estimator(sample_period_s=0.01)
    b.set_state(state)
    for row in x[1000:1600]:
        ra, rb = a.step(row), b.step(row)
        assert ra.phase_pct == rb.phase_pct and np.array_equal(ra.mean, rb.mean)
    # A state from before the fallback: the calibration starts anew, nothing fails.
    c = thigh_fallback_model.start_estimator(sample_period_s=0.01)
    c.set_state({k: v for k, v in state.items() if k != "fallback"})
    assert not c.get_state()["fallback"].any()


def test_the_cadence_guard_resets_a_rate_locked_far_off(walker_model):
    """Without the insole this walker's tracker starts 18 % slow and slips into a lock 15-20 %
    off for 10 s (the running phase laps the lookup); the stride time between two mid-swing
    peaks of the shank's velocity resets the rate once. With the insole the heel strikes keep
    the rate, and the guard never fires: the outputs are the same as without it. The locked
    reference runs without the delayed-input check, which on its own also breaks this lock
    (it flags channels whose lags the lapping phase scrambles: phase RMSE 21.5 -> 9.5 %)."""
    rec = simulate_walk(draw_subject(84), SpeedProfile.constant(1.0), 20.0, 100.0, seed=9)

    def run(insole: bool, guard: bool, delay_check: bool = True):
        x = rec.select(walker_model.observed_names).copy()
        if not insole:
            for name in ("heel_pressure_mbar", "toe_pressure_mbar"):
                x[:, walker_model.observed_names.index(name)] = np.nan
        est = walker_model.start_estimator(
            sample_period_s=0.01, use_cadence_guard=guard,
            **({} if delay_check else {"delayed_input_s": 0.0}))
        steps = [est.step(row) for row in x]
        err = phase_difference(np.array([s.phase_pct for s in steps[500:]]),
                               rec.phase_pct[500:])
        return float(np.sqrt(np.mean(err**2))), steps

    locked, _ = run(insole=False, guard=False, delay_check=False)
    guarded, steps = run(insole=False, guard=True)
    assert guarded < 0.5 * locked, (guarded, locked)
    fired = [k for k, s in enumerate(steps) if s.status & online.Status.CADENCE_RESET]
    assert len(fired) == 1 and fired[0] < 1000
    assert steps[fired[0]].phase_rate_pct_per_s == pytest.approx(100.0, rel=0.05)
    plain, plain_steps = run(insole=True, guard=False)
    with_guard, guard_steps = run(insole=True, guard=True)
    assert with_guard == plain
    assert not any(s.status & online.Status.CADENCE_RESET for s in guard_steps)
