"""FMU script: the PIP ankle controller (pythonfmu; copied into the FMU, never imported).

The trained model travels inside the FMU as ``resources/pip_controller_model.npz``. The
variable list (one input per observed channel, ``<latent>_est`` / ``<latent>_sd`` per latent
channel) is generated from that file when the class is instantiated; pythonfmu's build-time
instantiation sees the same resource, so the model description always matches the model.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from fmu_src.runtime import (
    COMMUNICATION_STEP_S,
    CONTROLLER_STATUS_BITS,
    PIP_STATUS_BITS,
    STATUS_ESTIMATOR_ERROR,
    STATUS_FALLBACK,
    STATUS_INPUT_MISSING,
    STATUS_PHASE_SENSORS_LOST,
    CommandLimitedSlave,
    ParameterRange,
    fallback_weight,
    require_int32,
    substeps,
)
from pip_model.input_screen import FROZEN as _SCREEN_FROZEN
from pip_model.input_screen import MISSING as _SCREEN_MISSING

MODEL_RESOURCE = "pip_controller_model.npz"
_FMU = "PipController"
_PHASE_EXTRAPOLATED = 1  # pip_model.online.Status.PHASE_EXTRAPOLATED
_FROZEN_INPUT = 64  # pip_model.online.Status.FROZEN_INPUT
_PHASE_FALLBACK = 256  # pip_model.online.Status.PHASE_FALLBACK
# The estimator reports phase extrapolation only on its update samples (every training sample
# period); PHASE_SENSORS_LOST is held this long after the last report so it does not flicker.
_PHASE_LOST_HOLD_S = 0.025
SAMPLE_PERIOD_RANGE_S = (1e-5, 0.05)
"""Range of ``sample_period_s`` (s), as the GaitSource's."""
MAX_LOOKAHEAD_S = 1.0
"""Longest ``lookahead_s`` (s): about a stride."""
NOISE_SCALE_RANGE = (1e-3, 1e3)
"""Range of ``noise_scale``."""
MAX_FROZEN_INPUT_S = 10.0
"""Longest ``frozen_input_s`` (s)."""
MAX_SMOOTHING_S = 1.0
"""Longest ``cmd_smoothing_s`` (s)."""
MAX_GATE_SIGMA = 1e3
"""Largest ``gate_sigma`` (innovation SDs)."""
MAX_FALLBACK_SD_DEG = 180.0
"""Largest ``fallback_sd_deg`` (deg)."""
MAX_FORGETTING_TAU_S = 1e6
"""Longest ``forgetting_tau_s`` (s)."""
PLAUSIBLE_SPAN_FACTOR = 2.0
"""An input further than this many training spans outside the channel's training range is
implausible (missing data), whatever ``gate_sigma``."""


def plausible_bounds(limits, n_observed: int) -> np.ndarray:
    """Per-channel bounds of plausible inputs from the model's training range.

    Parameters
    ----------
    limits : ndarray or None, shape (2, n_observed)
        The model's ``observed_limits_`` (lowest and highest training value per channel);
        None for a model file without them.
    n_observed : int

    Returns
    -------
    ndarray, shape (2, n_observed)
        ``[lo - 2 (hi - lo), hi + 2 (hi - lo)]`` per channel; ``-inf``, ``inf`` (no bound) for a
        channel with non-finite limits, or for all without limits.
    """
    bounds = np.vstack([np.full(n_observed, -np.inf), np.full(n_observed, np.inf)])
    if limits is None:
        return bounds
    lim = np.asarray(limits, dtype=float)
    lo, hi = lim[0], lim[1]
    span = hi - lo
    low, high = lo - PLAUSIBLE_SPAN_FACTOR * span, hi + PLAUSIBLE_SPAN_FACTOR * span
    ok = np.isfinite(low) & np.isfinite(high) & (span >= 0.0)
    bounds[0, ok], bounds[1, ok] = low[ok], high[ok]
    return bounds


def _load_model(resources: str | None):
    """Load the embedded model; raise a readable error naming what is wrong."""
    if resources is None:
        raise FileNotFoundError(f"{_FMU}: no resources folder was given to the FMU instance")
    path = Path(resources) / MODEL_RESOURCE
    if not path.is_file():
        raise FileNotFoundError(
            f"{_FMU}: model resource missing: expected {path}, got no such file"
        )
    from pip_model.primitive import PeriodicInteractionPrimitive

    try:
        return PeriodicInteractionPrimitive.load(path)
    except Exception as exc:  # any failure to load is reported, not crashed on
        raise ValueError(
            f"{_FMU}: model resource {path.name} is not a valid PIP model file: {exc}"
        ) from exc


def _status_description() -> str:
    parts = []
    try:
        from pip_model.online import Status

        parts += [f"{int(f.value)}={f.name}" for f in Status if f.name and int(f.value)]
    except (ImportError, TypeError):
        pass
    parts += [f"{v}={k}" for k, v in CONTROLLER_STATUS_BITS.items()]
    parts += [f"{v}={k}" for k, v in PIP_STATUS_BITS.items()]
    return "Status/fault bit field (0 = nominal): " + ", ".join(parts)


class PipController(CommandLimitedSlave):
    """Predictive ankle-angle command from the PIP online estimator."""

    FMU_NAME = _FMU

    author = "pipcosim"
    description = (
        "Periodic Interaction Primitive controller: phase estimate, latent biomechanics with "
        "uncertainty, and a safe (finite, clipped, slew-rate limited) ankle-angle command"
    )
    FMU_STATE_SUPPORTED = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._pip = _load_model(self.resources)
        pip = self._pip
        names = list(pip.channel_names)
        self._obs_names = tuple(pip.observed_names)
        self._lat_names = tuple(pip.latent_names)
        self._lat_idx = np.array([names.index(n) for n in self._lat_names], dtype=np.intp)
        control = pip.control_names[0]
        self._ctrl_idx = names.index(control)
        self._control = control
        phase_ch = tuple(getattr(getattr(pip, "config", None), "phase", ()) or ())
        self._phase_idx = np.array([self._obs_names.index(n) for n in phase_ch
                                    if n in self._obs_names], dtype=np.intp)

        # parameters (fixed: set before exitInitializationMode)
        self.lookahead_s = 0.02
        self.noise_scale = 1.0
        self.sample_period_s = COMMUNICATION_STEP_S
        self.gate_sigma = 5.0
        self.fallback_sd_deg = 10.0
        # 20 ms, measured in the closed loop over 12 unseen subjects: the posterior's small step
        # at each update otherwise heats the motor enough to derate it on harder walks (README).
        self.cmd_smoothing_s = 0.02
        # The model's own memory is the default, so the description shows what it was fitted
        # with.
        self.forgetting_tau_s = float(pip.config.filter.forgetting_tau_s)
        # Off for a model file without the training range the check needs (older builds).
        self.frozen_input_s = (float(pip.config.filter.frozen_input_s)
                               if getattr(pip, "observed_limits_", None) is not None else 0.0)
        self.delayed_input_s = float(pip.config.filter.delayed_input_s)
        self._smooth_deg = math.nan  # state of the command low-pass (deg); NaN = not started
        self._phase_lost_s = -math.inf  # time of the last phase-sensor loss (s)

        self._in = np.full(len(self._obs_names), np.nan)
        # The latest prediction of every channel at the current phase, shape (n_channels,):
        # the estimator's own result arrays (new ones every step), read by the output getters,
        # so a step copies nothing that the host does not read.
        self._mean_ch = np.full(len(names), np.nan)
        self._sd_ch = np.full(len(names), np.nan)
        self._out = np.zeros(2)  # command (deg), phase (%)
        self._step_size_s = math.nan  # the last communication step seen, its samples and
        self._n_samples = 1            # the command low-pass coefficient for it
        self._smooth_a = 0.0
        self._fallback_sd = 0.0
        self._status = 0
        # Frozen-input check on the host's inputs (see _configure); None = off.
        self._frozen = None
        self._frozen_k = 0
        self._estimator = None
        self._limiter = None
        n_obs = len(self._obs_names)
        self._bounds = plausible_bounds(None, n_obs)  # plausible inputs (_configure)
        self._screened = np.empty(n_obs)  # this step's inputs as the estimator sees them
        self._no_frozen_state = np.zeros((4, n_obs))  # screen()'s state without the check
        self._estimator_failures = 0

        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real(
            "lookahead_s", description="Prediction horizon of the command (s), in [0, 1]; "
            "compensates bus and actuator delay", **par))
        self.register_variable(Real(
            "noise_scale", description="Scale of the observation noise on top of the model's own "
            "[filter] noise_scale (dimensionless), in [1e-3, 1e3]",
            **par))
        self._register_command_limits(par)
        self.register_variable(Real(
            "cmd_smoothing_s", description="Time constant of a first-order low-pass on the "
            "command (s), in [0, 1]; its delay is compensated by predicting this much further "
            "ahead (the estimator's horizon is lookahead_s + cmd_smoothing_s); smooths the "
            "small command steps at each posterior update, which cost motor current and heat; "
            "0 = off", **par))
        self.register_variable(Real(
            "sample_period_s", description="Estimator sample period (s), in [1e-5, 0.05]; the "
            "communication step must be an integer multiple of it (of at most 3.6e6 samples)",
            **par))
        self.register_variable(Real(
            "forgetting_tau_s", description="Memory of the weight posterior (s), in [0, 1e6]: it "
            "relaxes toward the population prior with this time constant (the start value is "
            "the model's own); 0 = no forgetting", **par))
        self.register_variable(Real(
            "frozen_input_s", description="A sensor value that stays bit-identical for longer "
            "than this (s) is treated as missing until it changes (a stuck sensor or bus "
            "frame), unless it is at or beyond the channel's training range (a clip level); "
            "in [0, 10], 0 = off; longer than the slowest sensor's sample period (the start value "
            "is the model's own)", **par))
        self.register_variable(Real(
            "delayed_input_s", description="A sensor whose timing, relative to the other "
            "sensors, moves later by at least this much (s) and stays there is treated as "
            "missing until it recovers (a late sensor or link); in [0, 0.15], 0 = off (the "
            "start value is the model's own)", **par))
        self.register_variable(Real(
            "gate_sigma", description="Innovation gate (in innovation SDs), in [0, 1e3]; a sensor "
            "value further than this from the prediction is treated as missing; 0 = no gating "
            "(a value beyond the channel's training range widened by twice its span on each "
            "side is missing whatever the gate)",
            **par))
        self.register_variable(Real(
            "fallback_sd_deg", description="SD-based fallback threshold (deg), in [0, 180]: when "
            "the predicted SD of the command exceeds it, the command is blended smoothly toward "
            "the prior mean at the current phase (fully at twice the threshold); 0 = no fallback",
            **par))

        for i, name in enumerate(self._obs_names):
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, start=math.nan,
                description=f"Sensor {name} (unit in the name); NaN/Inf, or beyond the "
                "training range widened by twice its span on each side = missing",
                getter=lambda i=i: self._in[i],
                setter=lambda v, i=i: self._in.__setitem__(i, v)))

        out = dict(causality=Fmi2Causality.output)
        self.register_variable(Real(
            "ankle_angle_cmd_deg", description=f"Ankle-angle command (deg): lookahead mean of "
            f"{control} (blended toward the prior mean when its SD exceeds fallback_sd_deg), "
            "always finite, within limits and slew-rate limited",
            getter=lambda: self._out[0], **out))
        self.register_variable(Real(
            "phase_pct", description="Estimated gait phase (%), 0..100",
            getter=lambda: self._out[1], **out))
        for name, c in zip(self._lat_names, self._lat_idx.tolist(), strict=True):
            self.register_variable(Real(
                f"{name}_est", description=f"Posterior mean of {name} at the current phase",
                getter=lambda c=c: self._mean_ch[c], **out))
            self.register_variable(Real(
                f"{name}_sd", description=f"Posterior standard deviation of {name}",
                getter=lambda c=c: self._sd_ch[c], **out))
        self.register_variable(Integer(
            "status", description=_status_description(),
            variability=Fmi2Variability.discrete, getter=lambda: self._status, **out))

    # -- lifecycle ---------------------------------------------------------------------------

    def _check_parameters(self) -> None:
        """Refuse a parameter outside its documented range (at initialization), naming it,
        its range and its value; a restored state must then carry these same values
        (:meth:`_check_built_with`)."""
        self._check_ranges(self._estimator_ranges())

    @classmethod
    def parameter_ranges(cls) -> tuple[ParameterRange, ...]:
        """The command limits' ranges and :meth:`_estimator_ranges`."""
        return (*super().parameter_ranges(), *cls._estimator_ranges())

    @staticmethod
    def _estimator_ranges() -> tuple[ParameterRange, ...]:
        """Ranges of the parameters the estimator and the command path are built from at
        initialization."""
        from pip_model.delayed_inputs import MAX_LAG_S

        return (
            ParameterRange("lookahead_s", 0.0, MAX_LOOKAHEAD_S, " s"),
            ParameterRange("noise_scale", *NOISE_SCALE_RANGE),
            ParameterRange("sample_period_s", *SAMPLE_PERIOD_RANGE_S, " s"),
            ParameterRange("gate_sigma", 0.0, MAX_GATE_SIGMA, " (0 = no gating)"),
            ParameterRange("fallback_sd_deg", 0.0, MAX_FALLBACK_SD_DEG,
                           " deg (0 = no fallback)"),
            ParameterRange("cmd_smoothing_s", 0.0, MAX_SMOOTHING_S, " s (0 = off)"),
            ParameterRange("forgetting_tau_s", 0.0, MAX_FORGETTING_TAU_S,
                           " s (0 = no forgetting)"),
            ParameterRange("frozen_input_s", 0.0, MAX_FROZEN_INPUT_S, " s (0 = off)"),
            ParameterRange("delayed_input_s", 0.0, MAX_LAG_S, " s (0 = off)"),
        )

    def _configure(self):
        self._check_parameters()
        # What the estimator and the command path are built from: a restored state must
        # carry the same values (it cannot rebuild them mid-run).
        self._record_built_with([r.name for r in self._estimator_ranges()])
        self._estimator = self._pip.start_estimator(
            sample_period_s=float(self.sample_period_s),
            lookahead_s=float(self.lookahead_s) + float(self.cmd_smoothing_s),
            noise_scale=float(self.noise_scale), gate_sigma=float(self.gate_sigma),
            forgetting_tau_s=float(self.forgetting_tau_s),
            # The host's inputs are checked here, per communication step: the estimator sees
            # each one repeated for the step's samples, which would count as frozen once the
            # step reaches frozen_input_s, however live the sensor.
            frozen_input_s=0.0,
            # Relative timing: inputs held over a long communication step lag together, which
            # the check's common-mode removal leaves alone.
            delayed_input_s=float(self.delayed_input_s),
            # Only what the outputs read: the latent channels now, the command channel ahead.
            predict_channels=self._lat_names, lookahead_channels=(self._control,))
        self._phase_lost_s = -math.inf
        from pip_model import frozen_inputs, input_screen

        input_screen.warm_up()
        self._screen = input_screen.screen
        limits = getattr(self._pip, "observed_limits_", None)
        self._frozen = (frozen_inputs.new_state(limits[0], limits[1])
                        if self.frozen_input_s > 0.0 and limits is not None else None)
        self._fallback_sd = float(self.fallback_sd_deg)
        self._smooth_deg = math.nan
        self._bounds = plausible_bounds(limits, len(self._obs_names))
        self._prior = self._prior_trajectory()
        start = self._prior_at(0.0)
        self._limiter = self._command_limiter(start)
        self._out[0] = self._limiter.last_deg
        self._out[1] = 0.0
        # Before the first step the estimates are the prior's at phase 0 (what the first step
        # gives without data), not NaN: a tool reads outputs after initialization too.
        mean, sd = self._estimator.predict_trajectory(1)
        self._mean_ch, self._sd_ch = mean[0], sd[0]

    def _prior_trajectory(self) -> np.ndarray:
        """Prior mean of the control channel over 0..100 % phase, shape (n_points,)."""
        try:
            traj = np.asarray(self._pip.predict_mean_trajectory(self._control, 200), float)
            if traj.ndim == 1 and traj.size > 1 and np.all(np.isfinite(traj)):
                return traj
        except (AttributeError, ValueError, TypeError):
            pass
        return np.zeros(2)

    def _prior_at(self, phase_pct: float) -> float:
        traj = self._prior
        if not math.isfinite(phase_pct):
            phase_pct = 0.0
        k = int((phase_pct % 100.0) / 100.0 * traj.size) % traj.size
        return float(traj[k])

    def _step(self, current_time, step_size):
        if step_size != self._step_size_s:  # validated once per distinct step size
            self._n_samples = substeps(step_size, self.sample_period_s, _FMU)
            tau = self.cmd_smoothing_s
            self._smooth_a = 1.0 - math.exp(-step_size / tau) if tau > 0.0 else 0.0
            # Repeats of a host value (one per communication step) that make it frozen.
            self._frozen_k = max(1, round(self.frozen_input_s / step_size))
            self._step_size_s = step_size
        # Frozen, implausible (beyond the training range widened by twice its span) and
        # non-finite inputs reach the estimator as NaN, missing data: one compiled pass.
        x = self._screened
        if self._frozen is not None:
            flags = self._screen(self._in, self._frozen, self._frozen_k, self._bounds, x)
        else:
            flags = self._screen(self._in, self._no_frozen_state, 0, self._bounds, x)
        status = _FROZEN_INPUT if flags & _SCREEN_FROZEN else 0
        all_finite = not flags & _SCREEN_MISSING
        if not all_finite:
            status |= STATUS_INPUT_MISSING
        est = self._estimator
        try:
            for _ in range(self._n_samples):
                res = est.step(x)
            raw = float(res.lookahead_mean[self._ctrl_idx])
            raw_sd = float(res.lookahead_sd[self._ctrl_idx])
            phase = res.phase_pct
            status |= res.status
            self._mean_ch = res.mean
            self._sd_ch = res.sd
        except Exception as exc:  # keep the command safe whatever the estimator does
            self._estimator_failed(current_time, exc)
            raw = math.nan
            raw_sd = math.nan
            phase = self._out[1]
            status |= STATUS_ESTIMATOR_ERROR
        if not math.isfinite(phase):
            phase = self._out[1]
        # Phase sensors lost: missing inputs now, or the estimator extrapolated the phase (or
        # took it from the fallback pair) on one of its recent update samples (missing or
        # implausible phase-sensor values).
        if status & (_PHASE_EXTRAPOLATED | _PHASE_FALLBACK) or (
            not all_finite and self._phase_idx.size
            and not np.isfinite(x[self._phase_idx]).all()
        ):
            self._phase_lost_s = float(current_time)
        if float(current_time) - self._phase_lost_s < _PHASE_LOST_HOLD_S:
            status |= STATUS_PHASE_SENSORS_LOST
        safe = self._prior_at(phase)
        if math.isfinite(raw):
            w = fallback_weight(raw_sd, self._fallback_sd)
            if w > 0.0:
                raw = (1.0 - w) * raw + w * safe
                status |= STATUS_FALLBACK
        if math.isfinite(raw) and self._smooth_a > 0.0:
            if math.isfinite(self._smooth_deg):
                self._smooth_deg += self._smooth_a * (raw - self._smooth_deg)
            else:
                self._smooth_deg = raw
            raw = self._smooth_deg
        fallback = safe if not math.isfinite(raw) else None
        status |= self._limiter.apply(raw, step_size, fallback)
        self._out[0] = self._limiter.last_deg
        self._out[1] = phase
        self._status = status
        return True

    def _estimator_failed(self, current_time: float, exc: Exception) -> None:
        """Log the estimator's first failure at fmi2Error status; count the later ones (logged
        at terminate)."""
        self._estimator_failures += 1
        if self._estimator_failures == 1:
            self.log(f"{_FMU}: estimator failed at t={current_time!r} s: {exc!r}; the command "
                     "is held (later failures are counted, status bit ESTIMATOR_ERROR)",
                     Fmi2Status.error)

    def terminate(self):
        if self._estimator_failures > 1:
            self.log(f"{_FMU}: the estimator failed in {self._estimator_failures} steps in "
                     "total", Fmi2Status.error)
        super().terminate()

    # -- FMU state ---------------------------------------------------------------------------
    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_pc_arrays"] = (self._in.copy(), self._mean_ch.copy(), self._sd_ch.copy(),
                               self._out.copy(), self._status)
        est_state = self._estimator.get_state() if self._estimator is not None else None
        if est_state is not None:
            est_state = {k: np.array(v, copy=True) for k, v in est_state.items()}
        state["_pc_est"] = est_state
        state["_pc_last_cmd"] = self._limiter.last_deg if self._limiter is not None else None
        state["_pc_phase_lost_s"] = self._phase_lost_s
        state["_pc_smooth_deg"] = self._smooth_deg
        state["_pc_frozen"] = None if self._frozen is None else self._frozen.copy()
        return state

    def _restore_state(self, state):
        state = dict(state)
        arrays = state.pop("_pc_arrays")
        est_state = state.pop("_pc_est")
        last_cmd = state.pop("_pc_last_cmd")
        self._phase_lost_s = state.pop("_pc_phase_lost_s", -math.inf)
        self._smooth_deg = state.pop("_pc_smooth_deg", math.nan)
        frozen = state.pop("_pc_frozen", None)
        if frozen is not None and self._frozen is not None:
            self._frozen[:] = frozen
        super()._restore_state(state)
        self._in[:], self._out[:] = arrays[0], arrays[3]
        self._mean_ch, self._sd_ch = arrays[1].copy(), arrays[2].copy()
        require_int32(arrays[4], "the state's status word")
        self._status = int(arrays[4])
        if est_state is not None and self._estimator is not None:
            self._estimator.set_state({k: np.array(v, copy=True) for k, v in est_state.items()})
        self._check_built_with()  # equal to the values initialization checked
        limiter = self._restored_limiter(last_cmd, self._out[0])
        if self._limiter is not None:
            self._limiter = limiter
        self._step_size_s = math.nan  # per-step-size values again, from the restored values
