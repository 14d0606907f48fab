import numpy as np
import pytest

from pip_model.basis import VonMisesBasis
from pip_model.filtering import (
    dense_kalman_update,
    gaussian_condition,
    kalman_update,
    observation_matrix,
)
from pip_model.weights import fit_weights, shrunk_covariance


def _problem(seed=0, n_channels=5, n_basis=8):
    rng = np.random.default_rng(seed)
    n_w = n_channels * n_basis
    a = rng.normal(size=(n_w, n_w))
    cov = a @ a.T / n_w + 0.1 * np.eye(n_w)
    mean = rng.normal(size=n_w)
    psi = VonMisesBasis(n_basis).values(33.0)
    return rng, mean, cov, psi, n_channels


def test_kalman_update_equals_closed_form_conditioning():
    rng, mean, cov, psi, c = _problem()
    obs = np.array([0, 2, 3])
    y = rng.normal(size=3)
    r = np.array([0.1, 0.5, 0.02])
    m1, p1, nis = kalman_update(mean, cov, psi, obs, y, r)
    h = observation_matrix(psi, obs, c)
    m2, p2 = gaussian_condition(mean, cov, h, y, np.diag(r))
    m3, p3 = dense_kalman_update(mean, cov, h, y, np.diag(r))
    assert np.allclose(m1, m2, atol=1e-12) and np.allclose(p1, p2, atol=1e-12)
    assert np.allclose(m1, m3, atol=1e-10) and np.allclose(p1, p3, atol=1e-10)
    assert nis >= 0


def test_zero_rows_of_h_and_huge_noise_give_the_same_unobserved_answer():
    rng, mean, cov, psi, c = _problem(1)
    y_all = rng.normal(size=c)
    r = np.full(c, 0.05)
    # channel 4 unobserved: leave its row out (zero row of H) ...
    m_drop, p_drop, _ = kalman_update(mean, cov, psi, np.arange(4), y_all[:4], r[:4])
    # ... or observe it with a huge noise
    r_big = r.copy()
    r_big[4] = 1e14
    m_big, p_big, _ = kalman_update(mean, cov, psi, np.arange(5), y_all, r_big)
    assert np.allclose(m_drop, m_big, atol=1e-8)
    assert np.allclose(p_drop, p_big, atol=1e-8)


def test_no_observation_leaves_state_unchanged_and_inputs_are_not_mutated():
    _, mean, cov, psi, _ = _problem(2)
    mean0, cov0 = mean.copy(), cov.copy()
    m, p, nis = kalman_update(mean, cov, psi, np.zeros(0, dtype=int), np.zeros(0), np.zeros(0))
    assert np.array_equal(m, mean0) and np.array_equal(p, cov0) and nis == 0.0
    kalman_update(mean, cov, psi, np.array([1]), np.array([3.0]), np.array([0.1]))
    assert np.array_equal(mean, mean0) and np.array_equal(cov, cov0)


def test_fit_recovers_a_known_weight_vector():
    basis = VonMisesBasis(10)
    rng = np.random.default_rng(3)
    w_true = rng.normal(size=(2, 10))
    phase = np.sort(rng.uniform(0, 100, 400))
    y = basis.values(phase) @ w_true.T
    w, res = fit_weights(basis, phase, y, ridge=1e-12)
    assert np.allclose(w, w_true, atol=1e-6)
    assert np.all(res < 1e-12)


def test_fit_skips_missing_samples():
    basis = VonMisesBasis(8)
    rng = np.random.default_rng(4)
    w_true = rng.normal(size=(1, 8))
    phase = np.linspace(0, 100, 300, endpoint=False)
    y = basis.values(phase) @ w_true.T
    y[::7, 0] = np.nan
    w, _ = fit_weights(basis, phase, y, ridge=1e-12)
    assert np.allclose(w, w_true, atol=1e-6)


def test_shrunk_covariance_is_positive_definite_with_more_dims_than_samples():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(10, 60))
    mean, cov, lam = shrunk_covariance(x)
    assert 0 < lam <= 1
    assert np.allclose(cov, cov.T)
    np.linalg.cholesky(cov)  # raises if not PD
    assert np.allclose(np.diag(cov), x.var(axis=0, ddof=1), rtol=1e-6)


@pytest.mark.parametrize("n", [1])
def test_shrunk_covariance_needs_two_samples(n):
    from pip_model.errors import PIPValueError

    with pytest.raises(PIPValueError, match="at least 2"):
        shrunk_covariance(np.zeros((n, 3)))


def test_cross_block_shrinkage_scales_only_the_cross_covariance_and_stays_pd():
    from pip_model.errors import PIPValueError
    from pip_model.weights import shrink_cross_block

    _, _, cov, _, _ = _problem(seed=3, n_channels=4, n_basis=6)
    block = slice(6, 12)
    out = shrink_cross_block(cov, block, 0.3)
    inside = np.zeros(cov.shape[0], dtype=bool)
    inside[block] = True
    cross = np.logical_xor.outer(inside, inside)
    np.testing.assert_allclose(out[cross], 0.7 * cov[cross], rtol=1e-15)
    np.testing.assert_array_equal(out[~cross], cov[~cross])
    assert np.array_equal(out, out.T)
    np.linalg.cholesky(out)
    # at full intensity the block is independent of the rest
    assert not shrink_cross_block(cov, block, 1.0)[cross].any()
    with pytest.raises(PIPValueError, match="intensity"):
        shrink_cross_block(cov, block, 1.5)


def test_control_cross_shrinkage_shrinks_the_command_block_of_a_fitted_model(small_config):
    from dataclasses import replace

    from pip_model.primitive import PeriodicInteractionPrimitive
    from pip_model.synthetic import synthetic_recording

    recs = [synthetic_recording(s, n_observed_extra=2, n_latent=2) for s in range(3)]
    plain = PeriodicInteractionPrimitive(small_config).fit(recs)
    shrunk = PeriodicInteractionPrimitive(
        replace(small_config, control_cross_shrinkage=0.4)
    ).fit(recs)
    b = small_config.n_basis
    j = small_config.channel_names.index(small_config.control[0])
    blk = slice(j * b, (j + 1) * b)
    rest = np.r_[0 : j * b, (j + 1) * b : plain.weight_cov_.shape[0]]
    np.testing.assert_allclose(shrunk.weight_cov_[blk][:, rest],
                               0.6 * plain.weight_cov_[blk][:, rest], rtol=1e-12)
    np.testing.assert_array_equal(shrunk.weight_cov_[blk, blk], plain.weight_cov_[blk, blk])
    np.testing.assert_array_equal(shrunk.weight_cov_[np.ix_(rest, rest)],
                                  plain.weight_cov_[np.ix_(rest, rest)])


def test_latent_cross_shrinkage_shrinks_the_other_latent_channels_not_the_command(
        small_config, small_test_recording):
    """Each non-control latent channel's cross-covariance is shrunk by its intensity; the
    command's prediction from the sensors is unchanged, the shrunk channel's SD grows."""
    from dataclasses import replace

    from pip_model.config import PIPConfig
    from pip_model.errors import PIPValueError
    from pip_model.primitive import PeriodicInteractionPrimitive
    from pip_model.synthetic import synthetic_recording

    recs = [synthetic_recording(s, n_observed_extra=2, n_latent=2) for s in range(3)]
    plain = PeriodicInteractionPrimitive(small_config).fit(recs)
    cfg = replace(small_config, latent_cross_shrinkage=0.5)
    shrunk = PeriodicInteractionPrimitive(cfg).fit(recs)
    (other,) = [c for c in small_config.latent if c not in small_config.control]
    assert plain.report_.latent_cross_shrinkage == {}
    assert shrunk.report_.latent_cross_shrinkage == {other: 0.5}
    assert f"latent cross-covariance shrinkage: {other} 0.500" in shrunk.report_.format()
    b = small_config.n_basis
    j = small_config.channel_names.index(other)
    blk = slice(j * b, (j + 1) * b)
    rest = np.r_[0 : j * b, (j + 1) * b : plain.weight_cov_.shape[0]]
    np.testing.assert_allclose(shrunk.weight_cov_[blk][:, rest],
                               0.5 * plain.weight_cov_[blk][:, rest], rtol=1e-12)
    np.testing.assert_array_equal(shrunk.weight_cov_[np.ix_(rest, rest)],
                                  plain.weight_cov_[np.ix_(rest, rest)])

    x = small_test_recording.select(list(small_config.observed))
    runs = []
    for model in (plain, shrunk):
        est = model.start_estimator(sample_period_s=0.01)
        runs.append(np.array([np.r_[r.mean, r.sd] for r in map(est.step, x)]))
    n = len(small_config.channel_names)
    k = small_config.channel_names.index(small_config.control[0])
    np.testing.assert_allclose(runs[1][:, [k, n + k]], runs[0][:, [k, n + k]], atol=1e-9)
    assert np.mean(runs[1][100:, n + j]) > 1.05 * np.mean(runs[0][100:, n + j])

    # "cv" picks an intensity per channel, in [0, 1], over the persons given.
    cv = PeriodicInteractionPrimitive(replace(small_config, latent_cross_shrinkage="cv"))
    cv.fit(recs, groups=["a", "b", "c"])
    assert 0.0 <= cv.report_.latent_cross_shrinkage[other] <= 1.0
    assert PIPConfig.from_dict(cfg.to_dict()).latent_cross_shrinkage == 0.5
    for bad in (-0.1, 1.5, "sometimes", True):
        with pytest.raises(PIPValueError, match="latent_cross_shrinkage: expected"):
            replace(small_config, latent_cross_shrinkage=bad)


def test_cluster_intensity_counts_clusters_not_samples():
    from pip_model.errors import PIPValueError
    from pip_model.weights import cluster_cross_intensity

    rng = np.random.default_rng(11)
    people = rng.normal(size=(8, 12))  # 8 people, independent dimensions
    block = slice(0, 3)
    # Each person walks 50 near-identical cycles: as many samples, no more information.
    x = np.repeat(people, 50, axis=0) + 0.01 * rng.normal(size=(400, 12))
    by_person = cluster_cross_intensity(x, np.repeat(np.arange(8), 50), block)
    as_if_iid = cluster_cross_intensity(x, np.arange(400), block)
    assert as_if_iid < 0.1 < by_person
    assert cluster_cross_intensity(x, np.zeros(400), block) == 1.0
    with pytest.raises(PIPValueError, match="clusters"):
        cluster_cross_intensity(x, np.arange(10), block)


def _people_with_cross_relation(shared: bool, seed: int = 5):
    """20 people x 30 cycles; block dims 0:2 follow observed dims 2:6 by a linear map that is
    the same for everyone (``shared``) or drawn per person (a relation that does not carry
    over to a new person)."""
    rng = np.random.default_rng(seed)
    common = rng.normal(size=(2, 4))
    rows, labels = [], []
    for p in range(20):
        gain = common if shared else rng.normal(size=(2, 4))
        obs = rng.normal(size=4) + 0.3 * rng.normal(size=(30, 4))
        blk = obs @ gain.T + 0.3 * rng.normal(size=(30, 2))
        rows.append(np.hstack([blk, obs]))
        labels += [f"person {p}"] * 30
    return np.vstack(rows), labels


def test_cv_intensity_keeps_a_relation_that_generalises_and_drops_one_that_does_not():
    from pip_model.errors import PIPValueError
    from pip_model.weights import cv_cross_intensity

    block, observed = slice(0, 2), slice(2, 6)
    noise, metric = 1e-3 * np.eye(4), np.eye(2)
    x, labels = _people_with_cross_relation(shared=True)
    assert cv_cross_intensity(x, labels, block, observed, noise, metric) < 0.1
    x, labels = _people_with_cross_relation(shared=False)
    assert cv_cross_intensity(x, labels, block, observed, noise, metric) > 0.7
    # the folds do not depend on the samples' order
    order = np.random.default_rng(0).permutation(len(labels))
    a = cv_cross_intensity(x, labels, block, observed, noise, metric, max_folds=7)
    b = cv_cross_intensity(x[order], [labels[i] for i in order], block, observed, noise,
                           metric, max_folds=7)
    assert a == pytest.approx(b, rel=1e-9)
    assert cv_cross_intensity(x, ["one"] * len(labels), block, observed, noise, metric) == 1.0
    with pytest.raises(PIPValueError, match="clusters"):
        cv_cross_intensity(x, labels[:5], block, observed, noise, metric)
    with pytest.raises(PIPValueError, match="max_folds"):
        cv_cross_intensity(x, labels, block, observed, noise, metric, max_folds=1)


def test_cv_cross_shrinkage_of_a_fitted_model_is_reported_and_applied(small_config):
    from dataclasses import replace

    from pip_model.config import PIPConfig
    from pip_model.errors import PIPValueError
    from pip_model.primitive import PeriodicInteractionPrimitive
    from pip_model.synthetic import synthetic_recording

    recs = [synthetic_recording(s, n_observed_extra=2, n_latent=2) for s in range(4)]
    plain = PeriodicInteractionPrimitive(small_config).fit(recs)
    cv = PeriodicInteractionPrimitive(replace(small_config, control_cross_shrinkage="cv")).fit(
        recs, groups=["a", "a", "b", "b"]
    )
    name = small_config.control[0]
    lam = cv.report_.control_cross_shrinkage[name]
    assert 0.0 <= lam <= 1.0
    b = small_config.n_basis
    j = small_config.channel_names.index(name)
    blk = slice(j * b, (j + 1) * b)
    rest = np.r_[0 : j * b, (j + 1) * b : plain.weight_cov_.shape[0]]
    np.testing.assert_allclose(cv.weight_cov_[blk][:, rest],
                               (1 - lam) * plain.weight_cov_[blk][:, rest], rtol=1e-9)
    assert PIPConfig.from_dict(cv.config.to_dict()) == cv.config
    with pytest.raises(PIPValueError, match="control_cross_shrinkage"):
        replace(small_config, control_cross_shrinkage="loo")


def test_cv_intensities_of_several_blocks_share_one_pass_over_the_folds():
    from pip_model.weights import cv_cross_intensities, cv_cross_intensity

    x, labels = _people_with_cross_relation(shared=False)
    x = np.hstack([x, x[:, :2] + 0.1 * np.random.default_rng(1).normal(size=(x.shape[0], 2))])
    blocks, observed = [slice(0, 2), slice(6, 8)], slice(2, 6)
    noise, metric = 1e-3 * np.eye(4), np.eye(2)
    both = cv_cross_intensities(x, labels, blocks, observed, noise, metric)
    one_by_one = [cv_cross_intensity(x, labels, b, observed, noise, metric) for b in blocks]
    np.testing.assert_allclose(both, one_by_one, rtol=1e-12)


def test_one_standard_error_rule_shrinks_more_the_fewer_the_people():
    """The paired 1-SE rule takes the most shrinkage whose excess held-out error over the
    cross-validated minimum is within one standard error (over the folds) of that excess:
    never less than the minimum, and a larger share of the way to full shrinkage with few
    people, whose folds disagree more."""
    from pip_model.weights import cv_cross_intensity

    block, observed = slice(0, 2), slice(2, 6)
    noise, metric = 1e-3 * np.eye(4), np.eye(2)
    rng = np.random.default_rng(8)
    common = rng.normal(size=(2, 4))
    rows, labels = [], []
    for p in range(20):  # a relation partly shared, partly each person's own
        gain = common + rng.normal(size=(2, 4))
        obs = rng.normal(size=4) + 0.3 * rng.normal(size=(30, 4))
        rows.append(np.hstack([obs @ gain.T + 0.3 * rng.normal(size=(30, 2)), obs]))
        labels += [f"person {p}"] * 30
    x = np.vstack(rows)
    few = np.isin(labels, [f"person {p}" for p in range(4)])
    gaps = []
    for rows in (np.ones(len(labels), bool), few):
        lab = [lbl for lbl, keep in zip(labels, rows, strict=True) if keep]
        plain = cv_cross_intensity(x[rows], lab, block, observed, noise, metric)
        one_se = cv_cross_intensity(x[rows], lab, block, observed, noise, metric, one_se=True)
        assert 0.0 < plain <= one_se <= 1.0
        gaps.append((one_se - plain) / (1.0 - plain))  # share of the way to full shrinkage
    assert gaps[1] > 2 * gaps[0] > 0, gaps
    # a relation everyone shares is kept by both
    x, labels = _people_with_cross_relation(shared=True)
    assert cv_cross_intensity(x, labels, block, observed, noise, metric, one_se=True) < 0.2
