"""The online estimator: phase from the lookup, Kalman conditioning of the weights, predictions.

Per sample: (1) the phase advances at its rate; on update samples (the training sample
period) the tracker corrects it toward the lookup of (angle, angular velocity), trusting
ambiguous cells less, and implausible phase sensors are held out; a heel strike of the event
channel re-anchors phase and cadence; (2) the weight posterior relaxes toward the prior
(forgetting) at a fixed interval; (3) on update samples the finite, plausible observed
channels condition the weights (block-structured: no dense ``H``, no inverse; a symmetric
square-root downdate, deferred and folded every few updates, or the Joseph form on request);
(4) every channel is predicted at the current phase and at the lookahead phase with its SD.

Steps (1) and the bookkeeping are Python; the arithmetic of (2)-(4) runs in the compiled
kernels of :mod:`pip_model.kalman_kernel`. When updates are sparser than samples, each
update's downdate is folded in block-column chunks of similar cost over the samples before the
next update, so no step pays for a whole fold and every update starts from a folded ``P``;
when every sample is an update, several updates' downdates are folded at once by one in-place
BLAS ``syrk``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.linalg.blas import dsyrk
from scipy.linalg.lapack import dpotrf

from pip_model import delayed_inputs, frozen_inputs, kalman_kernel
from pip_model.basis import ALPHA_RAD_PER_PCT, PHASE_PERIOD_PCT, VonMisesBasis
from pip_model.cadence_guard import CadenceGuard
from pip_model.cadence_prior import log_stride_duration
from pip_model.errors import PIPValueError
from pip_model.phase import PhaseTrackerConfig, cell_trust
from pip_model.phase_fallback import PhaseFallback
from pip_model.threads import limit_blas_threads
from pip_model.unknown_cadence import condition_on_cadence

if TYPE_CHECKING:  # pragma: no cover
    from pip_model.primitive import PeriodicInteractionPrimitive


PHASE_REJECT_STRIDES = 1.5
"""Phase sensors disagreeing longer than this (in mean strides) without a confirming heel
strike mean the running phase is wrong: it restarts from the lookup."""

PHASE_SENSOR_RECOVERY_S = 0.25
"""Rejected phase sensors must look plausible this long before they are used again."""

PHASE_GATE_UNCERTAINTY_PCT = 3.0
"""Phase uncertainty assumed when gating the phase sensors (the tracker's typical error)."""

HEEL_STRIKE_MAX_INNOVATION_PCT = 30.0
"""A heel strike this far (phase %) from the running phase is ignored while the phase sensors
are trusted."""

HEEL_STRIKE_DEBOUNCE_S = 0.03
"""The event channel must stay above its threshold this long (and at least three samples) to
count as a heel strike: one or two spiking samples are not one (two consecutive spikes happen
every few seconds at a 4 % spike rate and 100 Hz). The anchor allows for the delay."""

STRIDE_PLAUSIBLE_FRACTION = 0.3
"""A stride between two heel strikes updates the cadence only within this fraction of the
current stride time: a missed or a false strike must not corrupt the phase rate."""

PRIOR_GRID_POINTS = 200
"""Phases (every 0.5 %) at which the prior's curves locate heel strike and unload, and against
which a cold start matches its first sample."""

UNLOAD_RATE_MARGIN = (0.5, 1.25)
"""A cadence from the heel unload is used only within these factors of the training range (a
heel dropout after the strike gives a too fast one; slower than trained is the tracker's own
bound)."""

TOE_OFF_FRACTION = 0.5
"""Toe-off is where the toe pressure falls through this fraction of its rise (the steepest part
of the fall, the least moved by noise)."""

HEEL_STRIKE_CONFIRM_PCT = 8.0
"""A heel strike within this phase distance of the running phase confirms it (see gating)."""

CADENCE_STEP = 0.002
"""Smallest change of the log stride duration (0.2 % of the stride) that moves the mean along
the cadence prior; smaller ones add up until they pass it (the phase rate moves a little on
every lookup)."""
UNKNOWN_CADENCE_STRIDES = 2.0
"""Without a measured stride for this many of the slowest trained strides after a (re)start,
the prior's mean cadence is taken as measured (:meth:`OnlineEstimator._condition_on_cadence`):
no insole, or its heel sensor out. On the IMUs alone the prior that knows the cadence tracks
better than the one that covers its spread (README "Choices made by measurement")."""

DEFERRED_COLUMNS = 48
"""Columns of the deferred low-rank downdate buffer (6 updates of 8 observed channels); when
every sample is an update, the buffer is folded when the next update would not fit."""


class Status(enum.IntFlag):
    """Bits of the estimator's status word."""

    OK = 0
    PHASE_EXTRAPOLATED = 1
    """The phase sensors were missing or implausible: phase advanced at the last rate."""
    PHASE_FAR = 2
    """The lookup point is far from every training sample (observation noise inflated)."""
    MISSING_INPUT = 4
    """At least one observed value was missing (NaN/Inf) this sample, or held out as missing by
    the estimator itself (frozen, late, or the phase sensors held out by the gate)."""
    NO_UPDATE = 8
    """No observation was usable: the posterior was not updated."""
    GATED = 16
    """At least one observation was rejected by innovation gating."""
    ACQUIRING = 32
    """Within 1.5 strides of a (re)start, and no heel strike has anchored the phase or no
    stride has been measured yet: phase and cadence may still be far off (a host may hold
    back assistance)."""
    FROZEN_INPUT = 64
    """At least one observed value has not changed for longer than ``frozen_input_s`` and was
    treated as missing (a stuck sensor or bus frame; see :mod:`pip_model.frozen_inputs`)."""
    DELAYED_INPUT = 128
    """At least one observed channel has started to lag the others by ``delayed_input_s`` or
    more and was treated as missing (a late sensor or link; see
    :mod:`pip_model.delayed_inputs`)."""
    PHASE_FALLBACK = 256
    """The phase sensors were missing, frozen or late, and the ``[channels] phase_fallback``
    pair's lookup (the thigh IMU in ``configs/pip.toml``) tracked the phase instead."""
    CADENCE_RESET = 512
    """Two strides between the phase velocity's mid-swing peaks put the cadence far from the
    tracker's, which was set to theirs (a rate locked far off; see
    :mod:`pip_model.cadence_guard`)."""


class StepResult(NamedTuple):
    """One estimator step (immutable; a named tuple because it is made on every sample).

    Attributes
    ----------
    phase_pct : float
    phase_rate_pct_per_s : float
    mean, sd : ndarray, shape (n_channels,)
        Prediction of every channel at the current phase (SD includes observation noise).
    lookahead_mean, lookahead_sd : ndarray, shape (n_channels,)
        The same at ``phase + rate * lookahead_s``.
    status : int
        :class:`Status` bits.
    """

    phase_pct: float
    phase_rate_pct_per_s: float
    mean: np.ndarray
    sd: np.ndarray
    lookahead_mean: np.ndarray
    lookahead_sd: np.ndarray
    status: int


def trajectory_bands(
    basis: VonMisesBasis,
    weight_mean: np.ndarray,
    weight_cov: np.ndarray,
    noise_var: np.ndarray,
    n_points: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and SD of every channel over the whole cycle from a weight distribution.

    Parameters
    ----------
    weight_mean : ndarray, shape (n_channels * n_basis,)
    weight_cov : ndarray, shape (n_channels * n_basis, n_channels * n_basis)
    noise_var : ndarray, shape (n_channels,)
    n_points : int

    Returns
    -------
    mean, sd : ndarray, shape (n_points, n_channels)
    """
    b = basis.n_basis
    c = weight_mean.shape[0] // b
    phi = basis.values(np.linspace(0.0, PHASE_PERIOD_PCT, n_points, endpoint=False))  # (P, B)
    mean = phi @ weight_mean.reshape(c, b).T
    blocks = weight_cov.reshape(c, b, c, b)[np.arange(c), :, np.arange(c), :]  # (C, B, B)
    var = np.einsum("pb,cbd,pd->pc", phi, blocks, phi) + noise_var
    return mean, np.sqrt(np.maximum(var, 0.0))


def _channel_indices(model: PeriodicInteractionPrimitive, names: Sequence[str]) -> list[int]:
    """Indices of channel names in the model, with a clear error for an unknown one."""
    known = list(model.channel_names)
    if isinstance(names, str):
        raise PIPValueError(f"channels: expected a sequence of names, got the string {names!r}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise PIPValueError(f"channels: unknown {unknown}; the model has {known}")
    return [known.index(n) for n in names]


class OnlineEstimator:
    """Sample-by-sample phase estimation and Kalman conditioning of a fitted PIP.

    Parameters
    ----------
    model : PeriodicInteractionPrimitive
        A fitted model (not modified).
    sample_period_s : float
        Time between calls to :meth:`step`.
    lookahead_s : float
        Prediction horizon for ``lookahead_mean`` / ``lookahead_sd`` (>= 0).
    noise_scale : float
        Multiplies the model's observation noise (> 0), on top of the model's own
        ``[filter] noise_scale``.
    tracker : PhaseTrackerConfig, optional
        Defaults to the model's configuration. ``phase_gain=1`` gives the paper's raw lookup.
    forgetting_tau_s, distance_inflation, gate_sigma, acquisition_noise_scale : float, optional
        Override the model's filter configuration.
    update_period_s : float, optional
        Time between Kalman updates (and phase-lookup corrections); between them the phase
        advances at its rate and predictions are refreshed. Default: the training data's
        sample period, rounded to a whole number of samples.
    joseph : bool
        Use the Joseph-form covariance update instead of the (default, faster) symmetric
        square-root downdate ``P - W W^T``; both are exactly symmetric and agree to round-off
        (tested), and both stay positive definite over a million steps (soak test).
    frozen_input_s : float, optional
        Override the model's ``[filter] frozen_input_s`` (0 = off). The check needs the
        training range of the observed channels, which model files written before it lack:
        for those it is off.
    delayed_input_s : float, optional
        Override the model's ``[filter] delayed_input_s`` (0 = off), in [0, 0.15] s.
    predict_channels, lookahead_channels : sequence of str, optional
        Channel names to predict at the current and at the lookahead phase (default: all).
        The others are NaN in :class:`StepResult`; a host that reads a few channels (the
        controller FMU: the latent ones now, the command channel ahead) saves the rest.
    use_phase_fallback : bool
        Use the model's ``[channels] phase_fallback`` lookup while the phase sensors are out
        (default; models without one have nothing to use). False runs the tracker as if the
        model had none.
    use_cadence_guard : bool
        Check the tracker's cadence against the stride time between the mid-swing peaks of
        the phase pair's angular velocity, and reset it when it is far off (default; see
        :mod:`pip_model.cadence_guard`). False runs the tracker without it.
    use_cadence_prior : bool
        Let the prior mean follow the tracked cadence when the model has a cadence prior
        (default; :mod:`pip_model.cadence_prior`). False conditions the pooled prior, as a
        model without one does.
    use_unknown_cadence : bool
        Until heel strikes have measured a stride, start from the model's prior with the
        cadence unknown (``unknown_cadence_``, when it has one) and condition on the measured
        cadence then (default; :mod:`pip_model.unknown_cadence`). False starts from the
        covariance for a known cadence, at the prior's mean cadence.
    use_late_heel_strikes : bool
        While the delayed-input check has the heel sensor flagged late, keep anchoring the
        phase on its strikes, each taken as early as the check measures the sensor late
        (:meth:`pip_model.delayed_inputs.DelayCheck.delay_s`; default). False drops them with
        the rest of its samples: the phase then runs on the lookup alone.
    """

    _MIN_DEBOUNCE = 3
    """Samples the event channel must stay high, at any rate (see HEEL_STRIKE_DEBOUNCE_S)."""

    def __init__(
        self,
        model: PeriodicInteractionPrimitive,
        sample_period_s: float = 0.01,
        lookahead_s: float = 0.0,
        noise_scale: float = 1.0,
        tracker: PhaseTrackerConfig | None = None,
        forgetting_tau_s: float | None = None,
        distance_inflation: float | None = None,
        gate_sigma: float | None = None,
        acquisition_noise_scale: float | None = None,
        phase_time_constant_s: float | None = None,
        joseph: bool = False,
        update_period_s: float | None = None,
        frozen_input_s: float | None = None,
        delayed_input_s: float | None = None,
        predict_channels: Sequence[str] | None = None,
        lookahead_channels: Sequence[str] | None = None,
        use_phase_fallback: bool = True,
        use_cadence_guard: bool = True,
        use_cadence_prior: bool = True,
        use_unknown_cadence: bool = True,
        use_late_heel_strikes: bool = True,
    ):
        for name, value, ok in (
            ("sample_period_s", sample_period_s, sample_period_s > 0),
            ("lookahead_s", lookahead_s, lookahead_s >= 0),
            ("noise_scale", noise_scale, noise_scale > 0),
        ):
            if not (np.isfinite(value) and ok):
                raise PIPValueError(f"{name}: expected a finite value in range, got {value!r}")
        limit_blas_threads()
        kalman_kernel.warm_up()
        frozen_inputs.warm_up()
        delayed_inputs.warm_up()
        self.joseph = bool(joseph)
        cfg = model.config
        fcfg = cfg.filter
        self.model = model
        self.sample_period_s = float(sample_period_s)
        self.lookahead_s = float(lookahead_s)
        self.noise_scale = float(noise_scale)
        self.tracker = tracker or cfg.tracker
        self.forgetting_tau_s = (
            fcfg.forgetting_tau_s if forgetting_tau_s is None else forgetting_tau_s
        )
        self.distance_inflation = (
            fcfg.distance_inflation if distance_inflation is None else distance_inflation
        )
        self.gate_sigma = float(fcfg.gate_sigma if gate_sigma is None else gate_sigma)
        self._basis = model.basis_
        self._b = cfg.n_basis
        self._c = model.n_channels
        self._n_obs = len(cfg.observed)
        self._n_w = self._c * self._b
        self._ia = cfg.observed.index(cfg.phase[0])
        self._iv = cfg.observed.index(cfg.phase[1])
        self._lookup = model.lookup_
        # The fallback pair's lookup, for update samples without the phase sensors.
        table = getattr(model, "fallback_lookup_", None) if use_phase_fallback else None
        self._fallback = None
        if table is not None:
            self._fallback = PhaseFallback(table, self.tracker.max_distance,
                                           self.tracker.spread_scale_pct)
            self._ja = cfg.observed.index(cfg.phase_fallback[0])
            self._jv = cfg.observed.index(cfg.phase_fallback[1])
        self._prior_mean = model.weight_mean_.copy()
        self._prior_cov = model.weight_cov_.copy()
        # The prior mean that follows the cadence, when the model has one: it moves with the
        # tracked rate (the covariance stays the model's).
        self._cadence = getattr(model, "cadence_prior_", None) if use_cadence_prior else None
        self._cadence_x = 0.0  # log stride duration the mean was last moved to
        # Until a stride is measured the cadence is unknown: the prior covers its spread too,
        # and the first measured stride is an observation of the weights (u | w ~ N(k^T (w -
        # m0), r); pip_model.unknown_cadence).
        self._unknown = None
        if self._cadence is not None and use_unknown_cadence:
            self._unknown = getattr(model, "unknown_cadence_", None)
        if self._unknown is not None:
            self._cadence_obs_k, self._cadence_obs_r = self._unknown.observation()
        self._noise_var = (model.noise_var_ * (fcfg.noise_scale * self.noise_scale)
                           * cfg.channel_noise_factors())
        self._obs_noise = self._noise_var[: self._n_obs].copy()
        self._acq_noise = float(
            fcfg.acquisition_noise_scale if acquisition_noise_scale is None
            else acquisition_noise_scale
        )
        if not (math.isfinite(self._acq_noise) and self._acq_noise >= 1):
            raise PIPValueError(
                f"acquisition_noise_scale: expected a finite value >= 1, got {self._acq_noise!r}"
            )
        self._rate_lo, self._rate_hi = (
            0.5 * model.phase_rate_range_pct_per_s_[0],
            2.0 * model.phase_rate_range_pct_per_s_[1],
        )
        self._cadence_guard = None
        if use_cadence_guard:
            peak = float(np.max(model.predict_mean_trajectory(cfg.phase[1], PRIOR_GRID_POINTS)))
            if peak > 0.0:  # a velocity channel with a positive (mid-swing) peak
                self._cadence_guard = CadenceGuard(peak, self.sample_period_s,
                                                   (self._rate_lo, self._rate_hi))
        # Heel-strike events from the cycles' event channel, when it is an observed channel: a
        # rising crossing of the threshold the cycle segmentation uses, located on the prior.
        ev = cfg.cycles.event_channel
        self._unload_advance = 0.0
        self._event_idx = cfg.observed.index(ev) if ev in cfg.observed else None
        self._event_late = False  # the event channel's sample is a late sensor's
        self._late_strikes = bool(use_late_heel_strikes)
        prior_mean, prior_sd = model.predict_prior(PRIOR_GRID_POINTS)
        grid_pct = 100.0 / PRIOR_GRID_POINTS
        if self._event_idx is not None and self.tracker.heel_strike_gain > 0:
            curve = prior_mean[:, self._event_idx]
            lo, hi = np.percentile(curve, [5, 95])
            self._event_threshold = lo + cfg.cycles.event_threshold_fraction * (hi - lo)
            # Hysteresis and a refractory time keep sensor noise from making extra strikes.
            self._event_rearm = lo + 0.5 * cfg.cycles.event_threshold_fraction * (hi - lo)
            self._event_debounce = max(
                self._MIN_DEBOUNCE, round(HEEL_STRIKE_DEBOUNCE_S / self.sample_period_s)
            )
            self._event_refractory_k = int(0.5 * 100.0 / self._rate_hi / self.sample_period_s)
            above = curve > self._event_threshold
            rising = np.flatnonzero(above & ~np.roll(above, 1))
            self._event_phase = float(rising[0] * grid_pct) if rising.size else 0.0
            # The signal's fall below the re-arm level (heel unload) after that strike: its
            # phase in the prior, as the advance from the strike.
            below = curve < self._event_rearm
            falling = np.flatnonzero(below & ~np.roll(below, 1)) * grid_pct
            after = (falling - self._event_phase) % 100.0
            self._unload_advance = (
                float(after.min()) if falling.size and self.tracker.unload_cadence else 0.0
            )
        else:
            self._event_idx = None
        self._toe_idx = None
        toe = self.tracker.toe_off_channel
        if self._event_idx is not None and self.tracker.toe_off_cadence and toe in cfg.observed:
            # Toe-off: the toe pressure's fall through half its rise since the strike, after
            # its peak, as the advance from the strike. Relative to the person's own peak, so
            # the insole's gain and the body's weight do not move it (an absolute level did,
            # by 4-6 % of the cadence).
            curve = prior_mean[:, cfg.observed.index(toe)]
            lo, hi = np.percentile(curve, [5, 95])
            self._toe_high = lo + cfg.cycles.event_threshold_fraction * (hi - lo)  # armed
            peak = int(np.argmax(curve))
            half = curve.min() + TOE_OFF_FRACTION * (curve[peak] - curve.min())
            after = np.roll(curve, -peak)  # from the peak on
            falls = np.flatnonzero(after < half)
            if falls.size:
                fall = ((peak + falls[0]) % PRIOR_GRID_POINTS) * grid_pct
                self._toe_advance = float((fall - self._event_phase) % 100.0)
                if self._toe_advance > self._unload_advance:
                    self._toe_idx = cfg.observed.index(toe)
        # Cold start: the first phase from all observed channels against the prior's curves
        # (mean and between-person SD per 0.5 % of phase), not from the shank pair alone, whose
        # cells are ambiguous where stance and late swing overlap; the insoles tell them apart.
        self._start_mean = np.ascontiguousarray(prior_mean[:, : self._n_obs])
        self._start_inv_sd = np.ascontiguousarray(1.0 / prior_sd[:, : self._n_obs])
        # Alpha-beta gains from per-time constants, so behaviour does not depend on the rate.
        alpha = self.tracker.phase_gain
        if phase_time_constant_s is not None:
            alpha = 1.0 - math.exp(-self.sample_period_s / phase_time_constant_s)
        self._spread_scale = self.tracker.spread_scale_pct
        # Two gain pairs: the lookup's own, and a smaller one while heel strikes anchor the
        # phase (phase_gain = 1, the paper's raw lookup, stays raw).
        anchored_gain = self.tracker.anchored_phase_gain
        alpha_anchored = alpha if alpha >= 1 or anchored_gain is None else min(alpha, anchored_gain)
        self._gains = tuple(
            (a, self.tracker.rate_gain * a * a / (2.0 - a) if a < 1 else 0.0)
            for a in (alpha, alpha_anchored)
        )
        # A higher rate gain at the start, decaying to rate_gain, until a stride is measured.
        alpha_free, trk = self._gains[0][0], self.tracker
        self._acq_beta = 0.0
        if trk.acquisition_rate_gain > 0 and alpha_free < 1:
            self._acq_beta = ((trk.acquisition_rate_gain - trk.rate_gain)
                              * alpha_free * alpha_free / (2.0 - alpha_free))
        self._acq_rate_decay_per_k = self.sample_period_s / trk.acquisition_rate_tau_s
        self._anchor_window_k = round(
            PHASE_REJECT_STRIDES * model.mean_cycle_duration_s_ / self.sample_period_s
        )
        # Kalman updates at the training data's sample period by default: the noise model was
        # learned per training sample, and repeating a held (ZOH) sensor value at a faster rate
        # would count the same information several times.
        if update_period_s is None:
            update_period_s = getattr(model, "sample_period_s_", self.sample_period_s)
        if not (np.isfinite(update_period_s) and update_period_s > 0):
            raise PIPValueError(f"update_period_s: expected > 0, got {update_period_s!r}")
        self._update_every = max(1, round(update_period_s / self.sample_period_s))
        self._update_dt = self._update_every * self.sample_period_s
        # No stride measured for this long after a (re)start (no insole, or its heel sensor
        # out): the prior's mean cadence is taken as measured (an update sample).
        slowest_stride_s = PHASE_PERIOD_PCT / float(model.phase_rate_range_pct_per_s_[0])
        self._assume_cadence_k = self._update_every * math.ceil(
            UNKNOWN_CADENCE_STRIDES * slowest_stride_s / self._update_dt)
        self.update_period_s = self._update_dt
        # Forgetting applied every `_forget_every` samples with the exact OU factor, half-way
        # between updates so that no single step pays for both.
        self._forget_every = max(1, round(fcfg.forgetting_interval_s / self.sample_period_s))
        self._forget_offset = (self._update_every // 2) % self._forget_every
        if self.forgetting_tau_s > 0:
            lam = math.exp(-self._forget_every * self.sample_period_s / self.forgetting_tau_s)
            self._forget_mean = lam
            self._forget_cov = lam * lam
            self._prior_cov_term = self._known_cov_term = (1.0 - lam * lam) * self._prior_cov
            if self._unknown is not None:
                self._unknown_cov_term = (1.0 - lam * lam) * self._unknown.cov
            self._prior_mean_term = (1.0 - lam) * self._prior_mean
        else:
            self._forget_mean = None
        # Channels predicted at the current phase (row 0) and the lookahead (row 1); the
        # gating samples add the phase sensors, whose prediction the gate needs.
        self._wanted = np.ones((2, self._c), dtype=bool)
        for row, names in enumerate((predict_channels, lookahead_channels)):
            if names is not None:
                self._wanted[row] = False
                self._wanted[row, _channel_indices(model, names)] = True
        self._wanted_gating = self._wanted.copy()
        self._wanted_gating[0, [self._ia, self._iv]] = True
        self._psi2 = np.empty((2, self._b))
        self._centers = np.ascontiguousarray(self._basis.centers_pct, dtype=float)
        self._kappa = float(self._basis.kappa)
        self._basis_norm = self._basis.normalisation
        self._slope_obs = np.zeros(self._n_obs)
        self._all_obs = np.arange(self._n_obs, dtype=np.int64)
        # 1.5 strides, so that a heel strike (when that sensor works) always falls inside.
        self._max_phase_rejects = max(
            1, round(PHASE_REJECT_STRIDES * model.mean_cycle_duration_s_ / self._update_dt)
        )
        self._phase_ok_needed = max(1, round(PHASE_SENSOR_RECOVERY_S / self._update_dt))
        # The samples between two updates fold the first one's downdate, a chunk each.
        self._fold_chunks = (
            kalman_kernel.balanced_fold_chunks(self._c, self._update_every - 1)
            if self._update_every > 1 and not self.joseph
            else ()
        )
        frozen_s = fcfg.frozen_input_s if frozen_input_s is None else frozen_input_s
        if not (math.isfinite(frozen_s) and frozen_s >= 0):
            raise PIPValueError(f"frozen_input_s: expected a finite value >= 0, got {frozen_s!r}")
        limits = getattr(model, "observed_limits_", None)
        self.frozen_input_s = float(frozen_s) if limits is not None else 0.0
        # Repeats after the first sample of a value; 0 = check off.
        self._frozen_k = (
            max(1, round(self.frozen_input_s / self.sample_period_s)) if self.frozen_input_s else 0
        )
        self._frozen_bounds = (
            (limits[0], limits[1]) if self._frozen_k else (np.zeros(self._n_obs),) * 2
        )
        self._frozen_out = np.empty(self._n_obs)
        delayed_s = fcfg.delayed_input_s if delayed_input_s is None else delayed_input_s
        if not (math.isfinite(delayed_s) and 0 <= delayed_s <= delayed_inputs.MAX_LAG_S):
            raise PIPValueError(
                f"delayed_input_s: expected a finite value in [0, {delayed_inputs.MAX_LAG_S:g}] "
                f"s (0 = off), got {delayed_s!r}"
            )
        self.delayed_input_s = float(delayed_s)
        # Checked every CHECK_PERIOD_S against the prior's observed curves, on samples that
        # are neither updates nor forgetting steps when there are such (at 1 kHz: every 40th
        # sample, the 2nd after an update; forgetting falls on odd samples).
        self._delay = None
        if self.delayed_input_s > 0:
            self._delay_every = max(
                1, round(delayed_inputs.CHECK_PERIOD_S / self.sample_period_s)
            )
            self._delay_offset = 2 % self._delay_every if self._update_every > 2 else 0
            self._delay = delayed_inputs.DelayCheck(
                prior_mean[:, : self._n_obs], self.delayed_input_s,
                self._delay_every * self.sample_period_s, cfg.delayed_input_bounds(),
                reference_rate_pct_per_s=100.0 / model.mean_cycle_duration_s_,
                slowest_rate_pct_per_s=float(model.phase_rate_range_pct_per_s_[0]),
            )
        self._n_forget = 0
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the prior; phase unknown until the first usable lookup."""
        self.mean = self._prior_mean.copy()
        self._pb = self._prior_cov.copy()
        self.rate_pct_per_s = 100.0 / self.model.mean_cycle_duration_s_
        if self._cadence is not None:
            self._cadence_x = self._cadence.clip(log_stride_duration(self.rate_pct_per_s))
            self.mean = self._cadence.mean_at(self._prior_mean, self._cadence_x)
            self._set_forget_prior()
        if self._unknown is not None:
            self._pb = self._unknown.cov.copy()
            self._unknown_mean = self.mean.copy()  # m0: the prior mean the spread is about
        # Deferred downdate factors W^T, one per row (see _fold).
        self._wt = np.zeros((DEFERRED_COLUMNS + self._n_obs, self._n_w))
        self._m = 0
        self._fold_at = -1  # next chunk of a fold in progress; -1 = none
        self._folded_blocks = 0  # block columns of pb the deferred factors are folded into
        self.phase_pct = 0.0
        self._initialised = False
        self._k = 0
        self._n_forget = 0
        self._last_dist = math.inf
        self._event_above = True  # no strike until the signal has been below threshold
        self._event_count = 0
        self._last_strike_k = -1
        # Toe-off cadence: the toe's lowest and highest value since the last strike.
        self._toe_min, self._toe_peak = math.inf, -math.inf
        # Acquisition: until the cadence has been measured, heel strikes anchor the phase fully;
        # the first measured stride sets the cadence fully (the prior's mean cadence can be
        # 30 % off at the ends of the speed range); later ones are blended in with the gains.
        self._anchored = False
        self._cadence_known = False
        self._set_forget_cov()
        self._phase_pred = (0.0, math.inf, 0.0, math.inf)
        self._phase_rejects = 0
        self._phase_ok = 0
        self._gate_grace = self._max_phase_rejects
        # Frozen-input check: each channel's last value, how many samples repeated it, and the
        # bounds of its clip levels (rows 0-3).
        self._frozen = frozen_inputs.new_state(*self._frozen_bounds)
        if self._delay is not None:
            self._delay.reset()
        self._delayed_any = False
        self._delayed_mask = None  # the flagged channels while any is, shape (n_observed,)
        if self._fallback is not None:
            self._fallback.reset()
        if self._cadence_guard is not None:
            self._cadence_guard.reset()

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything that determines future outputs, as arrays (for FMU state)."""
        return {
            "mean": self.mean.copy(),
            "cov": self._pb.copy(),
            "deferred": self._wt[: self._m].T.copy(),
            "scalars": np.array(
                [
                    self.phase_pct,
                    self.rate_pct_per_s,
                    float(self._initialised),
                    float(self._k),
                    float(self._n_forget),
                    self._last_dist,
                    float(self._event_above),
                    float(self._event_count),
                    float(self._last_strike_k),
                    float(self._anchored),
                    float(self._cadence_known),
                    float(self._phase_rejects),
                    float(self._phase_ok),
                    float(self._gate_grace),
                    *self._phase_pred,
                    float(self._fold_at),
                    self._toe_min,
                    self._toe_peak,
                    self._cadence_x,
                ]
            ),
            "frozen": self._frozen[:2].copy(),
            **({"delayed": self._delay.get_state()} if self._delay is not None else {}),
            **({"fallback": self._fallback.get_state()} if self._fallback is not None else {}),
            **({"cadence_guard": self._cadence_guard.get_state()}
               if self._cadence_guard is not None else {}),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`get_state` exactly."""
        try:
            mean = np.asarray(state["mean"], dtype=float)
            cov = np.asarray(state["cov"], dtype=float)
            deferred = np.asarray(state["deferred"], dtype=float)
            scalars = np.asarray(state["scalars"], dtype=float)
        except KeyError as exc:
            raise PIPValueError(f"set_state: missing key {exc}") from None
        if (
            mean.shape != (self._n_w,)
            or cov.shape != (self._n_w, self._n_w)
            or scalars.shape not in ((21,), (22,))
            or deferred.ndim != 2
            or deferred.shape[0] != self._n_w
            or deferred.shape[1] > self._wt.shape[0]
        ):
            raise PIPValueError("set_state: arrays have the wrong shapes for this model")
        fold_at = int(scalars[18])
        if not -1 <= fold_at < len(self._fold_chunks) or (fold_at >= 0 and not deferred.shape[1]):
            raise PIPValueError(f"set_state: fold progress {fold_at} is invalid for this model")
        self.mean = mean.copy()
        self._pb = cov.copy()
        self._m = deferred.shape[1]
        self._wt[: self._m] = deferred.T
        self.phase_pct, self.rate_pct_per_s = float(scalars[0]), float(scalars[1])
        self._initialised = bool(scalars[2])
        self._k = int(scalars[3])
        self._n_forget = int(scalars[4])
        self._last_dist = float(scalars[5])
        self._event_above = bool(scalars[6])
        self._event_count = int(scalars[7])
        self._last_strike_k = int(scalars[8])
        self._anchored = bool(scalars[9])
        self._cadence_known = bool(scalars[10])
        self._set_forget_cov()
        self._phase_rejects = int(scalars[11])
        self._phase_ok = int(scalars[12])
        self._gate_grace = int(scalars[13])
        self._phase_pred = tuple(float(v) for v in scalars[14:18])
        self._fold_at = fold_at
        self._folded_blocks = self._fold_chunks[fold_at - 1][1] if fold_at > 0 else 0
        self._toe_min, self._toe_peak = float(scalars[19]), float(scalars[20])
        if self._cadence is not None:
            # A state from before the cadence prior: its mean stays where it was, booked at
            # the rate's cadence.
            x = (float(scalars[21]) if scalars.shape == (22,)
                 else log_stride_duration(self.rate_pct_per_s))
            if not math.isfinite(x):
                raise PIPValueError(f"set_state: cadence {x!r} is not finite")
            self._cadence_x = self._cadence.clip(x)
            self._set_forget_prior()
        frozen = state.get("frozen")
        if frozen is None:  # a state from before the frozen-input check: counting restarts
            self._frozen[0], self._frozen[1] = math.nan, 0.0
        else:
            frozen = np.asarray(frozen, dtype=float)
            if frozen.shape != (2, self._n_obs):
                raise PIPValueError("set_state: frozen-input state has the wrong shape")
            self._frozen[:2] = frozen
        if self._delay is not None:
            delayed = state.get("delayed")
            if delayed is None:  # a state from before the check, or with it off: it restarts
                self._delay.reset()
            else:
                delayed = np.asarray(delayed, dtype=float)
                accepted = self._delay.accepts_state(delayed)
                if accepted is False:
                    raise PIPValueError("set_state: delayed-input state has the wrong shape")
                if accepted:
                    self._delay.set_state(delayed)
                else:  # from before the check kept an error per part of the cycle: restart
                    self._delay.reset()
            self._delayed_mask = self._delay.flagged
            self._delayed_any = bool(self._delayed_mask.any())
        if self._fallback is not None:
            calibration = state.get("fallback")
            if calibration is None:  # a state from before the fallback: calibrated anew
                self._fallback.reset()
            else:
                self._fallback.set_state(calibration)
        if self._cadence_guard is not None:
            guard = state.get("cadence_guard")
            if guard is None:  # a state from before the guard: it starts over
                self._cadence_guard.reset()
            else:
                self._cadence_guard.set_state(guard)

    @property
    def cov(self) -> np.ndarray:
        """Current weight covariance, shape (n_weights, n_weights) (a new array).

        Internally ``P = P_base - W W^T`` with the last few updates' factors ``W`` kept apart
        (deferred downdate, see :meth:`_fold`).
        """
        wt = self._wt[: self._m]
        downdate = wt.T @ wt
        n0 = self._folded_blocks * self._b  # a fold in progress has done this corner
        downdate[:n0, :n0] = 0.0
        return self._pb - downdate

    def _fold(self) -> None:
        """Apply all the deferred downdates to the base covariance now.

        A fold in progress is finished by the chunk kernel; otherwise one in-place BLAS syrk on
        the upper triangle, then mirrored. Either way ``P_base`` stays exactly symmetric and no
        n_w x n_w temporary is allocated.
        """
        if self._fold_at >= 0:
            kalman_kernel.fold_blocks(
                self._pb, self._wt, self._m, self._b, self._folded_blocks, self._c
            )
        elif self._m:
            wt = self._wt[: self._m]
            # pb.T is the F-ordered view of the (symmetric) pb: its lower triangle is pb's upper.
            dsyrk(-1.0, wt.T, beta=1.0, c=self._pb.T, trans=0, lower=1, overwrite_c=1)
            kalman_kernel.mirror_upper_to_lower(self._pb)
        self._m = 0
        self._fold_at = -1
        self._folded_blocks = 0

    def _make_room(self, n_factors: int) -> None:
        """Before an update of ``n_factors`` observations: a folded ``P`` and room in ``W``."""
        if self._fold_at >= 0 or self._m + n_factors > self._wt.shape[0]:
            self._fold()

    def _fold_chunk_done(self, b1: int) -> None:
        """Book a chunk of a fold in progress as folded (block columns up to ``b1``)."""
        self._fold_at += 1
        self._folded_blocks = b1
        if self._fold_at == len(self._fold_chunks):
            self._m = 0
            self._fold_at = -1
            self._folded_blocks = 0

    # -- phase ----------------------------------------------------------------------------
    def _advance_phase(
        self, angle: float, velocity: float, correct: bool, sample: np.ndarray,
        fallback: bool = False,
    ) -> tuple[int, float]:
        """Advance phase by its rate; on ``correct`` steps, track the lookup.

        ``sample`` (all observed channels) places a cold start; with ``fallback``, ``angle``
        and ``velocity`` are the fallback pair's, looked up in its table. Returns (status
        bits, lookup distance).
        """
        status = 0
        predicted = self.phase_pct + self.rate_pct_per_s * self.sample_period_s
        if self._initialised and not correct:
            self.phase_pct = predicted % 100.0
            return status, self._last_dist
        if math.isfinite(angle) and math.isfinite(velocity):
            if fallback:  # its person's bias is taken out at the phase it will have
                lookup_phase, dist, spread = self._fallback.lookup(
                    angle, velocity, predicted if self._initialised else math.nan)
            else:
                lookup_phase, dist, spread = self._lookup.lookup(angle, velocity)
            usable = dist <= self.tracker.max_distance
        else:
            lookup_phase, dist, spread, usable = 0.0, math.inf, 0.0, False
        if not self._initialised:
            if usable:
                self.phase_pct = lookup_phase
                if self._last_strike_k < 0 and self.tracker.start_match:  # a cold start
                    self.phase_pct = self._start_phase(sample, lookup_phase)
                self._initialised = True
                return status, dist
            status |= Status.PHASE_EXTRAPOLATED
            return status, dist
        if usable:
            innovation = (lookup_phase - predicted + 50.0) % 100.0 - 50.0
            trust = cell_trust(spread, self._spread_scale)
            # The anchored (smaller) gain once acquisition is over and a strike is recent.
            anchored = (
                self._cadence_known
                and self._k - self._last_strike_k <= self._anchor_window_k
            )
            alpha, beta = self._gains[1] if anchored else self._gains[0]
            if not self._anchored and self._gate_grace > 0:
                # Acquisition: within 1.5 strides of a (re)start and before any heel strike.
                alpha = max(alpha, self.tracker.acquisition_phase_gain)
            self.phase_pct = (predicted + trust * alpha * innovation) % 100.0
            if self._acq_beta and not self._cadence_known:
                decay = self._k * self._acq_rate_decay_per_k  # time constants since the start
                if decay < 20.0:
                    beta += self._acq_beta * math.exp(-decay)
            if beta:
                rate = self.rate_pct_per_s + trust * beta * innovation / self._update_dt
                self.rate_pct_per_s = min(max(rate, self._rate_lo), self._rate_hi)
        else:
            self.phase_pct = predicted % 100.0
            status |= Status.PHASE_EXTRAPOLATED
        self._last_dist = dist
        return status, dist

    def _start_phase(self, x: np.ndarray, fallback: float) -> float:
        """Phase whose prior curves best match this sample's observed channels (cold start)."""
        finite = np.isfinite(x)
        if finite.sum() < 2:
            return fallback
        z = (x[finite] - self._start_mean[:, finite]) * self._start_inv_sd[:, finite]
        return float(np.argmin(np.einsum("pc,pc->p", z, z))) * (100.0 / PRIOR_GRID_POINTS)

    def _acquire_cadence(self, advance_pct: float) -> None:
        """Cadence and phase from an event ``advance_pct`` after the first strike (acquisition).

        Until a second strike measures a stride, the prior's mean cadence can be 35 % off (slow
        walking) and the phase drifts by that much. The time from the strike to the heel's
        unload spans a known part of the stride (its phase in the prior; on the walker 28 %
        with an SD of 1.8 % between people and strides, at every speed), so it measures the
        cadence to about 7 % half a stride earlier; toe-off, at about 2/3 of the stride, to
        about 2-3 %. Called on the first fall of the event channel below its re-arm level after
        an accepted strike, and on the toe's fall after it.
        """
        if not self._anchored or self._last_strike_k < 0:
            return
        # The strike was detected (debounce - 1) samples after its crossing; the fall is not
        # debounced.
        elapsed = (self._k - self._last_strike_k + self._event_debounce - 1) * self.sample_period_s
        rate = advance_pct / elapsed
        # A heel dropout soon after the strike must not set a running cadence: accept only
        # cadences up to 1.25x the fastest trained (the tracker's own bound is 2x).
        lo, hi = self.model.phase_rate_range_pct_per_s_
        if UNLOAD_RATE_MARGIN[0] * lo <= rate <= UNLOAD_RATE_MARGIN[1] * hi:
            self.rate_pct_per_s = rate
            self.phase_pct = (self._event_phase + advance_pct) % 100.0

    def _toe_off(self, value: float) -> None:
        """Toe-off cadence between the first two strikes: once the toe has been loaded, its
        fall through half its rise since the strike (NaN changes nothing)."""
        if not math.isfinite(value):
            return
        self._toe_min = min(self._toe_min, value)
        self._toe_peak = max(self._toe_peak, value)
        if self._toe_peak > self._toe_high and value < self._toe_min + TOE_OFF_FRACTION * (
            self._toe_peak - self._toe_min
        ):
            self._acquire_cadence(self._toe_advance)
            self._toe_peak = -math.inf  # once per stride

    def _heel_strike(self, value: float) -> None:
        """Re-anchor phase and cadence on a heel strike of the event channel."""
        if not math.isfinite(value):
            return
        if value < self._event_rearm:
            if self._event_above and self._unload_advance and not self._cadence_known:
                self._acquire_cadence(self._unload_advance)
            self._event_above = False
            self._event_count = 0
            return
        if value <= self._event_threshold or self._event_above:
            return
        # Debounce: a single spiking sample is not a heel strike.
        self._event_count += 1
        if self._event_count < self._event_debounce:
            return
        self._event_above = True
        if self._last_strike_k >= 0 and self._k - self._last_strike_k < self._event_refractory_k:
            return
        # The strike happened (debounce - 1) samples ago (and a late sensor's that much more).
        late_s = self._delay.delay_s(self._event_idx) if self._event_late else 0.0
        if not late_s >= 0.0:  # flagged, but its delay not measured now: no anchor
            return
        event_now = self._event_phase + self.rate_pct_per_s * (
            (self._event_debounce - 1) * self.sample_period_s + late_s)
        if not self._initialised:
            # No usable phase lookup since the (re)start: the phase sensors are missing (a
            # dead IMU at power-up) or far from every trained cycle. The strike starts the
            # phase, as the lookup would have; heel strikes and the cadence carry it until
            # the lookup is usable.
            self.phase_pct = event_now % 100.0
            self._initialised = True
        innovation = (event_now - self.phase_pct + 50.0) % 100.0 - 50.0
        acquired = self._anchored and self._cadence_known
        far = abs(innovation) > HEEL_STRIKE_MAX_INNOVATION_PCT
        if far and acquired and not self._phase_rejects:
            # Far from where the (trusted) phase sensors put the cycle: an implausible
            # strike, e.g. a pressure spike. Accepted only while the phase sensors are out,
            # or while the cadence is still unknown (then the running phase is no reference).
            return
        if self._phase_rejects and abs(innovation) < HEEL_STRIKE_CONFIRM_PCT:
            # An independent sensor agrees with the running phase: the phase sensors that
            # disagree with it stay rejected for another stride.
            self._phase_rejects = 1
        gain = self.tracker.heel_strike_gain if acquired else 1.0
        self.phase_pct = (self.phase_pct + gain * innovation) % 100.0
        self._anchored = True
        if self._last_strike_k >= 0:
            stride_s = (self._k - self._last_strike_k) * self.sample_period_s
            rate = 100.0 / stride_s
            plausible = not self._cadence_known or abs(rate - self.rate_pct_per_s) <= (
                STRIDE_PLAUSIBLE_FRACTION * self.rate_pct_per_s
            )
            if plausible and self._rate_lo <= rate <= self._rate_hi:
                gain = self.tracker.cadence_gain if self._cadence_known else 1.0
                self.rate_pct_per_s += gain * (rate - self.rate_pct_per_s)
                if not self._cadence_known:
                    self._first_stride()
        self._last_strike_k = self._k
        self._toe_min, self._toe_peak = math.inf, -math.inf

    def _forget_lags(self) -> None:
        """Restart the delayed-input check (its lags were measured against a wrong phase)."""
        if self._delay is not None:
            self._delay.reset()
            self._delayed_any = False

    # -- filter ---------------------------------------------------------------------------
    def _set_forget_prior(self) -> None:
        """The forgetting's pull toward the prior mean at the current cadence."""
        if self._forget_mean is not None:
            self._prior_mean_term = (1.0 - self._forget_mean) * self._cadence.mean_at(
                self._prior_mean, self._cadence_x)

    def _cadence_unknown(self) -> bool:
        """Whether the prior still covers the cadence's spread (no stride measured yet, and
        not yet given up on one)."""
        return (self._unknown is not None and not self._cadence_known
                and self._k < self._assume_cadence_k)

    def _set_forget_cov(self) -> None:
        """The forgetting's pull toward the prior covariance, with the cadence's spread while
        the cadence is unknown."""
        if self._forget_mean is not None:
            self._prior_cov_term = (self._unknown_cov_term if self._cadence_unknown()
                                    else self._known_cov_term)

    def _first_stride(self) -> None:
        """Heel strikes have measured the first stride: condition on its cadence (while the
        prior still covers the cadence's spread; after that, :meth:`_follow_cadence` moves
        the mean as for any later change)."""
        unknown = self._cadence_unknown()
        self._cadence_known = True
        rate = self.rate_pct_per_s
        if unknown and rate > 0.0 and math.isfinite(rate):
            x = self._cadence.clip(log_stride_duration(rate))
            self._condition_on_cadence(x - self._cadence_x)
            self._cadence_x = x
            self._set_forget_prior()
        self._set_forget_cov()

    def _condition_on_cadence(self, deviation: float) -> None:
        """Condition the weights on the cadence (log stride duration ``deviation`` from the
        prior mean's); the caller then has the forgetting pull toward the prior for a known
        cadence (:meth:`_set_forget_cov`).

        The weights have been conditioned on the sensors under the prior that covers every
        cadence; part of what they learnt is the cadence itself, so moving the mean the whole
        way along the slope (as :meth:`_follow_cadence` does for later changes) would count it
        twice (:mod:`pip_model.unknown_cadence`).
        """
        self._fold()
        condition_on_cadence(self.mean, self._pb, self._unknown_mean, self._cadence_obs_k,
                             self._cadence_obs_r, deviation)

    def _follow_cadence(self) -> None:
        """Move the mean (and the prior it relaxes to) along the cadence regression.

        The posterior is over the weights' deviation from the regression line at the tracked
        cadence; the cadence itself is taken as known, so the covariance does not change.
        Called on update samples once heel strikes have measured a stride: before that (and
        always without an insole) the rate rests on the lookup alone, which moved the mean
        the wrong way (IMUs alone, 12 unseen subjects in the closed loop: tracking 6.12 ->
        6.28 deg when it followed that rate, 6.10 when it does not). Moves smaller than
        ``CADENCE_STEP`` wait until they add up.
        """
        rate = self.rate_pct_per_s
        if not (rate > 0.0 and math.isfinite(rate)):  # no cadence to follow (a bad state)
            return
        x = self._cadence.clip(log_stride_duration(rate))
        dx = x - self._cadence_x
        if abs(dx) > CADENCE_STEP:
            self.mean += self._cadence.slope * dx
            self._cadence_x = x
            self._set_forget_prior()

    def _forget(self) -> None:
        """Relax toward the prior: exact OU step over ``_forget_every`` samples."""
        kalman_kernel.forget(
            self.mean, self._pb, self._wt, self._m, self._forget_mean, self._forget_cov,
            self._prior_mean_term, self._prior_cov_term,
        )  # fmt: skip
        self._n_forget += 1

    def _update(self, psi: np.ndarray, obs: np.ndarray, y: np.ndarray, r: np.ndarray) -> int:
        """Condition the weights on the observed rows ``obs``; returns status bits (in place).

        The default path is the compiled square-root downdate
        (:func:`pip_model.kalman_kernel.condition`); ``joseph=True`` runs the Joseph form in
        numpy on the folded covariance, an independent implementation kept as the reference.
        """
        slope = self._slope_obs[obs]
        if not self.joseph:
            self._make_room(len(obs))
            status, self._m = kalman_kernel.condition(
                self._pb, self._wt, self._m, self.mean, psi, obs, y, r, slope, self.gate_sigma
            )
            return status
        self._fold()
        b, c, n_w = self._b, self._c, self._n_w
        u = (self._pb.reshape(-1, b) @ psi).reshape(n_w, c)[:, obs]  # P H^T, (n_w, o)
        hph = psi @ u.reshape(c, b, -1)[obs]  # (o, o)
        innovation = y - self.mean.reshape(c, b)[obs] @ psi
        status = 0
        if self.gate_sigma > 0:
            # Innovation SD plus the effect of a phase error of PHASE_GATE_UNCERTAINTY_PCT
            # through each channel's slope: steep channels must not be gated for being steep.
            z = np.abs(innovation) / np.sqrt(np.diagonal(hph) + r + slope * slope)
            keep = z <= self.gate_sigma
            if not keep.all():
                status |= Status.GATED
                if not keep.any():
                    return status | Status.NO_UPDATE
                u, hph = u[:, keep], hph[np.ix_(keep, keep)]
                innovation, r = innovation[keep], r[keep]
        s = hph + np.diag(r)
        chol, info = dpotrf(s, lower=1, clean=1)  # S = L L^T
        if info != 0:
            return status | Status.NO_UPDATE
        gain = np.linalg.solve(s, u.T).T  # K = P H^T S^-1, (n_w, o)
        self.mean += gain @ innovation
        # Joseph form P' = (I - KH) P (I - KH)^T + K R K^T = P - K U^T - U K^T + (KL)(KL)^T,
        # each term formed so that P stays exactly symmetric.
        x = gain @ u.T
        kl = gain @ chol
        self._pb -= x
        self._pb -= x.T
        self._pb += kl @ kl.T
        return status

    # -- the step -------------------------------------------------------------------------
    def step(self, sample: np.ndarray) -> StepResult:
        """Process one sample of the observed channels.

        Parameters
        ----------
        sample : array_like, shape (n_observed,)
            Observed channels in ``model.observed_names`` order; NaN/Inf = missing.
            Not modified.
        """
        x = np.asarray(sample, dtype=float)
        if x.shape != (self._n_obs,):
            raise PIPValueError(f"sample: expected shape ({self._n_obs},), got {x.shape}")
        status = 0
        if self._frozen_k and frozen_inputs.mark_frozen(
            x, self._frozen, self._frozen_k, self._frozen_out
        ):
            x = self._frozen_out  # a copy: the caller's sample is never modified
            status = Status.FROZEN_INPUT
        update = self._k % self._update_every == 0
        if update and self._cadence is not None and self._cadence_known:
            self._follow_cadence()
        check = (self._delay is not None and self._initialised
                 and self._k % self._delay_every == self._delay_offset)
        unchecked = x  # the sample before the delayed-input check may hide late channels
        # The phase sensors' values are there (not missing, not frozen), before the
        # delayed-input check may hide them; needed on its samples and on update samples only.
        phase_present = (update or check) and math.isfinite(x[self._ia] + x[self._iv])
        # The cadence guard's sample, also before that check: a delay leaves stride times as
        # they are, and a rate locked far off makes the check flag the live phase sensors
        # (measured against the wrong phase), which would hide the peaks the guard needs.
        guard_velocity = float(x[self._iv])
        if self._delay is not None:
            if check:
                # Against the phase this sample will have (the lookup, which may use a
                # delayed channel, comes after). Only while the phase sensors are present:
                # without them the phase runs on heel strikes, and every channel's lag is then
                # the heel's; NaN leaves the statistics alone (the flags stand).
                phase = math.nan
                if phase_present:
                    phase = self.phase_pct + self.rate_pct_per_s * self.sample_period_s
                self._delayed_any = self._delay.mark(x, phase, self.rate_pct_per_s)
                if self._delayed_any:
                    x = self._delay.out  # a copy: the caller's sample is never modified
                    self._delayed_mask = self._delay.flagged  # until the next check
            elif self._delayed_any:  # on every sample (heel strikes are found on each)
                x = np.where(self._delayed_mask, math.nan, x)
            if self._delayed_any:
                status |= Status.DELAYED_INPUT
        angle, velocity = float(x[self._ia]), float(x[self._iv])
        if self._cadence_guard is not None:
            # Before the gate too: a rate locked far off is what makes the gate hold these out.
            rate = self._cadence_guard.observe(guard_velocity, self._k, self.rate_pct_per_s)
            if rate is not None:
                self.rate_pct_per_s = min(max(rate, self._rate_lo), self._rate_hi)
                status |= Status.CADENCE_RESET
                # What was measured against the running phase is suspect: the channels' lags
                # (a live channel would be flagged late) and the fallback pair's bias.
                self._forget_lags()
                if self._fallback is not None:
                    self._fallback.reset()
        # The phase sensors are out (missing, frozen or late): the fallback pair's lookup may
        # stand in. Not when the gate holds them out: the gate judges them against the running
        # phase, and a fallback (with its own bias) pulling that phase away would keep them out.
        use_fallback = (update and self._fallback is not None
                        and not math.isfinite(angle + velocity))
        if update and self._gate_grace > 0:
            self._gate_grace -= 1
        elif update and self.gate_sigma > 0 and self._initialised:
            # Plausibility of the phase sensors against the prediction. Once they disagree, they
            # are not looked up (the phase runs on at its rate, re-anchored by heel strikes)
            # until they agree again for a while - or until the disagreement has lasted 1.5
            # strides with no heel strike confirming the running phase, which means the phase,
            # not the sensor, is wrong.
            ma, sa, mv, sv = self._phase_pred
            g = self.gate_sigma
            plausible = abs(angle - ma) <= g * sa and abs(velocity - mv) <= g * sv
            if not self._phase_rejects:
                if not plausible:
                    self._phase_rejects, self._phase_ok = 1, 0
            else:
                self._phase_rejects += 1
                self._phase_ok = self._phase_ok + 1 if plausible else 0
                if self._phase_ok >= self._phase_ok_needed:
                    self._phase_rejects, self._phase_ok = 0, 0
                elif self._phase_rejects > self._max_phase_rejects and phase_present:
                    # The running phase is wrong: restart it from the lookup, no gate for a
                    # stride while it settles. Not while the phase sensors are missing (or
                    # frozen): that is no evidence against the phase, and without a lookup
                    # (and no heel strikes) the restarted phase would stand still until they
                    # return. Sensors hidden as late do restart it (the check then forgets).
                    self._phase_rejects, self._phase_ok = 0, 0
                    self._initialised = False
                    self._anchored = False
                    self._gate_grace = self._max_phase_rejects
                    # The lags were measured against the wrong phase; and a phase sensor
                    # flagged on them would keep the lookup from ever restarting it.
                    self._forget_lags()
            if self._phase_rejects:
                angle = velocity = math.nan
                status |= Status.GATED
                x = x.copy()  # never modify the caller's sample
                x[self._ia] = x[self._iv] = math.nan  # nor condition on them
        if self._initialised and not update:  # between updates: the phase runs at its rate
            self.phase_pct = (self.phase_pct + self.rate_pct_per_s * self.sample_period_s) % 100.0
            dist = self._last_dist
        else:
            fallback = False
            if use_fallback:
                # With the same gains: its cells are noisier, but between heel strikes the phase
                # would otherwise run on at its last rate.
                fa, fv = float(x[self._ja]), float(x[self._jv])
                if math.isfinite(fa) and math.isfinite(fv):
                    angle, velocity, fallback = fa, fv, True
                    status |= Status.PHASE_FALLBACK
            phase_status, dist = self._advance_phase(angle, velocity, update, x, fallback)
            status |= phase_status
            if (not fallback and update and self._fallback is not None and self._initialised
                    and not self._gate_grace and math.isfinite(angle + velocity)):
                # The phase sensors were used (present, plausible, past the start): the
                # fallback pair's bias for this person is measured against the phase they set.
                self._fallback.calibrate(float(x[self._ja]), float(x[self._jv]), self.phase_pct)
        if self._event_idx is not None:
            ev = float(x[self._event_idx])
            # The heel sensor flagged late: its strikes still mark the cycle, as much earlier
            # than they arrive as the check measures it late (looked up at a strike only).
            self._event_late = (self._late_strikes and not math.isfinite(ev)
                                and self._delayed_any and self._delayed_mask[self._event_idx])
            if self._event_late:
                ev = float(unchecked[self._event_idx])
            # Only a change of the detector's state needs the full check (on most samples, none;
            # NaN compares false and is skipped, as the check itself would).
            if (ev < self._event_rearm and (self._event_above or self._event_count)) or (
                ev > self._event_threshold and not self._event_above
            ):
                self._heel_strike(ev)
            if self._toe_idx is not None and not self._cadence_known and self._last_strike_k >= 0:
                self._toe_off(float(x[self._toe_idx]))
        self._k += 1
        if (self._k == self._assume_cadence_k and self._unknown is not None
                and not self._cadence_known):
            self._condition_on_cadence(0.0)  # no stride measured: the prior's mean cadence
            self._set_forget_cov()
        if self._forget_mean is not None and self._k % self._forget_every == self._forget_offset:
            self._forget()
        # Basis at the current and the lookahead phase; the observed channels' slopes times
        # the assumed phase uncertainty widen both gates, so steep channels are not gated for
        # being steep. The gates act on update samples only: their inputs (slopes, and the
        # phase sensors' prediction for the next sample) are needed on an update sample and on
        # the sample before one, not in between.
        gating = self.gate_sigma > 0 and (update or self._k % self._update_every == 0)
        psi2 = self._psi2
        lookahead_phase = self.phase_pct + self.rate_pct_per_s * self.lookahead_s
        n_slope = self._n_obs if gating else 0
        wanted = self._wanted_gating if gating else self._wanted
        # Rows: mean and SD now, mean and SD at the lookahead; a new array each step, so a
        # result stays valid after later steps.
        out = np.empty((4, self._c))
        if not update:
            # Between updates: predictions, and a chunk of the last update's fold, in one call.
            b0 = b1 = 0
            folded = self._folded_blocks
            if self._fold_at >= 0:
                b0, b1 = self._fold_chunks[self._fold_at]
                folded = b1
            all_finite = kalman_kernel.between_updates(
                x, self.phase_pct, lookahead_phase, self._centers, self._kappa,
                ALPHA_RAD_PER_PCT, self._basis_norm, self.mean, n_slope,
                PHASE_GATE_UNCERTAINTY_PCT, psi2, self._slope_obs,
                self._pb, self._wt, self._m, self._b, b0, b1, folded,
                self._noise_var, out, wanted,
            )  # fmt: skip
            if b1:
                self._fold_chunk_done(b1)
            if not all_finite:
                status |= Status.MISSING_INPUT
        else:
            # One reduction decides the common case; the mask only when something is missing.
            all_finite = math.isfinite(float(x.sum()))
            if not all_finite:
                finite = np.isfinite(x)
                all_finite = bool(finite.all())  # else only the sum overflowed
            if not all_finite:
                status |= Status.MISSING_INPUT
            usable = self._initialised and (all_finite or finite.any())
            inflation = 1.0  # of the observation noise, by the lookup's distance
            if usable and math.isfinite(dist) and dist > 0:
                inflation = 1.0 + self.distance_inflation * dist * dist
                if dist > 0.5 * self.tracker.max_distance:
                    status |= Status.PHASE_FAR
            if not self._anchored and self._gate_grace > 0:
                inflation *= self._acq_noise  # the phase rests on the lookup alone
            if usable and all_finite and not self.joseph:
                # The common update sample, every value present: one compiled call.
                self._make_room(self._n_obs)
                st, self._m = kalman_kernel.update_sample(
                    self.phase_pct, lookahead_phase, self._centers, self._kappa,
                    ALPHA_RAD_PER_PCT, self._basis_norm, self.mean, PHASE_GATE_UNCERTAINTY_PCT,
                    psi2, self._slope_obs, self._pb, self._wt, self._m, self._all_obs, x,
                    self._obs_noise, inflation, self.gate_sigma, self._noise_var, out, wanted,
                )  # fmt: skip
                status |= st
            else:
                kalman_kernel.basis_and_slope(
                    self.phase_pct, lookahead_phase, self._centers, self._kappa,
                    ALPHA_RAD_PER_PCT, self._basis_norm, self.mean, n_slope,
                    PHASE_GATE_UNCERTAINTY_PCT, psi2, self._slope_obs,
                )  # fmt: skip
                if usable:
                    r = self._obs_noise * inflation
                    if all_finite:  # only the Joseph reference comes here with every value
                        status |= self._update(psi2[0], self._all_obs, x, r)
                    else:
                        status |= self._update(psi2[0], self._all_obs[finite], x[finite],
                                               r[finite])
                else:
                    status |= Status.NO_UPDATE
                kalman_kernel.predict(
                    self._pb, self._wt, self._m, self.mean, psi2, self._noise_var, out,
                    self._folded_blocks, wanted,
                )  # fmt: skip
            if usable and self._fold_chunks and self._m:
                self._fold_at = 0  # folded over the samples up to the next update
        if gating:
            # Gate width for the phase sensors: predictive SD plus the effect of a phase error
            # of PHASE_GATE_UNCERTAINTY_PCT through the slope of their mean curves.
            slope_a = float(self._slope_obs[self._ia])
            slope_v = float(self._slope_obs[self._iv])
            self._phase_pred = (
                float(out[0, self._ia]),
                math.hypot(float(out[1, self._ia]), slope_a),
                float(out[0, self._iv]),
                math.hypot(float(out[1, self._iv]), slope_v),
            )
        if self._gate_grace > 0 and not (self._anchored and self._cadence_known):
            status |= Status.ACQUIRING
        return StepResult(
            phase_pct=self.phase_pct,
            phase_rate_pct_per_s=self.rate_pct_per_s,
            mean=out[0],
            sd=out[1],
            lookahead_mean=out[2],
            lookahead_sd=out[3],
            status=int(status),
        )

    def predict_trajectory(self, n_points: int = 100) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and SD of every channel over the whole cycle.

        Returns
        -------
        mean, sd : ndarray, shape (n_points, n_channels)
        """
        if n_points < 1:
            raise PIPValueError(f"n_points: expected >= 1, got {n_points!r}")
        return trajectory_bands(self._basis, self.mean, self.cov, self._noise_var, n_points)
