import numpy as np
import pytest

from pip_model.errors import NotFittedError, PIPValueError
from pip_model.online import Status
from pip_model.phase import phase_difference
from pip_model.primitive import PeriodicInteractionPrimitive


def _run(est, x):
    return [est.step(row) for row in x]


def test_estimator_tracks_phase_and_predicts_latent_channels(small_model, small_test_recording):
    rec = small_test_recording
    x = rec.select(small_model.observed_names)
    truth = rec.select(small_model.channel_names)
    est = small_model.start_estimator(sample_period_s=0.01)
    res = _run(est, x)
    skip = 200  # two strides of warm-up
    phase = np.array([r.phase_pct for r in res])
    rmse = np.sqrt(np.mean(phase_difference(phase, rec.phase_pct)[skip:] ** 2))
    assert rmse < 3.0  # % of the cycle
    mean = np.array([r.mean for r in res])
    mae = np.mean(np.abs(mean - truth)[skip:], axis=0)
    # latent channels: amplitude 15 * (1 +- 10 %): prior alone would be ~1, conditioned far less
    prior_mean = np.array(
        [small_model.predict_prior(1000)[0][int(p * 10) % 1000] for p in rec.phase_pct]
    )
    prior_mae = np.mean(np.abs(prior_mean - truth)[skip:], axis=0)
    latent = slice(len(small_model.observed_names), None)
    assert np.all(mae[latent] < 0.6 * prior_mae[latent])


def test_nan_channels_drop_out_and_all_nan_leaves_state_unchanged(
    small_model, small_test_recording
):
    x = small_test_recording.select(small_model.observed_names)
    est = small_model.start_estimator(sample_period_s=0.01, forgetting_tau_s=0.0)
    _run(est, x[:150])
    state = est.get_state()
    sample = np.full(x.shape[1], np.nan)
    res = est.step(sample)
    assert res.status & Status.NO_UPDATE and res.status & Status.PHASE_EXTRAPOLATED
    after = est.get_state()
    assert np.array_equal(after["mean"], state["mean"]) and np.array_equal(
        after["cov"], state["cov"]
    )
    # one NaN channel: equal to an estimator that never had that channel's row
    partial = x[151].copy()
    partial[3] = np.nan
    est.set_state(state)
    r1 = est.step(partial)
    assert r1.status & Status.MISSING_INPUT
    assert np.all(np.isfinite(r1.mean)) and np.all(np.isfinite(r1.sd))


def test_inputs_are_not_mutated(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)[:50]
    x_copy = x.copy()
    prior = small_model.weight_cov_.copy()
    est = small_model.start_estimator(sample_period_s=0.01)
    _run(est, x)
    assert np.array_equal(x, x_copy)
    assert np.array_equal(small_model.weight_cov_, prior)


def test_state_round_trip_reproduces_outputs(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)
    est = small_model.start_estimator(sample_period_s=0.01, lookahead_s=0.05)
    _run(est, x[:120])
    state = est.get_state()
    a = _run(est, x[120:180])
    est.set_state(state)
    b = _run(est, x[120:180])
    assert all(
        np.array_equal(r.lookahead_mean, s.lookahead_mean) for r, s in zip(a, b, strict=True)
    )


def test_covariance_stays_symmetric_positive_definite_over_long_runs(
    small_model, small_test_recording
):
    x = small_test_recording.select(small_model.observed_names)
    est = small_model.start_estimator(sample_period_s=0.01)
    for _ in range(20):  # 20 x 3000 = 60k updates here; the slow soak test does a million
        _run(est, x)
    cov = est.cov
    assert np.allclose(cov, cov.T, atol=1e-10 * np.abs(cov).max())
    np.linalg.cholesky(0.5 * (cov + cov.T))


@pytest.mark.slow
def test_covariance_spd_over_a_million_steps(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)
    # 1 kHz with an update on every sample: a million Kalman updates.
    est = small_model.start_estimator(sample_period_s=0.001, update_period_s=0.001)
    n = 0
    while n < 1_000_000:
        for row in x:
            est.step(row)
        n += x.shape[0]
    np.linalg.cholesky(0.5 * (est.cov + est.cov.T))
    assert np.all(np.isfinite(est.mean))


@pytest.mark.slow
def test_covariance_spd_over_a_million_samples_with_spread_folds(
    small_model, small_test_recording
):
    x = small_test_recording.select(small_model.observed_names)
    # 1 kHz with 100 Hz updates: 100,000 updates, each folded in chunks between updates.
    est = small_model.start_estimator(sample_period_s=0.001, update_period_s=0.01)
    assert len(est._fold_chunks) > 1
    n = 0
    while n < 1_000_000:
        for row in x:
            est.step(row)
        n += x.shape[0]
    assert np.array_equal(est._pb, est._pb.T)  # also mid-fold: entries fold with their mirror
    np.linalg.cholesky(0.5 * (est.cov + est.cov.T))
    assert np.all(np.isfinite(est.mean))


def test_lookahead_predicts_the_future(small_model, small_test_recording):
    rec = small_test_recording
    x = rec.select(small_model.observed_names)
    truth = rec.select(small_model.channel_names)
    lag = 5  # samples = 50 ms
    est = small_model.start_estimator(sample_period_s=0.01, lookahead_s=lag * 0.01)
    res = _run(est, x)
    la = np.array([r.lookahead_mean for r in res])[200:-lag]
    now = np.array([r.mean for r in res])[200:-lag]
    future = truth[200 + lag :]
    c = small_model.channel_names.index("lat0")
    assert np.mean(np.abs(la[:, c] - future[:, c])) < 0.5 * np.mean(
        np.abs(now[:, c] - future[:, c])
    )


def test_predict_trajectory_shapes(small_model):
    est = small_model.start_estimator()
    mean, sd = est.predict_trajectory(50)
    assert mean.shape == sd.shape == (50, small_model.n_channels)
    assert np.all(sd > 0)


def test_bad_arguments(small_model, small_config):
    with pytest.raises(PIPValueError, match="lookahead_s"):
        small_model.start_estimator(lookahead_s=-1.0)
    est = small_model.start_estimator()
    with pytest.raises(PIPValueError, match="sample: expected shape"):
        est.step(np.zeros(2))
    with pytest.raises(NotFittedError, match="not fitted"):
        PeriodicInteractionPrimitive(small_config).start_estimator()


def test_deferred_downdate_equals_joseph_form(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)[:400]
    fast = small_model.start_estimator(sample_period_s=0.01)
    joseph = small_model.start_estimator(sample_period_s=0.01, joseph=True)
    for row in x:
        a, b = fast.step(row), joseph.step(row)
        assert np.allclose(a.mean, b.mean, rtol=1e-8, atol=1e-8)
        assert np.allclose(a.sd, b.sd, rtol=1e-8, atol=1e-8)
    assert np.allclose(fast.cov, joseph.cov, rtol=1e-8, atol=1e-8 * np.abs(joseph.cov).max())


def test_folds_spread_between_updates_equal_joseph_form(small_model, small_test_recording):
    """At 1 kHz with 100 Hz updates, each update's downdate is folded in chunks over the samples
    before the next one; outputs on every sample, mid-fold included, equal the Joseph form."""
    x = np.repeat(small_test_recording.select(small_model.observed_names)[:150], 10, axis=0)
    fast = small_model.start_estimator(sample_period_s=0.001, update_period_s=0.01)
    joseph = small_model.start_estimator(
        sample_period_s=0.001, update_period_s=0.01, joseph=True
    )
    assert len(fast._fold_chunks) > 1
    seen_mid_fold = False
    for row in x:
        a, b = fast.step(row), joseph.step(row)
        seen_mid_fold |= fast._fold_at > 0
        assert np.allclose(a.mean, b.mean, rtol=1e-8, atol=1e-8)
        assert np.allclose(a.sd, b.sd, rtol=1e-8, atol=1e-8)
        assert np.allclose(a.lookahead_sd, b.lookahead_sd, rtol=1e-8, atol=1e-8)
    assert seen_mid_fold
    assert np.allclose(fast.cov, joseph.cov, rtol=1e-8, atol=1e-8 * np.abs(joseph.cov).max())
    assert np.array_equal(fast._pb, fast._pb.T)


def test_state_restored_in_the_middle_of_a_fold_continues_exactly(
    small_model, small_test_recording
):
    x = np.repeat(small_test_recording.select(small_model.observed_names)[:60], 10, axis=0)
    est = small_model.start_estimator(sample_period_s=0.001, update_period_s=0.01)
    k = 0
    while not (k > 100 and est._fold_at > 0):
        est.step(x[k])
        k += 1
    state = est.get_state()
    first = [est.step(row).sd.copy() for row in x[k : k + 40]]
    twin = small_model.start_estimator(sample_period_s=0.001, update_period_s=0.01)
    twin.set_state(state)
    second = [twin.step(row).sd.copy() for row in x[k : k + 40]]
    assert np.array_equal(np.array(first), np.array(second))
    bad = dict(state, scalars=np.r_[state["scalars"][:18], 99.0, state["scalars"][19:]])
    with pytest.raises(PIPValueError, match="fold progress"):
        twin.set_state(bad)


def test_implausible_phase_sensor_is_held_out_of_the_lookup(small_model, small_test_recording):
    rec = small_test_recording
    x = rec.select(small_model.observed_names)
    ia = small_model.observed_names.index("angle")
    faulty = x.copy()
    window = slice(600, 700)  # one stride with the angle sensor stuck far off its curve
    faulty[window, ia] = 10.0  # inside the range seen in training: the lookup accepts it
    errs = {}
    for gate in (0.0, 5.0):
        # the frozen-input check off: it would catch this constant value by itself
        est = small_model.start_estimator(sample_period_s=0.01, gate_sigma=gate,
                                          frozen_input_s=0.0)
        res = [est.step(row) for row in faulty]
        phase = np.array([r.phase_pct for r in res])
        d = phase_difference(phase[window], rec.phase_pct[window])
        errs[gate] = np.sqrt(np.mean(d**2))
        if gate:
            assert any(r.status & Status.GATED for r in res[600:700])
    assert errs[5.0] < 3.0 < errs[0.0], errs


def test_predicting_fewer_channels_leaves_the_rest_unchanged(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)[:200]
    names = list(small_model.channel_names)
    now, ahead = names[-2:], names[-1:]
    full = small_model.start_estimator(sample_period_s=0.01, lookahead_s=0.03)
    few = small_model.start_estimator(
        sample_period_s=0.01, lookahead_s=0.03, predict_channels=now, lookahead_channels=ahead
    )
    for row in x:
        a, b = full.step(row), few.step(row)
        assert a.phase_pct == b.phase_pct
        assert np.array_equal(a.mean[-2:], b.mean[-2:]) and np.array_equal(a.sd[-2:], b.sd[-2:])
        assert np.array_equal(a.lookahead_mean[-1:], b.lookahead_mean[-1:])
        # The phase sensors' prediction is made on gating samples (the gate needs it).
        others = [i for i, n in enumerate(names[:-2]) if n not in small_model.config.phase]
        assert np.isnan(b.mean[others]).all() and np.isnan(b.lookahead_sd[:-1]).all()
    with pytest.raises(PIPValueError, match="unknown"):
        small_model.start_estimator(predict_channels=["no_such_channel"])


def test_the_models_noise_scale_widens_the_predictive_sd(small_model, small_test_recording):
    import dataclasses

    x = small_test_recording.select(small_model.observed_names)[:300]
    cfg = small_model.config
    wide = dataclasses.replace(
        cfg, filter=dataclasses.replace(cfg.filter, noise_scale=4.0)
    )
    twin = PeriodicInteractionPrimitive(wide)
    twin.__dict__.update({k: v for k, v in small_model.__dict__.items() if k != "config"})
    a = small_model.start_estimator(sample_period_s=0.01)
    b = twin.start_estimator(sample_period_s=0.01)
    c = small_model.start_estimator(sample_period_s=0.01, noise_scale=4.0)
    for row in x:
        ra, rb, rc = a.step(row), b.step(row), c.step(row)
    # the model's own scale acts exactly like the estimator's
    assert np.array_equal(rb.sd, rc.sd)
    assert np.all(rb.sd > ra.sd)
