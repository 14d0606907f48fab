"""The paper's comparison: a ProMP whose phase comes from open-end DTW.

At every sample the observations since the last heel strike are aligned by open-end DTW
(dtaidistance's C core) against the ProMP's mean trajectory of the observed channels; the end of
the best path is the current phase and the path gives the phase of every buffered sample. The
weight prior is then conditioned, in one batch, on all buffered observations at their DTW phases
(classic ProMP conditioning on via points), and every channel is predicted at the current phase.

The ProMP shares the PIP's learned weight distribution and noise, so the comparison isolates the
method (DTW phase + batch conditioning vs lookup phase + recursive filtering). Two exact
conditioning forms are provided: ``"covariance"`` (the textbook form with the stacked ``H`` of
all via points, cost growing with the buffer) and ``"information"`` (the same posterior through
the per-channel Gram blocks, cost independent of the buffer length).
"""

from __future__ import annotations

import numpy as np
from dtaidistance import dtw, dtw_ndim
from scipy.linalg import cho_factor, cho_solve

from pip_model.basis import PHASE_PERIOD_PCT
from pip_model.errors import PIPValueError
from pip_model.online import Status, StepResult
from pip_model.primitive import PeriodicInteractionPrimitive
from pip_model.threads import limit_blas_threads


class ProMPDTWBaseline:
    """ProMP + open-end DTW phase estimation, step by step.

    Parameters
    ----------
    model : PeriodicInteractionPrimitive
        Fitted; its prior, basis and noise are used (not modified).
    n_reference : int
        Points of the mean trajectory used as the DTW reference.
    conditioning : {"information", "covariance"}
        Exact conditioning form (same result; see module docstring).
    event_threshold_fraction : float
        Online heel-strike detector: rising crossing of this fraction of the event channel's
        prior mean range (used when ``step`` is not told about heel strikes).
    max_buffer : int
        At most this many samples since the heel strike are kept (the oldest are dropped).
    """

    def __init__(
        self,
        model: PeriodicInteractionPrimitive,
        n_reference: int = 100,
        conditioning: str = "information",
        event_threshold_fraction: float | None = None,
        max_buffer: int = 400,
    ):
        if conditioning not in ("information", "covariance"):
            raise PIPValueError(
                f"conditioning: expected 'information' or 'covariance', got {conditioning!r}"
            )
        model._check_fitted()
        limit_blas_threads()
        self.model = model
        self.conditioning = conditioning
        self.n_reference = int(n_reference)
        self.max_buffer = int(max_buffer)
        cfg = model.config
        self._b = cfg.n_basis
        self._c = model.n_channels
        self._n_obs = len(cfg.observed)
        self._basis = model.basis_
        prior_mean, prior_sd = model.predict_prior(self.n_reference)
        self._ref = prior_mean[:, : self._n_obs]  # (R, n_obs)
        self._scale = 1.0 / np.maximum(prior_sd[:, : self._n_obs].mean(axis=0), 1e-12)
        self._ref_scaled = self._ref * self._scale
        frac = (
            cfg.cycles.event_threshold_fraction
            if event_threshold_fraction is None
            else event_threshold_fraction
        )
        ev = cfg.cycles.event_channel
        self._event_idx = cfg.observed.index(ev) if ev in cfg.observed else None
        if self._event_idx is not None:
            curve = prior_mean[:, self._event_idx]
            self._event_threshold = curve.min() + frac * (curve.max() - curve.min())
        # The same observation noise as the PIP's (the model's own scale included), so the
        # comparison isolates the method.
        self._noise = (model.noise_var_ * model.config.filter.noise_scale
                       * model.config.channel_noise_factors())
        self.reset()

    def reset(self) -> None:
        """Forget the buffer (start of a recording)."""
        self._buffer: list[np.ndarray] = []
        self._above = None
        self._seen_strike = False

    def _heel_strike(self, x: np.ndarray) -> bool:
        if self._event_idx is None:
            return False
        value = x[self._event_idx]
        if not np.isfinite(value):
            return False
        above = value > self._event_threshold
        strike = bool(above and self._above is False)
        self._above = above
        return strike

    def dtw_phase(self, buffer: np.ndarray) -> tuple[float, np.ndarray]:
        """Open-end DTW of the buffer against the mean trajectory.

        Parameters
        ----------
        buffer : ndarray, shape (n_samples, n_observed)
            Observations since the last heel strike; columns with NaN are left out.

        Returns
        -------
        phase_now_pct : float
        sample_phases_pct : ndarray, shape (n_samples,)
        """
        cols = np.flatnonzero(np.all(np.isfinite(buffer), axis=0))
        if cols.size == 0:
            raise PIPValueError("dtw_phase: no observed channel is finite over the buffer")
        s1 = np.ascontiguousarray(buffer[:, cols] * self._scale[cols])
        s2 = np.ascontiguousarray(self._ref_scaled[:, cols])
        _, paths = dtw_ndim.warping_paths(s1, s2, use_c=True)
        n = s1.shape[0]
        end = int(np.argmin(paths[n, 1:]))
        path = dtw.best_path(paths, row=n, col=end + 1)
        ii = np.fromiter((p[0] for p in path), dtype=int, count=len(path))
        jj = np.fromiter((p[1] for p in path), dtype=float, count=len(path))
        phases = np.bincount(ii, weights=jj, minlength=n) / np.maximum(
            np.bincount(ii, minlength=n), 1
        )
        scale = PHASE_PERIOD_PCT / self.n_reference
        return end * scale, phases * scale

    def condition(
        self, phases_pct: np.ndarray, observations: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of the weights given observations at phases (exact Gaussian conditioning).

        Parameters
        ----------
        phases_pct : ndarray, shape (n_samples,)
        observations : ndarray, shape (n_samples, n_observed); NaN entries are left out.

        Returns
        -------
        mean : ndarray, shape (n_weights,)
        cov : ndarray, shape (n_weights, n_weights)
        """
        mu0, cov0 = self.model.weight_mean_, self.model.weight_cov_
        phi = self._basis.values(phases_pct)  # (N, B)
        b = self._b
        if self.conditioning == "covariance":
            rows, ys, rs = [], [], []
            for c in range(self._n_obs):
                m = np.isfinite(observations[:, c])
                h = np.zeros((int(m.sum()), self._c * b))
                h[:, c * b : (c + 1) * b] = phi[m]
                rows.append(h)
                ys.append(observations[m, c])
                rs.append(np.full(int(m.sum()), self._noise[c]))
            h = np.vstack(rows)
            pht = cov0 @ h.T
            s = h @ pht + np.diag(np.concatenate(rs))
            factor = cho_factor(s, lower=True)
            mean = mu0 + pht @ cho_solve(factor, np.concatenate(ys) - h @ mu0)
            cov = cov0 - pht @ cho_solve(factor, pht.T)
            return mean, 0.5 * (cov + cov.T)
        # Information form through Gram blocks: H^T R^-1 H = F F^T with F block diagonal.
        f_blocks, cols, bvec = [], [], np.zeros(self._c * b)
        for c in range(self._n_obs):
            m = np.isfinite(observations[:, c])
            if not m.any():
                continue
            p = phi[m]
            gram = p.T @ p / self._noise[c]
            jitter = 1e-12 * max(np.trace(gram), 1e-300)
            f_blocks.append(np.linalg.cholesky(gram + jitter * np.eye(b)))
            cols.append(c)
            resid = observations[m, c] - p @ mu0[c * b : (c + 1) * b]
            bvec[c * b : (c + 1) * b] = p.T @ resid / self._noise[c]
        if not cols:
            return mu0.copy(), cov0.copy()
        k = len(cols)
        f = np.zeros((self._c * b, k * b))
        for j, (c, fb) in enumerate(zip(cols, f_blocks, strict=True)):
            f[c * b : (c + 1) * b, j * b : (j + 1) * b] = fb
        cov_f = cov0 @ f  # (n_w, k b)
        inner = np.eye(k * b) + f.T @ cov_f
        factor = cho_factor(0.5 * (inner + inner.T), lower=True)
        cov = cov0 - cov_f @ cho_solve(factor, cov_f.T)
        cov = 0.5 * (cov + cov.T)
        mean = mu0 + cov @ bvec
        return mean, cov

    def step(self, sample: np.ndarray, heel_strike: bool | None = None) -> StepResult:
        """Process one sample of the observed channels (NaN = missing).

        Parameters
        ----------
        sample : array_like, shape (n_observed,)
        heel_strike : bool, optional
            True on the sample of a heel strike; None uses the internal detector.
        """
        x = np.array(sample, dtype=float)
        if x.shape != (self._n_obs,):
            raise PIPValueError(f"sample: expected shape ({self._n_obs},), got {x.shape}")
        x[~np.isfinite(x)] = np.nan
        strike = self._heel_strike(x) if heel_strike is None else bool(heel_strike)
        if strike:
            self._buffer = []
            self._seen_strike = True
        self._buffer.append(x)
        if len(self._buffer) > self.max_buffer:
            del self._buffer[0]
        buf = np.array(self._buffer)
        status = 0 if np.all(np.isfinite(x)) else int(Status.MISSING_INPUT)
        try:
            phase, phases = self.dtw_phase(buf)
        except PIPValueError:
            phase, phases = 0.0, None
            status |= int(Status.NO_UPDATE | Status.PHASE_EXTRAPOLATED)
        if phases is None:
            mean, cov = self.model.weight_mean_, self.model.weight_cov_
        else:
            mean, cov = self.condition(phases, buf)
        psi = self._basis.values(phase)
        b = self._b
        means = mean.reshape(self._c, b) @ psi
        blocks = cov.reshape(self._c, b, self._c, b)[np.arange(self._c), :, np.arange(self._c), :]
        var = np.einsum("b,cbd,d->c", psi, blocks, psi) + self._noise
        sd = np.sqrt(np.maximum(var, 0.0))
        return StepResult(
            phase_pct=phase,
            phase_rate_pct_per_s=float("nan"),
            mean=means,
            sd=sd,
            lookahead_mean=means,
            lookahead_sd=sd,
            status=status,
        )
