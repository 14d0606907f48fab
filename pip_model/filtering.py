"""Kalman conditioning of a basis-weight distribution on one multi-channel observation.

The observation model is block structured: channel ``c`` observes ``psi(phase) . w_c``, so the
observation matrix ``H`` (n_obs, n_channels * n_basis) has one non-zero block per row. We never
form ``H``: every product with it is a contraction of a covariance block with ``psi``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from pip_model.errors import PIPValueError


def observation_matrix(psi: np.ndarray, channels: np.ndarray, n_channels: int) -> np.ndarray:
    """Dense ``H`` for reference and tests (the filter itself never builds it).

    Parameters
    ----------
    psi : ndarray, shape (n_basis,)
    channels : ndarray of int, shape (n_obs,)
        Channel index of each observation row.
    n_channels : int

    Returns
    -------
    ndarray, shape (n_obs, n_channels * n_basis)
    """
    n_basis = psi.shape[0]
    h = np.zeros((len(channels), n_channels * n_basis))
    for row, c in enumerate(channels):
        h[row, c * n_basis : (c + 1) * n_basis] = psi
    return h


def kalman_update(
    mean: np.ndarray,
    cov: np.ndarray,
    psi: np.ndarray,
    channels: np.ndarray,
    y: np.ndarray,
    noise_var: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Condition ``N(mean, cov)`` on ``y_r = psi . w_{channels[r]} + e_r``, ``e_r ~ N(0, R_r)``.

    Joseph-form covariance update, written with the block structure of ``H`` so that every
    step is a rank-``n_obs`` correction:

    ``P' = (I - K H) P (I - K H)^T + K R K^T``.

    Parameters
    ----------
    mean : ndarray, shape (n_weights,)
        Weight mean, channel-major (``n_weights = n_channels * n_basis``). Not modified.
    cov : ndarray, shape (n_weights, n_weights)
        Weight covariance. Not modified.
    psi : ndarray, shape (n_basis,)
        Basis values at the observation's phase.
    channels : ndarray of int, shape (n_obs,)
        Channel index of each observed value (each channel at most once).
    y : ndarray, shape (n_obs,)
        Observed values (finite).
    noise_var : ndarray, shape (n_obs,)
        Observation noise variances (> 0).

    Returns
    -------
    mean : ndarray, shape (n_weights,)
    cov : ndarray, shape (n_weights, n_weights)
    nis : float
        Normalised innovation squared ``nu^T S^-1 nu`` (chi-square with n_obs dof if consistent).
    """
    n_w = mean.shape[0]
    n_basis = psi.shape[0]
    if n_w % n_basis:
        raise PIPValueError(f"mean: length {n_w} is not a multiple of n_basis={n_basis}")
    n_channels = n_w // n_basis
    if len(channels) == 0:
        return mean.copy(), cov.copy(), 0.0
    # P H^T: contract each channel block of the columns with psi -> (n_w, n_channels).
    pht_all = (cov.reshape(-1, n_basis) @ psi).reshape(n_w, n_channels)
    pht = pht_all[:, channels]  # (n_w, n_obs)
    # H P H^T: rows of P H^T picked by channel block, contracted with psi -> (n_obs, n_obs).
    hph = psi @ pht.reshape(n_channels, n_basis, -1)[channels]
    s = hph + np.diag(noise_var)
    s = 0.5 * (s + s.T)
    hm = mean.reshape(n_channels, n_basis)[channels] @ psi
    innovation = y - hm
    factor = cho_factor(s, lower=True, check_finite=False)
    # K = P H^T S^-1 (solve, never invert).
    gain = cho_solve(factor, pht.T, check_finite=False).T  # (n_w, n_obs)
    new_mean = mean + gain @ innovation
    nis = float(innovation @ cho_solve(factor, innovation, check_finite=False))
    # Joseph form with A = (I - K H) P = P - K (P H^T)^T and A H^T = P H^T - K H P H^T:
    # P' = A - (A H^T) K^T + K R K^T.
    a = cov - gain @ pht.T
    aht = pht - gain @ hph
    new_cov = a - aht @ gain.T + (gain * noise_var) @ gain.T
    new_cov = 0.5 * (new_cov + new_cov.T)
    return new_mean, new_cov, nis


def dense_kalman_update(
    mean: np.ndarray, cov: np.ndarray, h: np.ndarray, y: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Textbook update (dense ``H``, explicit inverse, dense Joseph form) for benchmarks/tests.

    Parameters
    ----------
    mean : ndarray, shape (n_weights,)
    cov : ndarray, shape (n_weights, n_weights)
    h : ndarray, shape (n_obs, n_weights)
    y : ndarray, shape (n_obs,)
    r : ndarray, shape (n_obs, n_obs)
    """
    s = h @ cov @ h.T + r
    k = cov @ h.T @ np.linalg.inv(s)
    i_kh = np.eye(cov.shape[0]) - k @ h
    return mean + k @ (y - h @ mean), i_kh @ cov @ i_kh.T + k @ r @ k.T


def gaussian_condition(
    mean: np.ndarray, cov: np.ndarray, h: np.ndarray, y: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form Gaussian conditioning (covariance form, solves only).

    Returns the posterior of ``w`` given ``y = H w + e``, ``e ~ N(0, R)``.

    Parameters
    ----------
    mean : ndarray, shape (n_weights,)
    cov : ndarray, shape (n_weights, n_weights)
    h : ndarray, shape (n_obs, n_weights)
    y : ndarray, shape (n_obs,)
    r : ndarray, shape (n_obs, n_obs)
    """
    pht = cov @ h.T
    s = h @ pht + r
    factor = cho_factor(0.5 * (s + s.T), lower=True)
    new_mean = mean + pht @ cho_solve(factor, y - h @ mean)
    new_cov = cov - pht @ cho_solve(factor, pht.T)
    return new_mean, 0.5 * (new_cov + new_cov.T)
