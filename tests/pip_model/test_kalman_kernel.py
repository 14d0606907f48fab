"""The compiled kernels against independent numpy formulas (closed-form conditioning, etc.)."""

import numpy as np
import pytest
from scipy.special import i0e

from pip_model import kalman_kernel as kk
from pip_model.basis import ALPHA_RAD_PER_PCT, VonMisesBasis
from pip_model.filtering import gaussian_condition, observation_matrix

N_CH, N_B = 5, 7
N_W = N_CH * N_B
ALL = np.ones((2, N_CH), dtype=bool)


def _problem(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(N_W, 3 * N_W))
    cov = a @ a.T / (3 * N_W) + 0.1 * np.eye(N_W)
    mean = rng.normal(size=N_W)
    psi = VonMisesBasis(N_B).values(rng.uniform(0, 100))
    return rng, cov, mean, psi


def _condition_all(cov, mean, psi, obs, y, r, gate_sigma=0.0, capacity=32, rounds=1):
    """Run the kernel ``rounds`` times on the same observation, fold, return (mean, cov)."""
    pb, wt, m, mu = cov.copy(), np.zeros((capacity, N_W)), 0, mean.copy()
    status = 0
    for _ in range(rounds):
        st, m = kk.condition(pb, wt, m, mu, psi, obs, y, r, np.zeros(len(obs)), gate_sigma)
        status |= st
    p_deferred = pb - wt[:m].T @ wt[:m]
    kk_fold(pb, wt, m)
    return mu, pb, p_deferred, status


def kk_fold(pb, wt, m):
    pb -= wt[:m].T @ wt[:m]
    kk.mirror_upper_to_lower(pb)


@pytest.mark.parametrize("obs", [[0, 1, 2], [4], [3, 0]])
def test_condition_equals_closed_form(obs):
    rng, cov, mean, psi = _problem(len(obs))
    obs = np.asarray(obs, dtype=np.int64)
    y, r = rng.normal(size=len(obs)), rng.uniform(0.1, 1.0, size=len(obs))
    mu, _, p_deferred, status = _condition_all(cov, mean, psi, obs, y, r)
    h = observation_matrix(psi, obs, N_CH)
    ref_mean, ref_cov = gaussian_condition(mean, cov, h, y, np.diag(r))
    assert status == 0
    assert np.allclose(mu, ref_mean, atol=1e-10)
    assert np.allclose(p_deferred, ref_cov, atol=1e-10)


def test_repeated_updates_use_the_deferred_factors():
    """A second update must see the first one's downdate (P = P_base - W W^T)."""
    rng, cov, mean, psi = _problem(7)
    obs = np.array([0, 2], dtype=np.int64)
    y, r = rng.normal(size=2), np.array([0.3, 0.5])
    mu, _, p_deferred, _ = _condition_all(cov, mean, psi, obs, y, r, rounds=3)
    h = observation_matrix(psi, obs, N_CH)
    ref_mean, ref_cov = mean, cov
    for _ in range(3):
        ref_mean, ref_cov = gaussian_condition(ref_mean, ref_cov, h, y, np.diag(r))
    assert np.allclose(mu, ref_mean, atol=1e-9)
    assert np.allclose(p_deferred, ref_cov, atol=1e-9)


def test_gate_drops_outliers_and_all_outliers_change_nothing():
    rng, cov, mean, psi = _problem(3)
    obs = np.array([0, 1], dtype=np.int64)
    y = np.array([psi @ mean[:N_B] + 0.1, 1e6])
    r = np.array([0.2, 0.2])
    mu, _, p_deferred, status = _condition_all(cov, mean, psi, obs, y, r, gate_sigma=5.0)
    assert status == kk.GATED
    h = observation_matrix(psi, obs[:1], N_CH)
    ref_mean, ref_cov = gaussian_condition(mean, cov, h, y[:1], np.diag(r[:1]))
    assert np.allclose(mu, ref_mean, atol=1e-10)
    assert np.allclose(p_deferred, ref_cov, atol=1e-10)
    mu, pb, _, status = _condition_all(cov, mean, psi, obs, np.array([1e6, -1e6]), r, 5.0)
    assert status == kk.GATED | kk.NO_UPDATE
    assert np.array_equal(mu, mean) and np.array_equal(pb, cov)


def test_fold_is_exactly_symmetric():
    rng, cov, mean, psi = _problem(11)
    obs = np.arange(N_CH, dtype=np.int64)
    _, pb, _, _ = _condition_all(cov, mean, psi, obs, rng.normal(size=N_CH), np.ones(N_CH))
    assert np.array_equal(pb, pb.T)


def test_predict_matches_dense_formula():
    rng, cov, mean, psi = _problem(5)
    basis = VonMisesBasis(N_B)
    psi2 = basis.values(np.array([12.0, 57.0]))
    wt = 0.05 * rng.normal(size=(4, N_W))
    noise = rng.uniform(0.1, 1.0, size=N_CH)
    out = np.empty((4, N_CH))
    kk.predict(cov, wt, 3, mean, np.ascontiguousarray(psi2), noise, out, 0, ALL)
    out_mean, out_sd = out[0::2].T, out[1::2].T
    p = cov - wt[:3].T @ wt[:3]
    for k in range(2):
        h = observation_matrix(psi2[k], np.arange(N_CH), N_CH)
        assert np.allclose(out_mean[:, k], h @ mean)
        assert np.allclose(out_sd[:, k], np.sqrt(np.diag(h @ p @ h.T) + noise))


def test_fold_in_chunks_equals_the_dense_downdate_and_stays_symmetric():
    rng, cov, _, _ = _problem(13)
    wt = 0.1 * rng.normal(size=(9, N_W))
    m = 7
    expected = cov - wt[:m].T @ wt[:m]
    chunks = kk.balanced_fold_chunks(N_CH, 3)
    assert chunks[0][0] == 0 and chunks[-1][1] == N_CH and len(chunks) <= 3
    assert all(a[1] == b[0] for a, b in zip(chunks[:-1], chunks[1:], strict=True))
    pb = cov.copy()
    for b0, b1 in chunks:
        kk.fold_blocks(pb, wt, m, N_B, b0, b1)
        n1 = b1 * N_B
        # Folded: every entry with both indices below the chunk's end; nothing else.
        assert np.allclose(pb[:n1, :n1], expected[:n1, :n1], atol=1e-12)
        if n1 < N_W:
            assert np.array_equal(pb[n1:, n1:], cov[n1:, n1:])
        assert np.array_equal(pb, pb.T)
    assert np.allclose(pb, expected, atol=1e-12)


def test_predict_during_a_fold_counts_each_factor_once():
    rng, cov, mean, _ = _problem(17)
    psi2 = np.ascontiguousarray(VonMisesBasis(N_B).values(np.array([40.0, 45.0])))
    wt = 0.05 * rng.normal(size=(4, N_W))
    noise = np.ones(N_CH)
    ref, out = np.empty((4, N_CH)), np.empty((4, N_CH))
    kk.predict(cov, wt, 4, mean, psi2, noise, ref, 0, ALL)
    pb = cov.copy()
    kk.fold_blocks(pb, wt, 4, N_B, 0, 2)
    kk.predict(pb, wt, 4, mean, psi2, noise, out, 2, ALL)
    assert np.allclose(out, ref, atol=1e-12)


def test_predict_leaves_unwanted_channels_nan_and_the_others_unchanged():
    rng, cov, mean, _ = _problem(19)
    psi2 = np.ascontiguousarray(VonMisesBasis(N_B).values(np.array([10.0, 90.0])))
    wt = 0.05 * rng.normal(size=(2, N_W))
    ref, out = np.empty((4, N_CH)), np.empty((4, N_CH))
    kk.predict(cov, wt, 2, mean, psi2, np.ones(N_CH), ref, 0, ALL)
    wanted = np.zeros((2, N_CH), dtype=bool)
    wanted[0, [1, 3]] = True
    wanted[1, 4] = True
    kk.predict(cov, wt, 2, mean, psi2, np.ones(N_CH), out, 0, wanted)
    rows = np.repeat(wanted, 2, axis=0)
    assert np.array_equal(out[rows], ref[rows])
    assert np.isnan(out[~rows]).all()


@pytest.mark.parametrize("n_blocks, n_chunks", [(14, 9), (14, 1), (5, 20), (1, 3)])
def test_fold_chunks_cover_the_blocks_with_balanced_cost(n_blocks, n_chunks):
    chunks = kk.balanced_fold_chunks(n_blocks, n_chunks)
    assert [b for c in chunks for b in range(*c)] == list(range(n_blocks))
    assert len(chunks) <= n_chunks
    cost = [sum(j + 1 for j in range(*c)) for c in chunks]
    # No chunk costs more than the larger of the last block column and a fair share + 1 column.
    assert max(cost) <= max(n_blocks, -(-n_blocks * (n_blocks + 1) // 2 // n_chunks) + n_blocks)


def test_basis_and_slope_match_the_basis():
    basis = VonMisesBasis(N_B)
    rng = np.random.default_rng(2)
    mean = rng.normal(size=N_W)
    psi2, slope = np.empty((2, N_B)), np.empty(N_CH)
    kk.basis_and_slope(
        33.0, 99.5, np.ascontiguousarray(basis.centers_pct), float(basis.kappa),
        ALPHA_RAD_PER_PCT, _norm(basis), mean, N_CH, 3.0, psi2, slope,
    )  # fmt: skip
    assert np.allclose(psi2, basis.values(np.array([33.0, 99.5])))
    assert np.allclose(slope, 3.0 * mean.reshape(N_CH, N_B) @ basis.derivative(33.0))


def _norm(basis):
    return 1.0 / (2.0 * np.pi * float(i0e(basis.kappa)))


def test_forget_is_the_ou_step_of_the_full_covariance():
    rng, cov, mean, _ = _problem(9)
    prior_mean, prior_cov = rng.normal(size=N_W), np.eye(N_W)
    wt = 0.1 * rng.normal(size=(6, N_W))
    p_before = cov - wt[:4].T @ wt[:4]
    lam = 0.8
    mu, pb = mean.copy(), cov.copy()
    kk.forget(mu, pb, wt, 4, lam, lam * lam, (1 - lam) * prior_mean, (1 - lam**2) * prior_cov)
    assert np.allclose(mu, lam * mean + (1 - lam) * prior_mean)
    p_after = pb - wt[:4].T @ wt[:4]
    assert np.allclose(p_after, lam**2 * p_before + (1 - lam**2) * prior_cov)


def test_update_sample_equals_its_three_kernels():
    rng, cov, mean, _ = _problem(23)
    basis = VonMisesBasis(N_B)
    centers = np.ascontiguousarray(basis.centers_pct)
    n_obs = 3
    obs = np.arange(n_obs, dtype=np.int64)
    y, noise = rng.normal(size=n_obs), rng.uniform(0.1, 1.0, size=N_CH)
    args = (31.0, 36.0, centers, float(basis.kappa), ALPHA_RAD_PER_PCT, _norm(basis))
    results = []
    for fused in (True, False):
        pb, wt, mu = cov.copy(), np.zeros((8, N_W)), mean.copy()
        psi2, slope, out = np.empty((2, N_B)), np.empty(n_obs), np.empty((4, N_CH))
        if fused:
            st, m = kk.update_sample(*args, mu, 3.0, psi2, slope, pb, wt, 0, obs, y,
                                     noise[:n_obs], 1.5, 5.0, noise, out, ALL)
        else:
            kk.basis_and_slope(*args, mu, n_obs, 3.0, psi2, slope)
            st, m = kk.condition(pb, wt, 0, mu, psi2[0], obs, y, noise[:n_obs] * 1.5,
                                 slope.copy(), 5.0)
            kk.predict(pb, wt, m, mu, psi2, noise, out, 0, ALL)
        results.append((st, m, mu, wt[:m].copy(), out))
    (s1, m1, mu1, w1, o1), (s2, m2, mu2, w2, o2) = results
    assert (s1, m1) == (s2, m2) and m1 == n_obs
    np.testing.assert_allclose(mu1, mu2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w1, w2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-12)
