"""The prior that follows the cadence: regression, training, online estimator, model file."""

import math
from dataclasses import replace

import numpy as np
import pytest
from walker_channels import CHANNELS

from pip_model.cadence_prior import (
    MIN_LOG_DURATION_SD,
    fit_cadence_regression,
    log_stride_duration,
)
from pip_model.config import PIPConfig
from pip_model.errors import PIPFileError, PIPValueError
from pip_model.primitive import PeriodicInteractionPrimitive
from plant_models.gait import SpeedProfile, simulate_walk
from plant_models.population import draw_subject, draw_subjects


def _config(cadence: bool) -> PIPConfig:
    return PIPConfig.from_dict({"channels": CHANNELS,
                                "model": {"control_cross_shrinkage": "cv",
                                          "cadence_prior": cadence}})


@pytest.fixture(scope="module")
def recordings():
    return [simulate_walk(s, SpeedProfile.constant(v), 30.0, 100.0, seed=10 * i + j)
            for i, s in enumerate(draw_subjects(4, 11))
            for j, v in enumerate((0.6, 0.9, 1.3))]


@pytest.fixture(scope="module")
def models(recordings):
    return {c: PeriodicInteractionPrimitive(_config(c)).fit(recordings) for c in (False, True)}


@pytest.fixture(scope="module")
def slow_walk():
    return simulate_walk(draw_subject(4242), SpeedProfile.ramp(0.6, 1.2, 0.0, 20.0), 20.0,
                         100.0, seed=5)


def test_regression_recovers_a_linear_relation_and_centres_the_residuals():
    rng = np.random.default_rng(0)
    durations = np.exp(rng.uniform(-0.1, 0.5, 400))
    slope_true = rng.standard_normal(12)
    x = np.log(durations)
    noise = 0.01 * rng.standard_normal((400, 12))
    weights = 3.0 + np.outer(x - x.mean(), slope_true) + noise
    prior = fit_cadence_regression(weights, durations)
    np.testing.assert_allclose(prior.slope, slope_true, atol=0.01)
    assert prior.log_duration_ref == pytest.approx(x.mean())
    assert prior.log_duration_range == (x.min(), x.max())
    pooled = weights.mean(axis=0)
    np.testing.assert_allclose(prior.mean_at(pooled, prior.log_duration_ref), pooled)
    # At each cycle's cadence the line leaves only the noise.
    at = np.array([prior.mean_at(pooled, xi) for xi in x])
    np.testing.assert_allclose(weights - at, noise - noise.mean(axis=0), atol=0.005)
    # Outside the training cadences it holds the end value.
    np.testing.assert_array_equal(prior.mean_at(pooled, x.max() + 1.0),
                                  prior.mean_at(pooled, x.max()))


def test_regression_needs_a_spread_of_cadences_and_valid_input():
    w = np.ones((10, 3))
    assert fit_cadence_regression(w, np.full(10, 1.1)) is None
    spread = np.exp(np.linspace(0, 0.5 * MIN_LOG_DURATION_SD, 10))
    assert fit_cadence_regression(w, spread) is None
    with pytest.raises(PIPValueError, match="durations"):
        fit_cadence_regression(w, np.r_[np.ones(9), 0.0])
    with pytest.raises(PIPValueError, match="shapes"):
        fit_cadence_regression(w, np.ones(9))


def test_training_adds_the_cadence_prior_and_leaves_the_pooled_prior_alone(models):
    plain, cad = models[False], models[True]
    assert plain.cadence_prior_ is None and not plain.report_.cadence_prior
    prior = cad.cadence_prior_
    assert prior is not None and cad.report_.cadence_prior
    assert "prior mean follows the cadence: yes" in cad.report_.format()
    np.testing.assert_array_equal(cad.weight_mean_, plain.weight_mean_)
    np.testing.assert_array_equal(cad.weight_cov_, plain.weight_cov_)
    assert np.abs(prior.slope).max() > 0
    lo, hi = prior.log_duration_range
    assert lo < prior.log_duration_ref < hi
    # The training cadences span the walks' speeds (0.6-1.3 m/s): at least 25 % apart.
    assert hi - lo > math.log(1.25)


def test_switched_off_the_estimator_is_the_pooled_model_exactly(models, slow_walk):
    x = slow_walk.select(models[True].observed_names)
    a = models[False].start_estimator(sample_period_s=0.01, lookahead_s=0.02)
    b = models[True].start_estimator(sample_period_s=0.01, lookahead_s=0.02,
                                     use_cadence_prior=False)
    for k in range(x.shape[0]):
        ra, rb = a.step(x[k]), b.step(x[k])
        assert ra.status == rb.status
        np.testing.assert_array_equal(ra.mean, rb.mean)
        np.testing.assert_array_equal(ra.lookahead_sd, rb.lookahead_sd)


def test_the_prior_mean_follows_the_tracked_cadence(models):
    model = models[True]
    prior = model.cadence_prior_
    est = model.start_estimator(sample_period_s=0.01)
    x0 = prior.clip(log_stride_duration(est.rate_pct_per_s))
    np.testing.assert_allclose(est.mean, prior.mean_at(model.weight_mean_, x0))
    # Nothing observed (no update), the rate set 15 % slower: until heel strikes have
    # measured a stride the rate is the lookup's guess, and the mean stays.
    nothing = np.full(len(model.observed_names), np.nan)
    est.rate_pct_per_s *= 0.85
    x1 = prior.clip(log_stride_duration(est.rate_pct_per_s))
    assert x1 != x0
    for _ in range(3):
        est.step(nothing)
    np.testing.assert_allclose(est.mean, prior.mean_at(model.weight_mean_, x0), atol=1e-9)
    # Once a stride is measured the mean moves along the line.
    est._cadence_known = True
    for _ in range(3):
        est.step(nothing)
    np.testing.assert_allclose(est.mean, prior.mean_at(model.weight_mean_, x1), atol=1e-9)
    # Far outside the training cadences the prior does not extrapolate.
    est.rate_pct_per_s = 5.0
    est.step(nothing)
    at_slowest = prior.mean_at(model.weight_mean_, prior.log_duration_range[1])
    np.testing.assert_allclose(est.mean, at_slowest, atol=1e-9)
    # A rate that is no cadence (a corrupted state) leaves the mean alone.
    for bad in (0.0, -10.0, math.nan, math.inf):
        est.rate_pct_per_s = bad
        est._follow_cadence()
        np.testing.assert_allclose(est.mean, at_slowest, atol=1e-9)


def test_at_a_slow_or_fast_cadence_its_mean_is_nearer_the_walkers_curves(models):
    """Unseen walkers at 0.6 and 1.3 m/s: their mean ankle curve (over true phase) is nearer the
    prior mean at their cadence than the pooled mean, which sits at the middle speed."""
    model = models[True]
    prior = model.cadence_prior_
    b = model.config.n_basis
    ia = model.channel_names.index("ankle_angle_deg")
    bins = np.arange(0.0, 100.0, 2.0) + 1.0
    phi = model.basis_.values(bins)
    for v in (0.6, 1.3):
        curves, durations = [], []
        for i in range(4):
            rec = simulate_walk(draw_subject(5000 + i), SpeedProfile.constant(v), 30.0, 100.0,
                                seed=100 + i)
            idx = np.minimum((rec.phase_pct // 2).astype(int), 49)
            ankle = rec.channel("ankle_angle_deg")
            curves.append([ankle[idx == k].mean() for k in range(50)])
            strikes = rec.time_s[rec.gait_event.astype(bool)]
            durations.append(np.diff(strikes))
        walked = np.mean(curves, axis=0)
        x = math.log(np.mean(np.concatenate(durations)))
        at_cadence = phi @ prior.mean_at(model.weight_mean_, x)[ia * b:(ia + 1) * b]
        pooled = phi @ model.weight_mean_[ia * b:(ia + 1) * b]
        err_cadence = np.sqrt(np.mean((at_cadence - walked) ** 2))
        err_pooled = np.sqrt(np.mean((pooled - walked) ** 2))
        assert err_cadence < 0.8 * err_pooled, (v, err_cadence, err_pooled)


def test_state_round_trip_includes_the_cadence(models, slow_walk):
    model = models[True]
    x = slow_walk.select(model.observed_names)
    a = model.start_estimator(sample_period_s=0.01)
    for k in range(700):
        a.step(x[k])
    state = a.get_state()
    b = model.start_estimator(sample_period_s=0.01)
    b.set_state(state)
    assert b._cadence_x == a._cadence_x
    for k in range(700, x.shape[0]):
        np.testing.assert_array_equal(a.step(x[k]).mean, b.step(x[k]).mean)
    # A state from before the cadence prior (21 scalars) is taken at the rate's cadence.
    old = dict(state, scalars=state["scalars"][:21])
    c = model.start_estimator(sample_period_s=0.01)
    c.set_state(old)
    assert c._cadence_x == pytest.approx(
        model.cadence_prior_.clip(log_stride_duration(c.rate_pct_per_s)))
    bad = dict(state, scalars=np.r_[state["scalars"][:21], math.nan])
    with pytest.raises(PIPValueError, match="cadence"):
        c.set_state(bad)


def test_model_file_keeps_it_and_rejects_broken_ones(models, tmp_path):
    model = models[True]
    path = model.save(tmp_path / "m.npz")
    back = PeriodicInteractionPrimitive.load(path)
    np.testing.assert_array_equal(back.cadence_prior_.slope, model.cadence_prior_.slope)
    assert back.cadence_prior_.log_duration_ref == model.cadence_prior_.log_duration_ref
    assert back.cadence_prior_.log_duration_range == model.cadence_prior_.log_duration_range
    assert PeriodicInteractionPrimitive.load(models[False].save(tmp_path / "p.npz")) \
        .cadence_prior_ is None

    def broken(name, **change):
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        for k, v in change.items():
            if v is None:
                del arrays[k]
            else:
                arrays[k] = v
        out = tmp_path / f"{name}.npz"
        np.savez(out, **arrays)
        return out

    slope = model.cadence_prior_.slope
    ref, lo, hi = model.cadence_prior_.as_array()
    cases = {
        "partial": ({"cadence_weight_slope": None}, "both or neither"),
        "shape": ({"cadence_weight_slope": np.zeros(3)}, "shape"),
        "nan": ({"cadence_weight_slope": np.r_[np.nan, slope[1:]]}, "NaN"),
        "dtype": ({"cadence_log_duration": np.array([1, 0, 2])}, "dtype"),
        "range": ({"cadence_log_duration": np.array([hi + 1.0, lo, hi])}, "reference"),
    }
    for name, (change, message) in cases.items():
        with pytest.raises(PIPFileError, match=message):
            PeriodicInteractionPrimitive.load(broken(name, **change))
    # Cadence arrays in a file whose config has the prior off.
    header = models[False].save(tmp_path / "off.npz")
    with np.load(header, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    with np.load(path, allow_pickle=False) as npz:
        arrays.update({k: npz[k] for k in npz.files if "cadence" in k})
    np.savez(tmp_path / "off2.npz", **arrays)
    with pytest.raises(PIPFileError, match="cadence_prior off"):
        PeriodicInteractionPrimitive.load(tmp_path / "off2.npz")


def test_config_validates_and_round_trips_the_switch():
    cfg = _config(True)
    assert PIPConfig.from_dict(cfg.to_dict()).cadence_prior is True
    assert PIPConfig.from_dict({"channels": CHANNELS}).cadence_prior is False
    with pytest.raises(PIPValueError, match="cadence_prior"):
        replace(cfg, cadence_prior="yes")
    with pytest.raises(PIPValueError, match="cadence_prior"):
        PIPConfig.from_dict({"channels": CHANNELS, "model": {"cadence_prior": 1}})


def test_without_a_spread_of_cadences_the_model_has_no_cadence_prior(recordings, monkeypatch):
    """The regression declines (one cadence): training goes on with the pooled prior only."""
    import pip_model.primitive as primitive

    monkeypatch.setattr(primitive, "fit_cadence_regression", lambda w, d: None)
    model = PeriodicInteractionPrimitive(_config(True)).fit(recordings[:3])
    assert model.cadence_prior_ is None and not model.report_.cadence_prior
    assert "prior mean follows the cadence: no" in model.report_.format()
    est = model.start_estimator(sample_period_s=0.01)
    np.testing.assert_array_equal(est.mean, model.weight_mean_)


def test_the_cadence_prior_benchmark_scores_both_priors_on_the_same_samples(tmp_path):
    import json
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "measure_cadence_prior.py"
    bench = runpy.run_path(str(script), run_name="bench")
    out = tmp_path / "cp.json"
    bench["main"](["--subjects", "1", "--train-subjects", "3", "--train-duration-s", "20",
                   "--duration-s", "12", "--speeds", "0.8", "--workers", "1", "--out", str(out)])
    doc = json.loads(out.read_text())
    res = doc["results"]
    assert doc["protocol"]["unseen_subjects"] == [1000]
    assert set(res["conditions"]) == {"ramp 0.6-1.3 m/s", "0.8 m/s"}
    assert res["walks"] == 2 and 0 <= res["walks_better_with_cadence_prior"] <= 2
    for method in ("pooled_prior", "cadence_prior"):
        assert 0.0 < res[method] < 30.0 and len(res["by_phase_bin_10pct"][method]) == 10
    # A different prior gives different estimates on the same samples.
    assert res["pooled_prior"] != res["cadence_prior"]
    for method in ("pooled_prior", "cadence_prior"):
        assert out.with_suffix(f".{method}.model.npz").is_file()
