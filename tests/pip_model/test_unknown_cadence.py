"""The prior before a person's stride is measured, and the conditioning on the measured cadence."""

import math

import numpy as np
import pytest
from walker_channels import CHANNELS

from pip_model.cadence_prior import log_stride_duration
from pip_model.config import PIPConfig
from pip_model.errors import PIPFileError, PIPValueError
from pip_model.primitive import PeriodicInteractionPrimitive
from pip_model.unknown_cadence import (
    UnknownCadence,
    condition_on_cadence,
    unknown_cadence_prior,
)
from pip_model.weights import shrink_cross_block
from plant_models.gait import SpeedProfile, simulate_walk
from plant_models.population import draw_subject, draw_subjects


def _random_cov(rng, n):
    a = rng.standard_normal((n, 2 * n))
    return a @ a.T / (2 * n) + 0.1 * np.eye(n)


def test_with_nothing_observed_the_measured_cadence_gives_the_line_and_its_covariance():
    rng = np.random.default_rng(0)
    cov, slope, m0 = _random_cov(rng, 6), rng.standard_normal(6), rng.standard_normal(6)
    prior = unknown_cadence_prior(cov, slope, 0.04, [], [])
    np.testing.assert_allclose(prior.cov, cov + 0.04 * np.outer(slope, slope))
    k, r = prior.observation()
    mean, p = m0.copy(), prior.cov.copy()
    condition_on_cadence(mean, p, m0, k, r, deviation=0.3)
    np.testing.assert_allclose(mean, m0 + 0.3 * slope, atol=1e-10)
    np.testing.assert_allclose(p, cov, atol=1e-10)
    assert np.array_equal(p, p.T)


def test_conditioning_after_the_sensors_is_the_joint_gaussian_posterior():
    """Weights and cadence jointly Gaussian, sensors seeing the weights only: conditioning the
    weights on the sensors and then on the cadence equals conditioning the joint on both."""
    rng = np.random.default_rng(1)
    n, control = 8, slice(6, 8)
    cov, slope = _random_cov(rng, n), rng.standard_normal(n)
    prior = unknown_cadence_prior(cov, slope, 0.05, [control], [0.4])
    # The shrinkage acts on the added spread as on the covariance: cross terms only.
    added = prior.cov - cov
    np.testing.assert_allclose(
        added, shrink_cross_block(0.05 * np.outer(slope, slope), control, 0.4), atol=1e-12)
    np.testing.assert_allclose(prior.cross[control], 0.6 * 0.05 * slope[control])
    np.testing.assert_allclose(prior.cross[:6], 0.05 * slope[:6])
    m0 = rng.standard_normal(n)
    h = rng.standard_normal((3, n))  # three sensor readings of the weights
    noise = np.diag([0.2, 0.5, 0.1])
    y = rng.standard_normal(3)
    u = 0.12
    # The joint of (w, u) conditioned on y and u at once.
    joint = np.block([[prior.cov, prior.cross[:, None]],
                      [prior.cross[None, :], np.array([[prior.var]])]])
    obs = np.block([[h, np.zeros((3, 1))], [np.zeros((1, n)), np.ones((1, 1))]])
    s = obs @ joint @ obs.T + np.diag([*np.diag(noise), 0.0])
    gain = joint @ obs.T @ np.linalg.inv(s)
    innovation = np.r_[y - h @ m0, u]
    want_mean = (np.r_[m0, 0.0] + gain @ innovation)[:n]
    want_cov = (joint - gain @ obs @ joint)[:n, :n]
    # The weights alone: the sensors first, then the cadence as one more observation.
    g = prior.cov @ h.T @ np.linalg.inv(h @ prior.cov @ h.T + noise)
    mean = m0 + g @ (y - h @ m0)
    p = prior.cov - g @ h @ prior.cov
    p = (p + p.T) / 2
    k, r = prior.observation()
    condition_on_cadence(mean, p, m0, k, r, u)
    np.testing.assert_allclose(mean, want_mean, atol=1e-9)
    np.testing.assert_allclose(p, want_cov, atol=1e-9)


def test_an_impossible_joint_prior_is_refused():
    cov = np.eye(3)
    with pytest.raises(PIPValueError, match="uncovered_var"):
        unknown_cadence_prior(cov, np.ones(3), 0.0, [], [])
    with pytest.raises(PIPValueError, match="does not exceed"):
        UnknownCadence(cov, np.ones(3), 1.0).observation()  # the weights would explain 3x it
    with pytest.raises(PIPValueError, match="positive definite"):
        UnknownCadence(-cov, np.ones(3), 1.0).observation()


def _config(covariance: str) -> PIPConfig:
    return PIPConfig.from_dict({"channels": CHANNELS,
                                "model": {"control_cross_shrinkage": "cv",
                                          "cadence_prior": True,
                                          "cadence_covariance": covariance}})


@pytest.fixture(scope="module")
def models():
    recs = [simulate_walk(s, SpeedProfile.constant(v), 30.0, 100.0, seed=10 * i + j)
            for i, s in enumerate(draw_subjects(4, 11))
            for j, v in enumerate((0.6, 0.9, 1.3))]
    return {c: PeriodicInteractionPrimitive(_config(c)).fit(recs) for c in ("residual", "pooled")}


@pytest.fixture(scope="module")
def walk():
    return simulate_walk(draw_subject(5100), SpeedProfile.constant(0.6), 12.0, 100.0, seed=3)


def test_training_adds_the_spread_the_covariance_leaves_out(models, tmp_path):
    model = models["residual"]
    unknown = model.unknown_cadence_
    assert models["pooled"].unknown_cadence_ is None  # the pooled one covers every cadence
    assert unknown is not None and 0.005 < unknown.var < 0.1
    # Along the slope the prior is wider, elsewhere the same.
    added = unknown.cov - model.weight_cov_
    slope = model.cadence_prior_.slope
    assert slope @ added @ slope > 0.5 * unknown.var * (slope @ slope) ** 2
    unknown.observation()  # a valid joint prior
    back = PeriodicInteractionPrimitive.load(model.save(tmp_path / "m.npz"))
    np.testing.assert_array_equal(back.unknown_cadence_.cov, unknown.cov)
    np.testing.assert_array_equal(back.unknown_cadence_.cross, unknown.cross)
    assert back.unknown_cadence_.var == unknown.var


def test_model_file_needs_all_its_arrays_and_a_valid_joint_prior(models, tmp_path):
    path = models["residual"].save(tmp_path / "m.npz")
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    older = {k: v for k, v in arrays.items() if not k.startswith("unknown_cadence_")}
    np.savez(tmp_path / "older.npz", **older)
    assert PeriodicInteractionPrimitive.load(tmp_path / "older.npz").unknown_cadence_ is None
    part = dict(older, unknown_cadence_var=arrays["unknown_cadence_var"])
    np.savez(tmp_path / "part.npz", **part)
    with pytest.raises(PIPFileError, match="all or none"):
        PeriodicInteractionPrimitive.load(tmp_path / "part.npz")
    bad = dict(arrays, unknown_cadence_var=np.array([1e-12]))
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(PIPFileError, match="does not exceed"):
        PeriodicInteractionPrimitive.load(tmp_path / "bad.npz")


def test_the_estimator_starts_wide_and_conditions_on_the_first_stride(models, walk):
    model = models["residual"]
    x = walk.select(model.observed_names)
    est = model.start_estimator(sample_period_s=0.01)
    known = model.start_estimator(sample_period_s=0.01, use_unknown_cadence=False)
    np.testing.assert_array_equal(est._pb, model.unknown_cadence_.cov)
    np.testing.assert_array_equal(known._pb, model.weight_cov_)
    k = 0
    while not est._cadence_known:
        est.step(x[k])
        known.step(x[k])
        k += 1
    assert k < est._assume_cadence_k  # heel strikes measured a stride in time
    # The measured cadence (0.6 m/s: slower than the mean) moved the mean along the slope: the
    # two estimators' means now differ in the slope's direction less than before the stride
    # would suggest, and the prior it forgets toward is the one for a known cadence.
    assert est._prior_cov_term is est._known_cov_term
    x_measured = model.cadence_prior_.clip(log_stride_duration(est.rate_pct_per_s))
    assert est._cadence_x == x_measured
    slope = model.cadence_prior_.slope
    moved = slope @ (est.mean - est._unknown_mean) / (slope @ slope)
    assert 0.3 * (x_measured - known._cadence_x) < moved
    for j in range(k, x.shape[0]):
        a, b = est.step(x[j]), known.step(x[j])
    # Long after the first stride the two are the same estimator again (the forgetting's
    # 0.2 s): their ankle estimates agree closely.
    assert abs(a.mean[model.channel_names.index("ankle_angle_deg")]
               - b.mean[model.channel_names.index("ankle_angle_deg")]) < 0.05


def test_without_heel_strikes_the_mean_cadence_is_taken_after_two_slow_strides(models, walk):
    model = models["residual"]
    names = model.observed_names
    x = walk.select(names).copy()
    x[:, [i for i, n in enumerate(names) if n.endswith("_mbar")]] = math.nan  # no insole
    est = model.start_estimator(sample_period_s=0.01)
    slowest_s = 100.0 / model.phase_rate_range_pct_per_s_[0]
    assert est._assume_cadence_k * 0.01 == pytest.approx(2 * slowest_s, abs=0.011)
    last = est._assume_cadence_k - 1
    for k in range(last):
        est.step(x[k])
    assert est._prior_cov_term is est._unknown_cov_term and not est._cadence_known
    state = est.get_state()
    trace = np.trace(est._pb)
    est.step(x[last])
    assert est._prior_cov_term is est._known_cov_term
    assert np.trace(est._pb) < trace
    # A state taken just before it restores to the same path.
    other = model.start_estimator(sample_period_s=0.01)
    other.set_state(state)
    assert other._prior_cov_term is other._unknown_cov_term
    other.step(x[last])
    for k in range(last + 1, x.shape[0]):
        np.testing.assert_array_equal(est.step(x[k]).mean, other.step(x[k]).mean)
