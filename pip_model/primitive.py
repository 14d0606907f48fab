"""PeriodicInteractionPrimitive: fit on recordings, save / load, start an online estimator."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pip_model.alignment import align_cycles
from pip_model.basis import PHASE_PERIOD_PCT, VonMisesBasis
from pip_model.cadence_covariance import cross_shrunk, cv_blend, residual_covariance
from pip_model.cadence_prior import fit_cadence_regression
from pip_model.config import CV_CROSS_RULES, PERSON_CROSS_RULES, PIPConfig
from pip_model.cycles import Cycle, CycleSet, segment_recording
from pip_model.errors import NotFittedError, PIPValueError
from pip_model.io import Recording
from pip_model.online import OnlineEstimator, Status
from pip_model.persons import infer_persons
from pip_model.phase import PhaseLookupTable
from pip_model.unknown_cadence import unknown_cadence_prior
from pip_model.weights import (
    cluster_cross_intensity,
    cv_cross_intensities,
    fit_weights,
    shrink_cross_block,
    shrunk_covariance,
)

__all__ = ["PeriodicInteractionPrimitive", "TrainingReport", "Status"]

NOISE_FLOOR_FRACTION = 1e-4
"""Observation noise variance floor, as a fraction of the channel's variance over the data."""
SAMPLE_RATE_TOLERANCE = 0.05
"""How far (relative) the median sample periods of the recordings a model learns from may
differ: the model has one online update period (``sample_period_s_``)."""


def check_sample_rates(recordings: list[Recording]) -> None:
    """Refuse recordings of different sample rates: the model has one online update period.

    The median sample periods may differ by :data:`SAMPLE_RATE_TOLERANCE` (relative);
    raises :class:`PIPValueError` naming each file's rate otherwise.
    """
    periods = [float(np.median(np.diff(r.time_s))) for r in recordings]
    if periods and max(periods) > (1.0 + SAMPLE_RATE_TOLERANCE) * min(periods):
        rates = ", ".join(f"{r.source or '?'} {1.0 / p:.4g} Hz"
                          for r, p in zip(recordings, periods, strict=True))
        raise PIPValueError(
            f"fit: the recordings whose cycles are used have different sample rates ({rates}); "
            f"resample them to one rate (and check that each time column is in seconds)"
        )


def recording_groups(recordings: list[Recording]) -> list | None:
    """The person of each recording from the walker's metadata (its subject id), or None when
    a recording has none."""
    ids = []
    for rec in recordings:
        subject = (rec.metadata or {}).get("subject")
        sid = subject.get("subject_id") if isinstance(subject, dict) else None
        if sid is None:
            return None
        ids.append(f"subject {sid}")
    return ids


def _cv_noise_and_metric(
    basis: VonMisesBasis, noise_var: np.ndarray, n_observed: int, samples_per_cycle: float
) -> tuple[np.ndarray, np.ndarray]:
    """Weight-space noise of one cycle of the observed channels, and the curve metric.

    Returns
    -------
    noise_cov : ndarray, shape (n_observed * B, n_observed * B)
        Block-diagonal ``noise_var[c] * (Phi^T Phi)^-1``, ``Phi`` the basis at
        ``samples_per_cycle`` evenly spaced phases (least-squares weights' noise).
    metric : ndarray, shape (B, B)
        ``Phi^T Phi / n`` at 100 evenly spaced phases: the mean square of a curve over a cycle.
    """
    n = max(int(round(samples_per_cycle)), basis.n_basis)
    phi = basis.values(np.linspace(0.0, PHASE_PERIOD_PCT, n, endpoint=False))
    inv_gram = np.linalg.inv(phi.T @ phi)
    b = basis.n_basis
    noise_cov = np.zeros((n_observed * b, n_observed * b))
    for c in range(n_observed):
        noise_cov[c * b : (c + 1) * b, c * b : (c + 1) * b] = noise_var[c] * inv_gram
    grid = basis.values(np.linspace(0.0, PHASE_PERIOD_PCT, 100, endpoint=False))
    return noise_cov, grid.T @ grid / grid.shape[0]


def _inferred_persons(cycles: list[Cycle], weights: np.ndarray, n_observed_w: int) -> list[str]:
    """Person label of each cycle from groups of similar recordings.

    ``cycles[k].group`` is the index of the cycle's recording; a recording's features are the
    mean of its cycles' observed weights (``weights[:, :n_observed_w]``, shape (n_cycles,
    n_weights)) and its mean cycle duration.
    """
    recording = np.array([c.group for c in cycles])
    ids, inverse = np.unique(recording, return_inverse=True)
    counts = np.bincount(inverse).astype(float)
    features = np.zeros((ids.size, n_observed_w))
    np.add.at(features, inverse, weights[:, :n_observed_w])
    durations = np.bincount(inverse, weights=[c.duration_s for c in cycles])
    labels = infer_persons(features / counts[:, None], durations / counts)
    return [f"inferred person {labels[i]}" for i in inverse]


def observed_limits(values: np.ndarray) -> np.ndarray:
    """Lowest and highest training value of each observed channel, shape (2, n_observed).

    The online estimator's frozen-input check exempts values at or beyond them: a sensor at
    its clip level (an unloaded insole reads its floor) repeats the same value legitimately. A
    channel with no finite training value gets ``(0, 0)``, which exempts every value.

    Parameters
    ----------
    values : ndarray, shape (n_samples, n_observed)
        Training samples of the observed channels; NaN = missing.
    """
    values = np.asarray(values, dtype=float)
    finite = np.isfinite(values)
    seen = finite.any(axis=0)
    lo = np.where(finite, values, np.inf).min(axis=0)
    hi = np.where(finite, values, -np.inf).max(axis=0)
    return np.vstack([np.where(seen, lo, 0.0), np.where(seen, hi, 0.0)])


def _blocks_of(cfg: PIPConfig, channel_names, names) -> list[slice]:
    """Each named channel's weights in the weight vector, in ``names`` order."""
    return [slice(j * cfg.n_basis, (j + 1) * cfg.n_basis)
            for j in (channel_names.index(name) for name in names)]


def _cross_rules(cfg: PIPConfig) -> list[tuple[str, float | str]]:
    """Each channel whose cross-covariance the fit shrinks, with its rule: the control
    channels (``control_cross_shrinkage``), then the other latent ones
    (``latent_cross_shrinkage``, unless it is 0)."""
    rules = [(name, cfg.control_cross_shrinkage) for name in cfg.control]
    if cfg.latent_cross_shrinkage != 0.0:
        rules += [(name, cfg.latent_cross_shrinkage) for name in cfg.latent
                  if name not in cfg.control]
    return rules


def _cycle_persons(cycles: list[Cycle]) -> list:
    """The person of each cycle: its recording's group, or the recording itself."""
    return [c.source if c.group is None else c.group for c in cycles]


def _shrink_control_blocks(cfg: PIPConfig, channel_names, basis: VonMisesBasis,
                           noise_var: np.ndarray, samples_per_cycle: float,
                           samples: np.ndarray, clusters, cov: np.ndarray
                           ) -> tuple[np.ndarray, dict[str, float]]:
    """Each control channel's cross-covariance in ``cov`` shrunk by ``control_cross_shrinkage``,
    and each other latent channel's by ``latent_cross_shrinkage``.

    Parameters
    ----------
    samples : ndarray, shape (n_cycles, n_weights)
        The weights ``cov`` was estimated from (the rules "auto", "cv" and "cv1se" judge the
        intensity on them, with the cycles grouped by ``clusters``).
    cov : ndarray, shape (n_weights, n_weights)

    Returns
    -------
    cov : ndarray, shape (n_weights, n_weights)
    intensities : dict
        The intensity used per control channel, then per other latent channel (those only
        when ``latent_cross_shrinkage`` is not 0).
    """
    rules = _cross_rules(cfg)
    blocks = dict(zip((n for n, _ in rules), _blocks_of(cfg, channel_names,
                                                         [n for n, _ in rules]), strict=True))
    intensity: dict[str, float] = {}
    cv_rules = sorted({rule for _, rule in rules if rule in CV_CROSS_RULES})
    if cv_rules:
        noise_w, metric = _cv_noise_and_metric(basis, noise_var, len(cfg.observed),
                                               samples_per_cycle)
        observed = slice(0, len(cfg.observed) * cfg.n_basis)
    for rule in cv_rules:
        # One pass over the folds for every channel of the rule; each channel's intensity is
        # its own (in its own unit), whatever else the pass scores.
        names = [n for n, r in rules if r == rule]
        found = cv_cross_intensities(samples, clusters, [blocks[n] for n in names], observed,
                                     noise_w, metric, one_se=rule == "cv1se")
        intensity.update(zip(names, found, strict=True))
    used = {}
    for name, rule in rules:
        if name in intensity:
            shrinkage = intensity[name]
        elif rule == "auto":
            shrinkage = cluster_cross_intensity(samples, clusters, blocks[name])
        else:
            shrinkage = rule
        used[name] = float(shrinkage)
        if shrinkage > 0:
            cov = shrink_cross_block(cov, blocks[name], shrinkage)
    return cov, used


@dataclass
class TrainingReport:
    """What ``fit`` did: counts, residuals, timing."""

    n_recordings: int = 0
    n_cycles_used: int = 0
    n_cycles_rejected: int = 0
    rejected_by_reason: dict[str, int] = field(default_factory=dict)
    residual_rms: dict[str, float] = field(default_factory=dict)
    shrinkage: float = 0.0
    control_cross_shrinkage: dict[str, float] = field(default_factory=dict)
    latent_cross_shrinkage: dict[str, float] = field(default_factory=dict)
    """The other latent channels' cross-covariance shrinkage (``[model]
    latent_cross_shrinkage``; empty when it is 0)."""
    cadence_prior: bool = False
    """Whether the prior follows the cadence (``[model] cadence_prior`` on and the training
    cycles' durations spread enough; :mod:`pip_model.cadence_prior`)."""
    cadence_covariance_blend: float | None = None
    """With the cadence prior and ``[model] cadence_covariance`` other than "pooled": the
    prior covariance's blend ``g`` (0 = about the cadence line, 1 = pooled;
    :mod:`pip_model.cadence_covariance`)."""
    persons: int = 0
    """Persons (or inferred groups of recordings) the cross-shrinkage rule held out in turn."""
    persons_source: str = ""
    """Where they came from: "given", "metadata", "inferred" (groups of similar recordings;
    "inferred: no groups found, one person per recording" when none formed) or "cycle sources"."""
    mean_cycle_duration_s: float = 0.0
    fit_time_s: float = 0.0
    alignment_time_s: float = 0.0

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return dict(self.__dict__)

    def format(self) -> str:
        """Short human-readable report."""
        lines = [
            f"recordings: {self.n_recordings}",
            f"cycles used: {self.n_cycles_used}, rejected: {self.n_cycles_rejected}"
            + (f" ({self.rejected_by_reason})" if self.rejected_by_reason else ""),
            f"mean cycle duration: {self.mean_cycle_duration_s:.3f} s",
            f"covariance shrinkage: {self.shrinkage:.3f}",
            "command cross-covariance shrinkage: "
            + (", ".join(f"{k} {v:.3f}" for k, v in self.control_cross_shrinkage.items())
               or "none")
            + (f" (over {self.persons} persons, {self.persons_source})"
               if self.persons_source else ""),
            *(["latent cross-covariance shrinkage: "
               + ", ".join(f"{k} {v:.3f}" for k, v in self.latent_cross_shrinkage.items())]
              if self.latent_cross_shrinkage else []),
            f"prior mean follows the cadence: {'yes' if self.cadence_prior else 'no'}"
            + ("" if self.cadence_covariance_blend is None else
               f"; covariance {1 - self.cadence_covariance_blend:g} about the cadence line + "
               f"{self.cadence_covariance_blend:g} pooled"),
            "fit residual (RMS) per channel:",
        ]
        lines += [f"  {k:28s} {v:10.4g}" for k, v in self.residual_rms.items()]
        lines.append(
            f"time: {self.fit_time_s:.2f} s (of which DTW alignment {self.alignment_time_s:.2f} s)"
        )
        return "\n".join(lines)


class PeriodicInteractionPrimitive:
    """A probabilistic model of one gait cycle over all channels (observed + latent).

    Parameters
    ----------
    config : PIPConfig

    Attributes (after ``fit`` or ``load``)
    ---------------------------------------
    basis_ : VonMisesBasis
    weight_mean_ : ndarray, shape (n_channels * n_basis,)
    weight_cov_ : ndarray, shape (n_channels * n_basis, n_channels * n_basis)
        Pooled over every training cycle (speeds and persons), or with the cadence prior the
        one ``[model] cadence_covariance`` chose (about the cadence line, or a blend).
    cadence_prior_ : CadencePrior or None
        The prior mean's regression on the log stride duration, which the online estimator
        follows (``[model] cadence_prior``).
    unknown_cadence_ : UnknownCadence or None
        With a covariance that leaves part of the cadences' spread out (about the cadence line,
        or a blend): the prior before a person's stride is measured
        (:mod:`pip_model.unknown_cadence`).
    noise_var_ : ndarray, shape (n_channels,)
        Per-channel observation noise variance (from the fit residual).
    lookup_ : PhaseLookupTable
    fallback_lookup_ : PhaseLookupTable or None
        The ``phase_fallback`` pair's table over the same aligned phases (None without one).
    mean_cycle_duration_s_ : float
    phase_rate_range_pct_per_s_ : ndarray, shape (2,)
    sample_period_s_ : float
        Median sample period of the training recordings whose cycles are used (``fit``
        refuses recordings of different rates), or of the cycles (``fit_cycles``).
    report_ : TrainingReport
    """

    def __init__(self, config: PIPConfig):
        if not isinstance(config, PIPConfig):
            raise PIPValueError(f"config: expected a PIPConfig, got {type(config).__name__}")
        self.config = config

    # -- names -----------------------------------------------------------------------------
    @property
    def channel_names(self) -> tuple[str, ...]:
        """All channels, observed first then latent."""
        return self.config.channel_names

    @property
    def observed_names(self) -> tuple[str, ...]:
        """Sensor channels, in the order ``step`` expects them."""
        return self.config.observed

    @property
    def latent_names(self) -> tuple[str, ...]:
        """Inferred channels."""
        return self.config.latent

    @property
    def control_names(self) -> tuple[str, ...]:
        """Command channels (among the latent ones)."""
        return self.config.control

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return len(self.channel_names)

    @property
    def is_fitted(self) -> bool:
        """Whether the model has been fitted or loaded."""
        return hasattr(self, "weight_mean_")

    def _check_fitted(self) -> None:
        if not self.is_fitted:
            raise NotFittedError(
                "PeriodicInteractionPrimitive: not fitted; call fit() or load() first"
            )

    @property
    def mean_stride_duration_s(self) -> float:
        """Mean duration of a training cycle."""
        self._check_fitted()
        return self.mean_cycle_duration_s_

    # -- fitting ---------------------------------------------------------------------------
    def fit(
        self, recordings: list[Recording], groups: list | None = None
    ) -> PeriodicInteractionPrimitive:
        """Learn the weight distribution, noise and phase lookup from recordings.

        Parameters
        ----------
        recordings : list of Recording
            Each must contain every configured channel.
        groups : list, optional
            One label per recording: the person it is of (used by ``control_cross_shrinkage
            = "cv1se"``, ``"cv"`` and ``"auto"``). Default: the walker's
            ``metadata["subject"]["subject_id"]`` when every recording has one, else groups
            of similar recordings (:func:`pip_model.persons.infer_persons`).
        """
        t0 = time.perf_counter()
        cfg = self.config
        if not recordings:
            raise PIPValueError("fit: no recordings given")
        for rec in recordings:
            missing = [c for c in cfg.channel_names if c not in rec.channel_names]
            if missing:
                raise PIPValueError(
                    f"recording {rec.source or '?'} lacks channels {missing}; "
                    f"it has {list(rec.channel_names)}"
                )
        source = "given"
        if groups is None:
            groups, source = recording_groups(recordings), "metadata"
        elif len(groups) != len(recordings):
            raise PIPValueError(
                f"groups: expected one label per recording ({len(recordings)}), got {len(groups)}"
            )
        if groups is None:  # each cycle carries its recording's index, to be grouped later
            groups, source = list(range(len(recordings))), "inferred"
        cycle_set, used = CycleSet(), []
        for rec, group in zip(recordings, groups, strict=True):
            n_before = len(cycle_set.cycles)
            segment_recording(rec, cfg.channel_names, cfg.cycles, cycle_set, group)
            if len(cycle_set.cycles) > n_before and rec.n_samples > 1:
                used.append(rec)
        check_sample_rates(used)
        self._fit_cycles(cycle_set, t0, n_recordings=len(recordings), persons_source=source)
        # The online update period: from the recordings whose cycles the model learnt (one
        # whose cycles were all rejected, its time in ms say, must not set it).
        periods = np.concatenate([np.diff(r.time_s) for r in used])
        self.sample_period_s_ = float(np.median(periods))
        return self

    def fit_cycles(self, cycle_set: CycleSet) -> PeriodicInteractionPrimitive:
        """Fit on already segmented cycles (channels in ``channel_names`` order)."""
        self._fit_cycles(cycle_set, time.perf_counter(), n_recordings=0,
                         persons_source="cycle sources")
        return self

    def _cadence_covariance(self, cycles, weights, durations, slope, clusters, basis,
                            noise_var, samples_per_cycle, pooled_cov, cross_used):
        """The prior covariance with the cadence prior: ``(1 - g)`` about the cadence line plus
        ``g`` pooled, both cross-shrunk alike; ``g`` 0 ("residual") or cross-validated ("cv").

        Returns
        -------
        cov : ndarray, shape (n_weights, n_weights)
        blend : float
            The ``g`` used.
        unknown : UnknownCadence or None
            The prior before a person's stride is measured: ``cov`` with the part of the
            cadences' spread it leaves out (all of it about the line; None when pooled).
        """
        cfg = self.config
        blocks = _blocks_of(cfg, self.channel_names, cfg.control)
        intensities = [cross_used[name] for name in cfg.control]
        # Every channel the fit shrank, the other latent ones too (the blend is judged on the
        # control channels alone, whose predictions those do not change).
        shrunk = list(cross_used)
        all_blocks = _blocks_of(cfg, self.channel_names, shrunk)
        all_intensities = [cross_used[name] for name in shrunk]
        x = np.log(durations)
        resid = cross_shrunk(residual_covariance(weights, x), all_blocks, all_intensities)
        if cfg.cadence_covariance == "residual":
            g = 0.0
        elif not blocks:  # nothing to predict: no evidence against the pooled covariance
            g = 1.0
        else:
            if clusters is None:
                clusters = _cycle_persons(cycles)
            noise_w, metric = _cv_noise_and_metric(basis, noise_var, len(cfg.observed),
                                                   samples_per_cycle)
            g, _ = cv_blend(weights, x, clusters, blocks, intensities,
                            slice(0, len(cfg.observed) * cfg.n_basis), noise_w, metric)
        cov = (1.0 - g) * resid + g * pooled_cov
        unknown = None
        if g < 1.0:
            unknown = unknown_cadence_prior(cov, slope, (1.0 - g) * float(np.var(x)),
                                            all_blocks, all_intensities)
        return cov, float(g), unknown

    def _fit_cycles(
        self, cycle_set: CycleSet, t0: float, n_recordings: int, persons_source: str
    ) -> None:
        cfg = self.config
        cycles: list[Cycle] = cycle_set.cycles
        n_w = self.n_channels * cfg.n_basis
        if len(cycles) < 3:
            raise PIPValueError(
                f"fit: only {len(cycles)} usable gait cycles (rejected: "
                f"{dict(cycle_set.rejected)}); need at least 3"
            )
        basis = VonMisesBasis(cfg.n_basis, cfg.kappa)
        ia, iv = (self.channel_names.index(c) for c in cfg.phase)
        t_align = time.perf_counter()
        phases, _ = align_cycles(
            [c.values[:, ia] for c in cycles],
            [c.values[:, iv] for c in cycles],
            [c.duration_s for c in cycles],
            basis,
            cfg.alignment,
        )
        alignment_time = time.perf_counter() - t_align
        weights = np.empty((len(cycles), n_w))
        res_sum = np.zeros(self.n_channels)
        res_count = np.zeros(self.n_channels)
        for k, (cyc, ph) in enumerate(zip(cycles, phases, strict=True)):
            w, r = fit_weights(basis, ph, cyc.values, cfg.ridge)
            weights[k] = w.ravel()
            res_sum += r
            res_count += np.isfinite(cyc.values).sum(axis=0)
        all_values = np.vstack([c.values for c in cycles])
        # Non-finite samples (NaN, +-inf) are missing data, here as in the cycle checks, the
        # weight fit, the lookup and the observed limits.
        channel_var = np.nanvar(np.where(np.isfinite(all_values), all_values, np.nan), axis=0)
        noise_var = np.maximum(
            res_sum / np.maximum(res_count, 1), NOISE_FLOOR_FRACTION * channel_var
        )
        noise_var = np.maximum(noise_var, 1e-12)
        mean, cov, lam = shrunk_covariance(weights)
        if (cfg.control_cross_shrinkage in PERSON_CROSS_RULES
                or cfg.latent_cross_shrinkage in PERSON_CROSS_RULES):
            if persons_source == "inferred":
                clusters = _inferred_persons(cycles, weights, len(cfg.observed) * cfg.n_basis)
                if len(set(clusters)) == len({c.group for c in cycles}):
                    persons_source = "inferred: no groups found, one person per recording"
            else:
                clusters = _cycle_persons(cycles)
            cross_persons = len(set(clusters))
        else:
            clusters, cross_persons, persons_source = None, 0, ""
        cov, cross_used = _shrink_control_blocks(
            cfg, self.channel_names, basis, noise_var, res_count.max() / len(cycles), weights,
            clusters, cov)
        durations = np.array([c.duration_s for c in cycles])
        cadence = fit_cadence_regression(weights, durations) if cfg.cadence_prior else None
        blend = unknown = None
        if cadence is not None and cfg.cadence_covariance != "pooled":
            cov, blend, unknown = self._cadence_covariance(
                cycles, weights, durations, cadence.slope, clusters, basis, noise_var,
                res_count.max() / len(cycles), cov, cross_used)
        all_phase = np.concatenate(phases)
        lookup = PhaseLookupTable(*cfg.lookup_shape).fit(
            all_values[:, ia], all_values[:, iv], all_phase
        )
        fallback = None
        if cfg.phase_fallback:
            ja, jv = (self.channel_names.index(c) for c in cfg.phase_fallback)
            fallback = PhaseLookupTable(*cfg.lookup_shape).fit(
                all_values[:, ja], all_values[:, jv], all_phase
            )
        self.basis_ = basis
        self.weight_mean_ = mean
        self.weight_cov_ = cov
        self.cadence_prior_ = cadence
        self.unknown_cadence_ = unknown
        self.noise_var_ = noise_var
        self.lookup_ = lookup
        self.fallback_lookup_ = fallback
        self.mean_cycle_duration_s_ = float(durations.mean())
        self.phase_rate_range_pct_per_s_ = PHASE_PERIOD_PCT / np.array(
            [durations.max(), durations.min()]
        )
        self.observed_limits_ = observed_limits(all_values[:, : len(cfg.observed)])
        self.report_ = TrainingReport(
            n_recordings=n_recordings,
            n_cycles_used=len(cycles),
            n_cycles_rejected=cycle_set.n_rejected,
            rejected_by_reason=dict(cycle_set.rejected),
            residual_rms={
                n: float(np.sqrt(res_sum[i] / max(res_count[i], 1)))
                for i, n in enumerate(self.channel_names)
            },
            shrinkage=lam,
            control_cross_shrinkage={k: v for k, v in cross_used.items() if k in cfg.control},
            latent_cross_shrinkage={k: v for k, v in cross_used.items()
                                    if k not in cfg.control},
            cadence_prior=cadence is not None,
            cadence_covariance_blend=blend,
            persons=cross_persons,
            persons_source=persons_source,
            mean_cycle_duration_s=self.mean_cycle_duration_s_,
            fit_time_s=time.perf_counter() - t0,
            alignment_time_s=alignment_time,
        )
        self.training_phases_ = phases
        self.sample_period_s_ = float(
            np.median(np.concatenate([np.diff(c.time_s) for c in cycles]))
        )

    # -- prediction ------------------------------------------------------------------------
    def predict_mean_trajectory(self, channel: str, n_points: int = 100) -> np.ndarray:
        """Prior mean of one channel over 0..100 % (endpoint excluded), shape (n_points,)."""
        self._check_fitted()
        c = self.channel_names.index(channel) if channel in self.channel_names else None
        if c is None:
            raise PIPValueError(f"channel {channel!r} not in model; channels: {self.channel_names}")
        phase = np.linspace(0.0, PHASE_PERIOD_PCT, n_points, endpoint=False)
        b = self.config.n_basis
        return self.basis_.values(phase) @ self.weight_mean_[c * b : (c + 1) * b]

    def predict_prior(self, n_points: int = 100) -> tuple[np.ndarray, np.ndarray]:
        """Prior mean and SD of every channel over the cycle.

        Returns
        -------
        mean, sd : ndarray, shape (n_points, n_channels)
        """
        self._check_fitted()
        from pip_model.online import trajectory_bands

        return trajectory_bands(
            self.basis_, self.weight_mean_, self.weight_cov_, self.noise_var_, n_points
        )

    def start_estimator(
        self,
        sample_period_s: float = 0.01,
        lookahead_s: float = 0.0,
        noise_scale: float = 1.0,
        **options,
    ) -> OnlineEstimator:
        """A fresh online estimator (see :class:`pip_model.online.OnlineEstimator`)."""
        self._check_fitted()
        return OnlineEstimator(
            self,
            sample_period_s=sample_period_s,
            lookahead_s=lookahead_s,
            noise_scale=noise_scale,
            **options,
        )

    # -- files -----------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the versioned ``.npz`` model file (no pickle)."""
        self._check_fitted()
        from pip_model.model_file import save_model

        return save_model(self, path)

    @classmethod
    def load(cls, path: str | Path) -> PeriodicInteractionPrimitive:
        """Read a model file written by :meth:`save`; never unpickles."""
        from pip_model.model_file import load_model

        return load_model(path)
