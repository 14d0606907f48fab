import numpy as np
import pytest

from pip_model.baselines import ProMPDTWBaseline
from pip_model.errors import PIPValueError
from pip_model.phase import phase_difference


def test_conditioning_passes_through_precise_via_points(small_model):
    base = ProMPDTWBaseline(small_model)
    phases = np.array([10.0, 40.0, 75.0])
    n_obs = len(small_model.observed_names)
    rng = np.random.default_rng(0)
    prior_mean, _ = small_model.predict_prior(100)
    obs = prior_mean[phases.astype(int), :n_obs] + rng.normal(0, 1.0, (3, n_obs))
    # make the via points almost exact
    base._noise = np.full_like(base._noise, 1e-10)
    mean, cov = base.condition(phases, obs)
    b = small_model.config.n_basis
    psi = small_model.basis_.values(phases)
    for c in range(n_obs):
        assert np.allclose(psi @ mean[c * b : (c + 1) * b], obs[:, c], atol=1e-4)
    assert np.all(np.linalg.eigvalsh(cov) > -1e-9)


def test_information_and_covariance_forms_agree(small_model, small_test_recording):
    x = small_test_recording.select(small_model.observed_names)[:60]
    phases = small_test_recording.phase_pct[:60]
    x = x.copy()
    x[5:9, 1] = np.nan  # missing samples are left out by both forms
    info = ProMPDTWBaseline(small_model, conditioning="information").condition(phases, x)
    cov = ProMPDTWBaseline(small_model, conditioning="covariance").condition(phases, x)
    assert np.allclose(info[0], cov[0], rtol=1e-6, atol=1e-6)
    assert np.allclose(info[1], cov[1], rtol=1e-6, atol=1e-6 * np.abs(cov[1]).max())


def test_dtw_phase_tracks_the_true_phase(small_model, small_test_recording):
    rec = small_test_recording
    base = ProMPDTWBaseline(small_model)
    x = rec.select(small_model.observed_names)
    est = [base.step(x[i], heel_strike=bool(rec.gait_event[i])).phase_pct for i in range(400)]
    d = phase_difference(np.array(est[100:]), rec.phase_pct[100:400])
    assert np.sqrt(np.mean(d**2)) < 5.0


def test_bad_conditioning_name(small_model):
    with pytest.raises(PIPValueError, match="conditioning"):
        ProMPDTWBaseline(small_model, conditioning="magic")
