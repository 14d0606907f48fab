"""PIP configuration: channels and roles (required) plus documented defaults for the rest."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from pip_model.alignment import AlignmentConfig
from pip_model.checks import check_integer, check_number, is_integer
from pip_model.cycles import CycleConfig
from pip_model.delayed_inputs import MAX_LAG_S
from pip_model.errors import PIPFileError, PIPValueError
from pip_model.phase import PhaseTrackerConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CV_CROSS_RULES = ("cv", "cv1se")
"""``control_cross_shrinkage`` rules that cross-validate over the persons."""
PERSON_CROSS_RULES = (*CV_CROSS_RULES, "auto")
"""``control_cross_shrinkage`` rules that need the person of each recording."""
CADENCE_COVARIANCES = ("pooled", "residual", "cv")
"""Values of ``[model] cadence_covariance`` (see :class:`PIPConfig`)."""
MAX_N_BASIS = 100
"""Largest ``[model] n_basis``: the weight covariance has ``(n_channels * n_basis)**2``
entries (the paper uses 10-15; 20 fits the walker's push-off better)."""
MAX_LOOKUP_SIZE = 300
"""Largest size of each ``[model] lookup_shape`` axis: the fit queries 128 neighbours for every
cell, so its memory grows as E x F x 128 (about 0.5 GB at 300 x 300; the default is 100 x 100)."""


def _channel_table(value, key: str, what: str, valid, expected: str
                   ) -> tuple[tuple[str, float], ...]:
    """A TOML table of channel = number (or its pairs) as sorted ``(name, value)`` pairs, each
    value checked by ``valid`` (PIPValueError naming ``key`` and ``expected`` otherwise)."""
    items = value.items() if isinstance(value, dict) else value
    try:
        pairs = tuple(sorted((str(k), v) for k, v in items))
    except (TypeError, ValueError):
        raise PIPValueError(f"{key}: expected a table of channel = {what}, got "
                            f"{value!r}") from None
    for name, v in pairs:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not valid(v):
            raise PIPValueError(f"{key}.{name}: expected {expected}, got {v!r}")
    return tuple((k, float(v)) for k, v in pairs)


@dataclass(frozen=True)
class FilterConfig:
    """Online filter settings.

    Parameters
    ----------
    forgetting_tau_s : float
        Time constant (s) with which the weight posterior relaxes toward the prior between
        updates (an Ornstein-Uhlenbeck process noise whose stationary law is the prior); 0 turns
        forgetting off. Chosen by measurement, see README "Carrying the posterior across cycles".
    forgetting_interval_s : float
        How often the relaxation is applied (it is exact for any interval).
    distance_inflation : float
        Observation noise is multiplied by ``1 + distance_inflation * d**2``, ``d`` the lookup's
        distance (training SDs) to the nearest training sample.
    gate_sigma : float
        An observed value whose innovation exceeds this many predicted SDs is treated as missing,
        and implausible phase sensors are not looked up for up to one stride (0 turns gating
        off; measured in README "Choices made by measurement").
    noise_scale : float
        Multiplies the learned observation noise (> 0). The learned noise is the residual of
        each cycle's basis fit; it leaves out how far a new person's cycle is from the model,
        which a scale above 1 stands for (measured in the closed loop, README).
    acquisition_noise_scale : float
        Further multiplies the observation noise (>= 1) while the phase rests on the lookup
        alone: after a (re)start, for up to 1.5 strides, until a heel strike anchors it. The
        lookup is ambiguous where stance and late swing overlap, and conditioning the weights
        on the wrong part of the cycle swings the command (on the demo's start: 30 deg of
        plantarflexion in stance); the estimate stays near the prior until the phase is sure.
    channel_noise_scale : dict of str to float
        Further multiplies single observed channels' noise (> 0; others 1). Each sample's
        residuals are treated as independent, but an angular velocity is the derivative of an
        angle that is observed too, and its residual is as smooth as the angle's: without a
        scale the filter counts the same deviation twice (measured in README "Choices made by
        measurement"). Given as a TOML inline table; kept as sorted ``(name, scale)`` pairs.
    frozen_input_s : float
        An observed value that stays bit-identical for longer than this (s) is treated as
        missing until it changes (0 turns the check off): a sensor or a bus frame stuck at its
        last value. Live sensors are never bit-identical that long (their noise changes the
        value every sample; must exceed the slowest sensor's sample period), while a value at or
        beyond the channel's training range (an unloaded insole at its clip level) is exempt.
        Measured in README "The sensor-fault campaign".
    delayed_input_s : float
        A channel whose timing, relative to the other channels, moves later by at least this
        much (s) and stays there is treated as missing until it recovers (0 turns the check
        off): a sensor or link that has started to deliver late. A change-point test on each
        channel's best-fitting lag against the prior's curves at the running phase (see
        :mod:`pip_model.delayed_inputs`). Measured in README "The sensor-fault campaign".
    delayed_input_bound_s : dict of str to float
        Channels whose lag relative to the other channels is also bounded (s, in (0, 0.15]):
        beyond the bound the channel is treated as missing, also when it was late from the
        start, which the change-point test cannot see. For channels whose relative lag varies
        little between people (the insoles and the shank on the walker; not the thigh). Given
        as a TOML inline table; kept as sorted ``(name, bound)`` pairs. Off with
        ``delayed_input_s = 0``.
    """

    forgetting_tau_s: float = 0.2
    forgetting_interval_s: float = 0.05
    distance_inflation: float = 25.0
    gate_sigma: float = 5.0
    noise_scale: float = 1.0
    acquisition_noise_scale: float = 100.0
    channel_noise_scale: tuple[tuple[str, float], ...] = ()
    frozen_input_s: float = 0.1
    delayed_input_s: float = 0.03
    delayed_input_bound_s: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "channel_noise_scale", _channel_table(
            self.channel_noise_scale, "channel_noise_scale", "scale",
            lambda v: math.isfinite(v) and v > 0, "a finite value > 0"))
        object.__setattr__(self, "delayed_input_bound_s", _channel_table(
            self.delayed_input_bound_s, "delayed_input_bound_s", "bound (s)",
            lambda v: math.isfinite(v) and 0 < v <= MAX_LAG_S, f"a value in (0, {MAX_LAG_S:g}] s"))
        check_number("forgetting_tau_s", self.forgetting_tau_s, 0.0, unit="s", note="0 = off")
        check_number("forgetting_interval_s", self.forgetting_interval_s, 0.0, low_open=True,
                     unit="s")
        check_number("distance_inflation", self.distance_inflation, 0.0)
        check_number("gate_sigma", self.gate_sigma, 0.0, note="0 = off")
        check_number("noise_scale", self.noise_scale, 0.0, low_open=True)
        check_number("frozen_input_s", self.frozen_input_s, 0.0, unit="s", note="0 = off")
        check_number("delayed_input_s", self.delayed_input_s, 0.0, MAX_LAG_S, unit="s",
                     note="0 = off; the lags tried end there")
        check_number("acquisition_noise_scale", self.acquisition_noise_scale, 1.0)


@dataclass(frozen=True)
class PIPConfig:
    """Everything that defines a PIP before it sees data.

    Parameters
    ----------
    observed : tuple of str
        Sensor channels (inputs at run time).
    latent : tuple of str
        Channels never observed at run time (biomechanics); inferred.
    control : tuple of str
        The one channel (among ``latent``) that becomes the prosthesis command (exactly one:
        the controller FMU plays back one command).
    phase : tuple of str
        Two different observed channels, an angle and its angular velocity, that drive the
        phase lookup.
    phase_fallback : tuple of str
        Two other observed channels (an angle and its angular velocity; empty = none) with a
        phase lookup of their own, which the tracker uses while the ``phase`` pair is missing,
        frozen or late (not while the gate holds it out as implausible): without heel strikes
        the phase would otherwise run on at its last rate (or, with the pair dead at power-up,
        never start).
    n_basis : int
        Von Mises functions per channel, in [2, :data:`MAX_N_BASIS`] (paper: 10-15; 20 fits
        the walker's ankle push-off better but costs 2x per step).
    kappa : float or None
        Basis concentration (finite, > 0); None gives the documented default of
        :mod:`pip_model.basis`.
    ridge : float
        Ridge penalty of the per-cycle weight fit (relative to the Gram diagonal; finite,
        >= 0).
    lookup_shape : tuple of int
        The E x F phase lookup grid, each an integer in [2, :data:`MAX_LOOKUP_SIZE`].
    control_cross_shrinkage : float or {"cv", "cv1se", "auto"}
        In [0, 1]: further shrinks the covariance between each control channel's weights and
        every other channel's weights toward zero, by this fraction (a convex combination with
        the block-diagonal, so the covariance stays positive definite). The weight covariance's
        own shrinkage treats every training cycle as independent, but the between-person part
        of the command's cross-covariance rests on as many people as were recorded (20 for the
        demo): spurious correlations with the sensors then move the command where the sensors
        carry nothing about it (swing, push-off). Measured in README "Choices made by
        measurement". ``"cv"`` (``configs/pip.toml``): the intensity that minimises the
        command's leave-one-person-out prediction error, in closed form
        (:func:`pip_model.weights.cv_cross_intensities`). ``"cv1se"``: that minimum moved
        toward more shrinkage by the paired one-standard-error rule over the folds (far with
        few people, whose folds disagree; little with many). ``"auto"``: the Schaefer-Strimmer
        intensity of that block with the training cycles clustered by person
        (:func:`pip_model.weights.cluster_cross_intensity`). All three need the persons: the
        ``groups`` of :meth:`PeriodicInteractionPrimitive.fit`.
    latent_cross_shrinkage : float or {"cv", "cv1se", "auto"}
        The same for each latent channel that is not a control channel (the biomechanics the
        estimator predicts beside the command), each with an intensity of its own; 0 (the
        default, as before it existed) leaves them as estimated. Their cross-covariances with
        the sensors carry over to a new person even less than the command's: ``"cv"``
        (``configs/pip.toml``) takes 0.71-0.86 for the demo's moments and forces and 0 for the
        knee angle, and their predicted SDs then cover the errors as they should (README,
        "How honest the uncertainty is"). The command and the phase are not affected.
    cadence_prior : bool
        Let the prior mean of the weights follow the tracked cadence (the regression of the
        training cycles' weights on their log stride duration; :mod:`pip_model.cadence_prior`)
        instead of staying at the mean of every speed. ``configs/pip.toml`` turns it on; off by
        default, as model files written before it have none.
    cadence_covariance : {"pooled", "residual", "cv"}
        The prior covariance with the cadence prior (:mod:`pip_model.cadence_covariance`): the
        pooled one (the default, as before it existed), the one about the cadence line, or
        their blend chosen by leave-persons-out cross-validation (``configs/pip.toml``; it
        needs the persons, as ``control_cross_shrinkage = "cv"`` does). Anything but
        ``"pooled"`` needs ``cadence_prior``.
    """

    observed: tuple[str, ...]
    latent: tuple[str, ...]
    control: tuple[str, ...]
    phase: tuple[str, str]
    phase_fallback: tuple[str, ...] = ()
    n_basis: int = 15
    kappa: float | None = None
    ridge: float = 1e-6
    lookup_shape: tuple[int, int] = (100, 100)
    control_cross_shrinkage: float | str = 0.0
    latent_cross_shrinkage: float | str = 0.0
    cadence_prior: bool = False
    cadence_covariance: str = "pooled"
    cycles: CycleConfig = field(default_factory=CycleConfig)
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    tracker: PhaseTrackerConfig = field(default_factory=PhaseTrackerConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        for name in ("observed", "latent", "control", "phase", "phase_fallback"):
            value = getattr(self, name)
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                raise PIPValueError(f"channels.{name}: expected a list of names, got {value!r}")
            object.__setattr__(self, name, tuple(value))
        if not self.observed:
            raise PIPValueError("channels.observed: expected at least one channel, got none")
        both = set(self.observed) & set(self.latent)
        if both:
            raise PIPValueError(f"channels: {sorted(both)} are both observed and latent")
        for group in ("observed", "latent"):
            names = getattr(self, group)
            if len(set(names)) != len(names):
                raise PIPValueError(f"channels.{group}: duplicate names in {names}")
        # The controller FMU plays back one command (fmu_src: control_names[0]).
        if len(self.control) != 1 or self.control[0] not in self.latent:
            raise PIPValueError(
                f"channels.control: expected exactly one latent channel (the prosthesis "
                f"command), got {list(self.control)}; latent is {list(self.latent)}"
            )
        if (len(self.phase) != 2 or any(p not in self.observed for p in self.phase)
                or self.phase[0] == self.phase[1]):
            raise PIPValueError(
                f"channels.phase: expected two different observed channels (angle, angular "
                f"velocity), got {self.phase}"
            )
        fallback = self.phase_fallback
        if fallback and (len(fallback) != 2 or any(p not in self.observed for p in fallback)
                         or set(fallback) & set(self.phase) or fallback[0] == fallback[1]):
            raise PIPValueError(
                f"channels.phase_fallback: expected two different observed channels (angle, "
                f"angular velocity) other than channels.phase, or none, got {list(fallback)}"
            )
        check_integer("n_basis", self.n_basis, 2, MAX_N_BASIS)
        if self.kappa is not None:
            check_number("kappa", self.kappa, 0.0, low_open=True, note="or unset for the default")
        check_number("ridge", self.ridge, 0.0)
        shape = self.lookup_shape
        if not (isinstance(shape, (list, tuple)) and len(shape) == 2
                and all(is_integer(s) and 2 <= s <= MAX_LOOKUP_SIZE for s in shape)):
            raise PIPValueError(f"lookup_shape: expected two integers in [2, {MAX_LOOKUP_SIZE}], "
                                f"got {shape!r}")
        object.__setattr__(self, "lookup_shape", tuple(int(s) for s in shape))
        if not isinstance(self.cadence_prior, bool):
            raise PIPValueError(
                f"cadence_prior: expected true or false, got {self.cadence_prior!r}"
            )
        if self.cadence_covariance not in CADENCE_COVARIANCES:
            raise PIPValueError(
                f"cadence_covariance: expected one of {list(CADENCE_COVARIANCES)}, got "
                f"{self.cadence_covariance!r}"
            )
        if self.cadence_covariance != "pooled" and not self.cadence_prior:
            raise PIPValueError(
                f"cadence_covariance = {self.cadence_covariance!r} needs cadence_prior = true"
            )
        for key in ("channel_noise_scale", "delayed_input_bound_s"):
            unknown = [k for k, _ in getattr(self.filter, key) if k not in self.observed]
            if unknown:
                raise PIPValueError(f"[filter] {key}: {unknown} are not observed channels; "
                                    f"observed: {list(self.observed)}")
        for key in ("control_cross_shrinkage", "latent_cross_shrinkage"):
            c = getattr(self, key)
            if c in PERSON_CROSS_RULES:
                continue
            if not (isinstance(c, (int, float)) and not isinstance(c, bool)
                    and math.isfinite(c) and 0.0 <= c <= 1.0):
                raise PIPValueError(f"{key}: expected a value in [0, 1] or one of "
                                    f"{list(PERSON_CROSS_RULES)}, got {c!r}")
            object.__setattr__(self, key, float(c))

    @property
    def channel_names(self) -> tuple[str, ...]:
        """All channels, observed first, then latent."""
        return self.observed + self.latent

    def delayed_input_bounds(self) -> np.ndarray:
        """``[filter] delayed_input_bound_s`` per observed channel, shape (n_observed,), inf
        where unset."""
        bounds = dict(self.filter.delayed_input_bound_s)
        return np.array([bounds.get(name, math.inf) for name in self.observed])

    def channel_noise_factors(self) -> np.ndarray:
        """``[filter] channel_noise_scale`` per channel, shape (n_channels,), 1 where unset."""
        scales = dict(self.filter.channel_noise_scale)
        return np.array([scales.get(name, 1.0) for name in self.channel_names])

    @classmethod
    def from_toml(cls, path: str | Path) -> PIPConfig:
        """Read a TOML config; only ``[channels]`` is required."""
        path = Path(path)
        if not path.is_file():
            raise PIPFileError(f"config not found: {path}")
        try:
            doc = tomllib.loads(path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise PIPFileError(f"{path}: not valid TOML: {exc}") from None
        try:
            return cls.from_dict(doc)
        except PIPValueError as exc:
            raise PIPValueError(f"{path}: {exc}") from None

    @classmethod
    def from_dict(cls, doc: dict) -> PIPConfig:
        """Build from a parsed TOML document (sections as in the README)."""
        known = {"channels", "model", "cycles", "alignment", "tracker", "filter"}
        unknown = set(doc) - known
        if unknown:
            raise PIPValueError(f"unknown sections {sorted(unknown)}; known: {sorted(known)}")
        ch = doc.get("channels")
        if not isinstance(ch, dict):
            raise PIPValueError("missing [channels] section")
        for key in ("observed", "phase"):
            if key not in ch:
                raise PIPValueError(f"[channels]: missing {key!r}")
        channel_keys = {"observed", "latent", "control", "phase", "phase_fallback"}
        bad = set(ch) - channel_keys
        if bad:
            raise PIPValueError(
                f"[channels]: unknown keys {sorted(bad)}; known: {sorted(channel_keys)}"
            )
        for section in known - {"channels"}:
            if not isinstance(doc.get(section, {}), dict):
                raise PIPValueError(f"[{section}]: expected a table, got {doc[section]!r}")
        model = dict(doc.get("model", {}))
        model_keys = {"n_basis", "kappa", "ridge", "lookup_shape", "control_cross_shrinkage",
                      "latent_cross_shrinkage", "cadence_prior", "cadence_covariance"}
        bad = set(model) - model_keys
        if bad:
            raise PIPValueError(f"[model]: unknown keys {sorted(bad)}; known: {sorted(model_keys)}")
        sub = {}
        for section, klass in (
            ("cycles", CycleConfig),
            ("alignment", AlignmentConfig),
            ("tracker", PhaseTrackerConfig),
            ("filter", FilterConfig),
        ):
            values = dict(doc.get(section, {}))
            names = {f.name for f in fields(klass)}
            bad = set(values) - names
            if bad:
                raise PIPValueError(
                    f"[{section}]: unknown keys {sorted(bad)}; known: {sorted(names)}"
                )
            try:
                sub[section] = klass(**values)
            except PIPValueError as exc:
                raise PIPValueError(f"[{section}] {exc}") from None
        config = cls(
            # As given: a bare string must fail validation, not become a tuple of letters.
            observed=ch["observed"],
            latent=ch.get("latent", ()),
            control=ch.get("control", ()),
            phase=ch["phase"],
            phase_fallback=ch.get("phase_fallback", ()),
            **model,
            **sub,
        )
        config._check_named_channels()
        return config

    def _check_named_channels(self) -> None:
        """A ``[cycles] event_channel`` or ``[tracker] toe_off_channel`` changed from its
        default must name a channel of the config (a misspelling would silently turn heel
        strikes or toe-off off); the defaults may be absent (the feature is then off)."""
        for section, key, names in (
            ("cycles", "event_channel", self.channel_names),
            ("tracker", "toe_off_channel", self.observed),
        ):
            value = getattr(getattr(self, section), key)
            default = next(f.default for f in fields(getattr(self, section)) if f.name == key)
            if value != default and value not in names:
                kind = "an observed" if names is self.observed else "a"
                raise PIPValueError(f"[{section}] {key}: expected {kind} channel of the config, "
                                    f"got {value!r}; channels: {list(names)}")

    def to_dict(self) -> dict:
        """JSON/TOML-ready representation (the inverse of :meth:`from_dict`)."""
        from dataclasses import asdict

        d = asdict(self)
        out = {
            "channels": {k: list(d.pop(k))
                         for k in ("observed", "latent", "control", "phase", "phase_fallback")},
            "model": {k: d.pop(k) for k in ("n_basis", "kappa", "ridge", "lookup_shape",
                                             "control_cross_shrinkage",
                                             "latent_cross_shrinkage", "cadence_prior",
                                             "cadence_covariance")},
        }
        out["model"]["lookup_shape"] = list(out["model"]["lookup_shape"])
        if out["model"]["kappa"] is None:
            del out["model"]["kappa"]
        for section in ("cycles", "alignment", "tracker", "filter"):
            values = d.pop(section)
            if "feature_weights" in values:
                values["feature_weights"] = list(values["feature_weights"])
            for key in ("channel_noise_scale", "delayed_input_bound_s"):
                if key in values:
                    values[key] = dict(values[key])
            out[section] = values
        return out
