"""Small pieces shared by the FMU scripts: parameter checks and command safety.

FMU scripts import this module from the installed ``fmu_src`` package (it is not an FMU
script, so it may be imported by host code and tests as well).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pythonfmu import DefaultExperiment, Fmi2Slave, Real
from pythonfmu.enums import Fmi2Status

COMMUNICATION_STEP_S = 0.001
"""The communication step the FMUs are made for (the sensors' and controllers' 1 kHz sample
period), proposed to tools as the DefaultExperiment's stepSize."""

# Status bits set by the controllers themselves (estimator flags use the low 16 bits).
STATUS_CMD_CLIPPED = 1 << 16
"""The command was clipped to ``[cmd_min_deg, cmd_max_deg]``."""
STATUS_CMD_RATE_LIMITED = 1 << 17
"""The command was slew-rate limited to ``cmd_max_rate_dps``."""
STATUS_CMD_HELD = 1 << 18
"""The raw command was not finite; the last good command (or the safe default) was held."""
STATUS_INPUT_MISSING = 1 << 19
"""At least one input was NaN or infinite in this step (treated as missing)."""
STATUS_ESTIMATOR_ERROR = 1 << 20
"""The estimator raised during this step; the command was held."""

# Bits 21-22 are the baseline controller's own (fmu_baseline_controller.py).
STATUS_FALLBACK = 1 << 23
"""PIP controller: the predicted SD of the command exceeded ``fallback_sd_deg``; the command
was blended toward the safe default (prior mean of the control channel at the current phase)."""
STATUS_PHASE_SENSORS_LOST = 1 << 24
"""PIP controller: the phase sensors are missing or implausible (the estimator extrapolates the
phase at the last cadence, or tracks it on the model's fallback pair, the thigh IMU)."""

CONTROLLER_STATUS_BITS: dict[str, int] = {
    "CMD_CLIPPED": STATUS_CMD_CLIPPED,
    "CMD_RATE_LIMITED": STATUS_CMD_RATE_LIMITED,
    "CMD_HELD_NONFINITE": STATUS_CMD_HELD,
    "INPUT_MISSING": STATUS_INPUT_MISSING,
    "ESTIMATOR_ERROR": STATUS_ESTIMATOR_ERROR,
}

PIP_STATUS_BITS: dict[str, int] = {
    "FALLBACK": STATUS_FALLBACK,
    "PHASE_SENSORS_LOST": STATUS_PHASE_SENSORS_LOST,
}
"""Bits only the PIP controller sets (on top of :data:`CONTROLLER_STATUS_BITS`)."""


def fallback_weight(sd: float, threshold: float) -> float:
    """Smooth blend weight toward the safe default, from the predicted SD of the command.

    0 while ``sd <= threshold``, 1 from ``sd >= 2 * threshold``, a smoothstep in between (C1,
    so the command does not jump). A non-finite ``sd`` gives 1; ``threshold <= 0`` disables
    the fallback (always 0).
    """
    if not threshold > 0.0:
        return 0.0
    if not math.isfinite(sd):
        return 1.0
    x = (sd - threshold) / threshold
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


class GuardedSlave(Fmi2Slave):
    """Base of the project's FMUs: no Python exception ever reaches pythonfmu.

    pythonfmu 0.7 turns a Python exception into fmi2Fatal and then double-frees the instance in
    fmi2FreeInstance (a crash of the host). Subclasses implement ``_configure()`` (validate the
    parameters and build the model, at exitInitializationMode) and ``_step(t, h)``, and with
    FMU state ``_get_fmu_state()`` and ``_restore_state(state)``; a failure of any is logged at
    fmi2Error status, and every later doStep returns fmi2Discard.
    """

    FMU_NAME = "FMU"
    default_experiment = DefaultExperiment(start_time=0.0, step_size=COMMUNICATION_STEP_S)
    """The model description's DefaultExperiment: the step tools propose (pythonfmu reads
    this class attribute); a subclass may add a stop time."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._error = None  # why initialization (or a step) failed; then doStep is refused

    def exit_initialization_mode(self):
        try:
            self._configure()
        except Exception as exc:  # noqa: BLE001 - reported through the FMI logger instead
            self._error = str(exc)
            self.log(self._error, Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if self._error is not None:
            self.log(f"{self.FMU_NAME}: cannot step, initialization failed: {self._error}",
                     Fmi2Status.error)
            return False
        try:
            return self._step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - reported through the FMI logger instead
            self._error = f"step at t={current_time!r} s failed: {exc!r}"
            self.log(f"{self.FMU_NAME}: {self._error}", Fmi2Status.error)
            return False

    # fmi2SerializeFMUstate / fmi2DeSerializeFMUstate (pythonfmu calls these on the class).
    FMU_STATE_SERIALIZABLE = True
    """States are plain values and numpy arrays (:mod:`fmu_src.state_codec`); the build
    declares canSerializeFMUstate for a class that also sets ``FMU_STATE_SUPPORTED``."""

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        from fmu_src.state_codec import state_to_bytes

        return state_to_bytes(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        """The state, or a refusal that :meth:`_set_fmu_state` reports: a Python exception
        here would be fatal to the host."""
        from fmu_src.state_codec import StateCodecError, state_from_bytes

        try:
            return state_from_bytes(data)
        except StateCodecError as exc:
            return {_INVALID_STATE: str(exc)}

    def _set_fmu_state(self, state):
        """fmi2SetFMUstate: :meth:`_restore_state`, guarded. A state the FMU cannot restore
        (bytes :mod:`fmu_src.state_codec` refused, or another FMU's state) is logged at
        fmi2Error status and every later doStep is refused, instead of an exception that
        pythonfmu makes fatal."""
        try:
            if isinstance(state, dict) and _INVALID_STATE in state:
                raise ValueError(state[_INVALID_STATE])
            self._restore_state(state)
        except Exception as exc:  # noqa: BLE001 - reported through the FMI logger instead
            self._error = f"the FMU state could not be restored: {exc!r}"
            self.log(f"{self.FMU_NAME}: {self._error}", Fmi2Status.error)

    def _restore_state(self, state) -> None:
        """Restore a state of :meth:`_get_fmu_state` (subclasses restore their own part,
        then call this for the registered variables)."""
        super()._set_fmu_state(state)

    def _configure(self) -> None:  # pragma: no cover - every FMU overrides it
        raise NotImplementedError

    def _step(self, current_time: float, step_size: float) -> bool:  # pragma: no cover
        raise NotImplementedError


_INVALID_STATE = "__invalid_state__"
"""Key of the state :meth:`GuardedSlave._fmu_state_from_bytes` returns for bytes it refused."""


class CommandLimitedSlave(GuardedSlave):
    """Base of the controllers: the command-limit parameters and the limiter built from them.

    Subclasses call :meth:`_register_command_limits` in ``__init__`` (after the base's
    ``__init__``) and :meth:`_command_limiter` in ``_configure``.
    """

    def _register_command_limits(self, par: dict) -> None:
        self.cmd_min_deg = -30.0
        self.cmd_max_deg = 30.0
        self.cmd_max_rate_dps = 400.0
        self.register_variable(Real(
            "cmd_min_deg", description="Lower command limit (deg), < cmd_max_deg", **par))
        self.register_variable(Real(
            "cmd_max_deg", description="Upper command limit (deg)", **par))
        self.register_variable(Real(
            "cmd_max_rate_dps", description="Command slew-rate limit (deg/s), > 0", **par))

    def _command_limiter(self, start_deg: float) -> CommandLimiter:
        """Validate the limits (clear errors naming the parameter) and build the limiter."""
        fmu = self.FMU_NAME
        require(math.isfinite(self.cmd_min_deg) and math.isfinite(self.cmd_max_deg)
                and self.cmd_min_deg < self.cmd_max_deg, fmu, "cmd_min_deg",
                f"finite and < cmd_max_deg={self.cmd_max_deg!r}", self.cmd_min_deg)
        require(math.isfinite(self.cmd_max_rate_dps) and self.cmd_max_rate_dps > 0.0, fmu,
                "cmd_max_rate_dps", "finite and > 0 deg/s", self.cmd_max_rate_dps)
        return CommandLimiter(float(self.cmd_min_deg), float(self.cmd_max_deg),
                              float(self.cmd_max_rate_dps), start_deg)


class FmuParameterError(ValueError):
    """A parameter of an FMU has an invalid value (raised at exitInitializationMode)."""


def require(condition: bool, fmu: str, name: str, expected: str, got: object) -> None:
    """Raise :class:`FmuParameterError` naming the parameter, expectation and value.

    Parameters
    ----------
    condition : bool
        The check; nothing happens when True.
    fmu : str
        FMU model name, for the message.
    name : str
        Parameter name.
    expected : str
        What was expected, in words (``"> 0"``).
    got : object
        The value received.
    """
    if not condition:
        raise FmuParameterError(f"{fmu}: parameter {name} must be {expected}, got {got!r}")


def finite(x: float) -> bool:
    """True when ``x`` is a finite float (NaN/Inf are missing data)."""
    return math.isfinite(x)


@dataclass
class CommandLimiter:
    """Make a raw command safe: finite, within range and slew-rate limited.

    Parameters
    ----------
    cmd_min_deg, cmd_max_deg : float
        Command range (deg); ``cmd_min_deg < cmd_max_deg``.
    max_rate_dps : float
        Largest command change per second (deg/s), > 0.
    last_deg : float
        The command currently applied (deg); must be finite and in range.
    """

    cmd_min_deg: float
    cmd_max_deg: float
    max_rate_dps: float
    last_deg: float

    def __post_init__(self) -> None:
        if not (finite(self.cmd_min_deg) and finite(self.cmd_max_deg)
                and self.cmd_min_deg < self.cmd_max_deg):
            raise FmuParameterError(
                "cmd_min_deg < cmd_max_deg (both finite) expected, got "
                f"cmd_min_deg={self.cmd_min_deg!r}, cmd_max_deg={self.cmd_max_deg!r}"
            )
        if not (finite(self.max_rate_dps) and self.max_rate_dps > 0.0):
            raise FmuParameterError(f"cmd_max_rate_dps must be finite and > 0, got "
                                    f"{self.max_rate_dps!r}")
        self.last_deg = self.clip(self.last_deg if finite(self.last_deg) else 0.0)

    def clip(self, value_deg: float) -> float:
        """Clip a finite value to the command range."""
        return min(max(value_deg, self.cmd_min_deg), self.cmd_max_deg)

    def apply(self, raw_deg: float, dt_s: float, fallback_deg: float | None = None) -> int:
        """Turn a raw command into the applied one (stored in ``last_deg``).

        Parameters
        ----------
        raw_deg : float
            Raw command (deg); may be NaN/Inf.
        dt_s : float
            Time since the previous command (s), > 0.
        fallback_deg : float, optional
            Used instead of the held command when the raw one is not finite (for example the
            prior mean at the current phase); ignored when not finite itself.

        Returns
        -------
        int
            Status bits (``STATUS_CMD_*``) describing what was done.
        """
        status = 0
        if not finite(raw_deg):
            status |= STATUS_CMD_HELD
            raw_deg = fallback_deg if (fallback_deg is not None and finite(fallback_deg)) \
                else self.last_deg
        target = self.clip(raw_deg)
        if target != raw_deg:
            status |= STATUS_CMD_CLIPPED
        max_step = self.max_rate_dps * dt_s
        delta = target - self.last_deg
        if delta > max_step:
            target = self.last_deg + max_step
            status |= STATUS_CMD_RATE_LIMITED
        elif delta < -max_step:
            target = self.last_deg - max_step
            status |= STATUS_CMD_RATE_LIMITED
        self.last_deg = self.clip(target)
        return status


def substeps(step_size_s: float, sample_period_s: float, fmu: str) -> int:
    """Number of internal samples in a communication step (an integer multiple is required).

    Raises
    ------
    FmuParameterError
        If ``step_size_s`` is not a positive integer multiple of ``sample_period_s``.
    """
    n = round(step_size_s / sample_period_s)
    if n < 1 or abs(n * sample_period_s - step_size_s) > 1e-9 * max(1.0, step_size_s):
        raise FmuParameterError(
            f"{fmu}: communication step must be a positive integer multiple of "
            f"sample_period_s={sample_period_s!r} s, got {step_size_s!r} s"
        )
    return n
