"""The prior covariance with the cadence prior: about the line, pooled, or cross-validated."""

import numpy as np
import pytest
from walker_channels import CHANNELS

from pip_model.cadence_covariance import (
    BLEND_GRID,
    cadence_line,
    cv_blend,
    residual_covariance,
)
from pip_model.config import PIPConfig
from pip_model.errors import PIPValueError
from pip_model.primitive import PeriodicInteractionPrimitive
from pip_model.weights import shrunk_covariance
from plant_models.gait import SpeedProfile, simulate_walk
from plant_models.population import draw_subjects


def _config(covariance: str) -> PIPConfig:
    return PIPConfig.from_dict({"channels": CHANNELS,
                                "model": {"control_cross_shrinkage": "cv",
                                          "cadence_prior": True,
                                          "cadence_covariance": covariance}})


def _people(n_people: int, slope: float, rng, cycles_per_person: int = 30):
    """Weights of 2 observed dims and 1 control dim per cycle: a person's own offset (shared
    by the observed dims and the control, so the sensors tell the person) plus ``slope`` times
    the cycle's log duration, each person walking at cadences around their own."""
    w, x, person = [], [], []
    for p in range(n_people):
        offset = rng.standard_normal()
        xp = rng.uniform(-0.3, 0.3) + 0.05 * rng.standard_normal(cycles_per_person)
        noise = 0.1 * rng.standard_normal((cycles_per_person, 3))
        w.append(offset + np.outer(xp, [slope, -slope, slope]) + noise)
        x.append(xp)
        person += [p] * cycles_per_person
    return np.vstack(w), np.concatenate(x), person


def _blend(w, x, person):
    return cv_blend(w, x, person, [slice(2, 3)], [0.0], slice(0, 2), 0.01 * np.eye(2),
                    np.eye(1))


def test_the_line_and_the_spread_about_it():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.2, 0.4, 500)
    noise = 0.05 * rng.standard_normal((500, 4))
    slope = np.array([1.0, -2.0, 0.5, 0.0])
    w = 3.0 + np.outer(x, slope) + noise
    mean, fitted, xm = cadence_line(w, x)
    np.testing.assert_allclose(fitted, slope, atol=0.02)
    assert xm == pytest.approx(x.mean())
    np.testing.assert_allclose(mean, w.mean(axis=0))
    # About the line only the noise is left; the pooled covariance also has the speed's part.
    resid = residual_covariance(w, x)
    np.testing.assert_allclose(np.diag(resid), 0.05**2, rtol=0.2)
    assert np.all(np.diag(shrunk_covariance(w)[1])[:3] > 3 * np.diag(resid)[:3])
    # Without a spread of durations the line is flat.
    assert not cadence_line(w, np.full(500, 0.1))[1].any()


def test_cross_validation_takes_the_line_when_the_speed_explains_the_weights():
    """Many people whose weights follow their cadence: the covariance about the line wins."""
    w, x, person = _people(20, slope=3.0, rng=np.random.default_rng(1))
    g, rmse = _blend(w, x, person)
    assert g == 0.0 and rmse[0.0] < rmse[1.0]
    assert set(rmse) == set(BLEND_GRID)


def test_cross_validation_keeps_the_pooled_covariance_when_the_line_is_noise():
    """Few people, and their weights do not depend on the cadence: the line fitted on the other
    persons is spurious (each walks at cadences of their own), and the pooled covariance,
    which also covers it, predicts better."""
    w, x, person = _people(3, slope=0.0, rng=np.random.default_rng(2))
    g, rmse = _blend(w, x, person)
    assert g == 1.0 and rmse[1.0] < rmse[0.0]


def test_one_person_gives_the_pooled_covariance_and_bad_input_is_refused():
    w, x, person = _people(1, slope=1.0, rng=np.random.default_rng(3))
    assert _blend(w, x, person) == (1.0, {})
    with pytest.raises(PIPValueError, match="disagree"):
        _blend(w, x[:-1], person)


@pytest.fixture(scope="module")
def recordings():
    return [simulate_walk(s, SpeedProfile.constant(v), 30.0, 100.0, seed=10 * i + j)
            for i, s in enumerate(draw_subjects(4, 11))
            for j, v in enumerate((0.6, 0.9, 1.3))]


def test_training_blends_the_covariances_and_the_file_keeps_the_choice(recordings, tmp_path):
    models = {c: PeriodicInteractionPrimitive(_config(c)).fit(recordings)
              for c in ("pooled", "residual", "cv")}
    pooled, resid, cv = (models[c] for c in ("pooled", "residual", "cv"))
    assert pooled.report_.cadence_covariance_blend is None
    assert resid.report_.cadence_covariance_blend == 0.0
    g = cv.report_.cadence_covariance_blend
    assert g in BLEND_GRID
    assert "pooled" in cv.report_.format()
    # The mean and the cadence line are the same; only the covariance moves.
    for m in (resid, cv):
        np.testing.assert_array_equal(m.weight_mean_, pooled.weight_mean_)
        np.testing.assert_array_equal(m.cadence_prior_.slope, pooled.cadence_prior_.slope)
    np.testing.assert_allclose(cv.weight_cov_,
                               (1 - g) * resid.weight_cov_ + g * pooled.weight_cov_)
    # About the line the ankle's prior spread is narrower (the speed explains part of it).
    b = slice(len(CHANNELS["observed"]) * 15, (len(CHANNELS["observed"]) + 1) * 15)
    assert np.trace(resid.weight_cov_[b, b]) < np.trace(pooled.weight_cov_[b, b])
    path = tmp_path / "m.npz"
    cv.save(path)
    back = PeriodicInteractionPrimitive.load(path)
    assert back.config.cadence_covariance == "cv"
    np.testing.assert_array_equal(back.weight_cov_, cv.weight_cov_)


def test_config_validates_the_choice():
    assert PIPConfig.from_dict({"channels": CHANNELS}).cadence_covariance == "pooled"
    cfg = _config("cv")
    assert PIPConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(PIPValueError, match="cadence_covariance: expected one of"):
        _config("blend")
    with pytest.raises(PIPValueError, match="needs cadence_prior = true"):
        PIPConfig.from_dict({"channels": CHANNELS,
                             "model": {"cadence_covariance": "residual"}})
