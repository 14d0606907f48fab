"""Small pieces shared by the FMU scripts: parameter checks and command safety.

FMU scripts import this module from the installed ``fmu_src`` package (it is not an FMU
script, so it may be imported by host code and tests as well).
"""

from __future__ import annotations

import ctypes
import math
import sys
from dataclasses import dataclass

import numpy as np
from pythonfmu import Boolean, DefaultExperiment, Fmi2Slave, Integer, Real, String
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability

MAX_SAMPLES_PER_STEP = 3_600_000
"""Most internal samples one doStep may compute (an hour at 1 kHz); a longer step is refused
instead of running for hours (or forever)."""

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
        # an initialization or restore failure: no later state restore makes the instance
        # usable again (a failed step or host call is undone by restoring a healthy state)
        self._sticky_error = False
        self._carried_error: str | None = None  # the restored state's own error
        self._built_with: dict[str, object] | None = None  # see _record_built_with
        self._initialized = False  # exitInitializationMode was called
        self._terminated = False
        self._access = None  # value-reference tables (_build_access), built on first use
        # the communication point the next doStep must start at (None: not known yet)
        self._next_time_s: float | None = None

    @classmethod
    def parameter_ranges(cls) -> tuple[ParameterRange, ...]:
        """The fixed ranges of the FMU's parameters: the one table that initialization checks
        and that the build declares as ``min`` / ``max`` (:mod:`fmu_src.build`). A range that
        depends on another parameter (``cmd_min_deg < cmd_max_deg``) is checked apart."""
        return ()

    def _check_ranges(self, ranges) -> None:
        """Refuse a parameter outside its :class:`ParameterRange`, naming it, its range and
        its value (:class:`FmuParameterError`)."""
        for r in ranges:
            r.check(self.FMU_NAME, getattr(self, r.name))

    def _fail(self, reason: str, sticky: bool = False) -> None:
        """Log ``reason`` at fmi2Error status and refuse every later doStep (fmi2Discard).

        Parameters
        ----------
        reason : str
            What failed, in words that complete "cannot step, ..." (the first failure is the
            one reported by later doSteps).
        sticky : bool
            Not undone by restoring a state (an initialization or restore failure). A failed
            step or host call is: FMI 2.0's answer to a discarded doStep is to restore the
            state from before it and retry.
        """
        self.log(f"{self.FMU_NAME}: {reason}", Fmi2Status.error)
        if self._error is None:
            self._error = reason
        self._sticky_error = self._sticky_error or sticky

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        super().setup_experiment(start_time, stop_time, tolerance)
        # FMI 2.0: the first doStep starts at the experiment's start time
        if isinstance(start_time, (int, float)) and math.isfinite(start_time):
            self._next_time_s = float(start_time)

    def exit_initialization_mode(self):
        self._initialized = True
        try:
            self._configure()
        except Exception as exc:  # noqa: BLE001 - reported through the FMI logger instead
            self._error = f"initialization failed: {exc}"
            self._sticky_error = True
            self.log(str(exc), Fmi2Status.error)
        pin_scipy_uarray()

    def terminate(self):
        self._terminated = True
        pin_scipy_uarray()

    def do_step(self, current_time, step_size):
        if self._error is not None or self._terminated:
            why = self._error if self._error is not None else "the instance was terminated"
            self.log(f"{self.FMU_NAME}: cannot step, {why}", Fmi2Status.error)
            return False
        if not math.isfinite(current_time):
            self._fail(f"doStep at t={current_time!r} s: the communication point must be a "
                       "finite time")
            return False
        expected = self._next_time_s
        # within rounding of the expected point (TIME_RTOL)
        if expected is not None and abs(current_time - expected) > TIME_RTOL * (
                abs(expected) if abs(expected) > 1.0 else 1.0):
            # as the Modelica Association's Reference FMUs: a gap, a jump or a step back
            # without restoring an FMU state is the host's mistake, not a time to step from
            self._fail(f"doStep at t={current_time!r} s: expected the communication point "
                       f"{expected!r} s (the previous one plus its step; a host goes back only "
                       f"by restoring an FMU state)")
            return False
        try:
            stepped = self._step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - reported through the FMI logger instead
            self._fail(f"step at t={current_time!r} s failed: {exc!r}")
            return False
        if stepped:
            self._next_time_s = current_time + step_size
        return stepped

    # fmi2Get/Set{Real,Integer,Boolean,String}: pythonfmu's own raise on a host error (a value
    # reference that does not exist, another type, an output), which is fatal. These check the
    # call against precomputed tables; an invalid call is logged, not applied, and fails the
    # instance (fmi2Discard from the next doStep).
    def get_real(self, vrs):
        return self._get(Real, vrs, float, math.nan)

    def get_integer(self, vrs):
        return self._get(Integer, vrs, int, 0)

    def get_boolean(self, vrs):
        return self._get(Boolean, vrs, bool, False)

    def get_string(self, vrs):
        return self._get(String, vrs, str, "")

    def set_real(self, vrs, values):
        self._set(Real, vrs, values)

    def set_integer(self, vrs, values):
        self._set(Integer, vrs, values)

    def set_boolean(self, vrs, values):
        self._set(Boolean, vrs, values)

    def set_string(self, vrs, values):
        self._set(String, vrs, values)

    def _build_access(self) -> tuple[int, dict]:
        """Getters and setters by type and value reference (rebuilt if a variable is
        registered after the first get/set call).

        Returns
        -------
        (int, dict)
            The number of variables, and ``{(type, "get"): {vr: getter}, (type, "init"):
            {vr: setter}, (type, "run"): {vr: setter}}``: what may be read, and what may be
            set before and after exitInitializationMode (inputs and parameters; after it,
            inputs and tunable parameters only).
        """
        tables = {}
        settable = (Fmi2Causality.input, Fmi2Causality.parameter)
        for kind in (Real, Integer, Boolean, String):
            vs = {vr: v for vr, v in self.vars.items() if isinstance(v, kind)}
            tables[kind, "get"] = {vr: v.getter for vr, v in vs.items()}
            init = {vr: v.setter for vr, v in vs.items()
                    if v.causality in settable and v.setter is not None
                    and v.variability != Fmi2Variability.constant}
            tables[kind, "init"] = init
            tables[kind, "run"] = {vr: f for vr, f in init.items()
                                   if self.vars[vr].variability != Fmi2Variability.fixed}
        self._access = (len(self.vars), tables)
        return self._access

    def _get(self, kind, vrs, convert, missing):
        access = self._access
        if access is None or access[0] != len(self.vars):
            access = self._build_access()
        getters = access[1][kind, "get"]
        try:  # reading changes nothing, so an unknown reference is found on the way
            return [convert(getters[vr]()) for vr in vrs]
        except KeyError:
            why = self._access_error(kind, vrs, getters, "get")
        except Exception as exc:  # noqa: BLE001 - a getter's failure: reported, not raised
            why = f"get{kind.__name__} failed: {exc!r}"
        self._fail(why)
        return [missing] * len(vrs)

    def _set(self, kind, vrs, values):
        access = self._access
        if access is None or access[0] != len(self.vars):
            access = self._build_access()
        setters = access[1][kind, "run" if self._initialized else "init"]
        try:
            if setters.keys() >= set(vrs) and len(vrs) == len(values):
                for vr, value in zip(vrs, values, strict=True):
                    setters[vr](value)
                return
            why = self._access_error(kind, vrs, setters, "set")
        except Exception as exc:  # noqa: BLE001 - a setter's failure: reported, not raised
            why = f"set{kind.__name__} failed: {exc!r}"
        self._fail(why)

    def _access_error(self, kind, vrs, allowed: dict, op: str) -> str:
        """Why a get/set call was refused: the first value reference it may not access."""
        call = f"{op}{kind.__name__}"
        for vr in vrs:
            if vr in allowed:
                continue
            var = self.vars.get(vr)
            if var is None:
                return (f"{call} refused: value reference {vr!r} does not exist (expected "
                        f"0..{len(self.vars) - 1})")
            what = f"{call} refused: value reference {vr} ({var.name})"
            if not isinstance(var, kind):
                return f"{what} is {_a(type(var).__name__)}, not {_a(kind.__name__)}"
            if var.causality not in (Fmi2Causality.input, Fmi2Causality.parameter):
                return (f"{what} is an {var.causality.name} variable: only inputs and "
                        "parameters can be set")
            if var.variability == Fmi2Variability.fixed and self._initialized:
                return (f"{what} is a fixed parameter: it can only be set before "
                        "exitInitializationMode")
            return f"{what} cannot be set"
        return f"{call} refused: the numbers of value references and values differ"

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
        try:
            from fmu_src.state_codec import state_from_bytes

            return state_from_bytes(data)
        except Exception as exc:  # noqa: BLE001 - any failure is a refused state, never fatal
            return {_INVALID_STATE: str(exc)}

    def _set_fmu_state(self, state):
        """fmi2SetFMUstate: :meth:`_restore_state`, guarded. A state the FMU cannot restore
        (bytes :mod:`fmu_src.state_codec` refused, another FMU's state, keys or values this
        FMU's state does not have, restored parameters or commands that initialization would
        refuse) is logged at fmi2Error status and every later doStep is refused, instead of an
        exception that pythonfmu makes fatal."""
        try:
            if isinstance(state, dict) and _INVALID_STATE in state:
                raise ValueError(state[_INVALID_STATE])
            self._check_state_layout(state)
            self._restore_state(state)
        except Exception as exc:  # noqa: BLE001 - reported through the FMI logger instead
            self._fail(f"the FMU state could not be restored: {exc!r}", sticky=True)
            return
        if not self._sticky_error:  # the instance is as healthy as it was in that state
            self._error = self._carried_error

    def _check_state_layout(self, state) -> None:
        """Refuse a state with keys this FMU's own state (:meth:`_get_fmu_state`) does not
        have (pythonfmu would make them attributes of the instance), or a variable's value of
        another type.

        Raises
        ------
        ValueError
            Naming the first unexpected key or value.
        """
        if not isinstance(state, dict):
            raise ValueError(f"expected a dict of this FMU's state, got a {type(state).__name__}")
        extra = state.keys() - self._get_fmu_state().keys()
        if extra:
            raise ValueError(f"key {sorted(map(str, extra))[0]!r} is not part of a "
                             f"{self.FMU_NAME} state ({len(extra)} unexpected keys)")
        for var in self.vars.values():
            if var.name in state:
                value = state[var.name]
                allowed = _STATE_VALUE_TYPES[type(var)]
                if isinstance(value, _BOOLS) is not (type(var) is Boolean) \
                        or not isinstance(value, allowed):
                    raise ValueError(f"variable {var.name} (value reference "
                                     f"{var.value_reference}): expected a {type(var).__name__}"
                                     f" value, got {value!r:.80}")
                if type(var) is Integer:  # fmi2GetInteger would wrap it or fail
                    require_int32(value, f"variable {var.name}")

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state[_NEXT_TIME_KEY] = self._next_time_s
        state[_ERROR_KEY] = self._error
        return state

    def _restore_state(self, state) -> None:
        """Restore a state of :meth:`_get_fmu_state` (subclasses restore their own part,
        then call this for the registered variables and the next communication point)."""
        state = dict(state)
        carried = state.pop(_ERROR_KEY, None)  # absent from an older build's state
        if carried is not None and not isinstance(carried, str):
            raise ValueError(f"{_ERROR_KEY}: expected a text or null, got {carried!r:.80}")
        self._carried_error = None if carried is None else carried[:2000]
        next_time_s = state.pop(_NEXT_TIME_KEY, None)  # absent from an older build's state
        if next_time_s is not None and not (isinstance(next_time_s, (int, float))
                                            and not isinstance(next_time_s, bool)
                                            and math.isfinite(next_time_s)):
            raise ValueError(f"{_NEXT_TIME_KEY}: expected a finite time or null, got "
                             f"{next_time_s!r:.80}")
        super()._set_fmu_state(state)
        self._next_time_s = None if next_time_s is None else float(next_time_s)

    def _record_built_with(self, names: list[str] | None = None) -> None:
        """Remember the parameters the FMU's model was built from at initialization
        (default: every fixed parameter); a restored state must carry the same
        (:meth:`_check_built_with`)."""
        if names is None:
            names = [v.name for v in self.vars.values()
                     if v.causality == Fmi2Causality.parameter
                     and v.variability == Fmi2Variability.fixed]
        self._built_with = {name: getattr(self, name) for name in names}

    def _check_built_with(self) -> None:
        """Refuse restored parameters other than those the model was built with.

        Raises
        ------
        ValueError
            Naming the first parameter that differs (a state of an instance initialized with
            other settings: restore it into one initialized like it).
        """
        if self._built_with is None:  # not initialized: nothing is built yet
            return
        for name, value in self._built_with.items():
            restored = getattr(self, name)
            if not (restored == value and type(restored) is type(value)
                    or isinstance(value, float) and isinstance(restored, int)
                    and not isinstance(restored, bool) and float(restored) == value):
                raise ValueError(
                    f"the state has {name} = {restored!r}, this instance was initialized with "
                    f"{value!r}: a state restores into an instance initialized with the same "
                    "settings")

    def _configure(self) -> None:  # pragma: no cover - every FMU overrides it
        raise NotImplementedError

    def _step(self, current_time: float, step_size: float) -> bool:  # pragma: no cover
        raise NotImplementedError


def _a(word: str) -> str:
    """``word`` with its indefinite article ("an Integer", "a Real")."""
    return f"{'an' if word[0] in 'AEIOU' else 'a'} {word}"


_BOOLS = (bool, np.bool_)
_NEXT_TIME_KEY = "_next_time_s"
_ERROR_KEY = "_error_at_save"
INT32_RANGE = (-(2**31), 2**31 - 1)


def require_int32(value: object, what: str) -> None:
    """Raise ValueError unless ``value`` is an int that an fmi2Integer (a C int) holds."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not INT32_RANGE[0] <= int(value) <= INT32_RANGE[1]:
        raise ValueError(f"{what}: expected a 32-bit integer, got {value!r:.80}")


TIME_RTOL = 1e-12
"""Tolerance of the communication-point check, relative to max(1 s, |t|): the host's own
t + h rounds by an ulp or two, never by this much."""


_UARRAY_PINNED: list[object] = []


def pin_scipy_uarray() -> None:
    """Keep scipy's ``_uarray`` exception type alive through interpreter finalization.

    scipy's ``_uarray`` extension (loaded with ``scipy.interpolate``, ``scipy.signal``, which
    the plant models import) frees its ``BackendNotImplementedError`` type at module cleanup,
    and finalization then releases it once more: a use-after-free (valgrind) that crashed a C
    host embedding these FMUs at exit (GaitSource 6 of 6 runs, AnkleActuator 2 of 6). One
    extra reference, never released, makes the second release harmless; in a Python host it
    keeps one type object alive, which it is anyway.
    """
    if _UARRAY_PINNED:
        return
    module = sys.modules.get("scipy._lib._uarray._uarray")
    exc_type = getattr(module, "BackendNotImplementedError", None)
    if exc_type is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(exc_type))
        _UARRAY_PINNED.append(exc_type)


_STATE_VALUE_TYPES = {Real: (int, float, np.integer, np.floating), Integer: (int, np.integer),
                      Boolean: _BOOLS, String: str}
"""Python types a state may hold for a variable of each FMI type."""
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
            "cmd_min_deg", description="Lower command limit (deg), in [-90, 90] and < "
            "cmd_max_deg", **par))
        self.register_variable(Real(
            "cmd_max_deg", description="Upper command limit (deg), in [-90, 90]", **par))
        self.register_variable(Real(
            "cmd_max_rate_dps", description="Command slew-rate limit (deg/s), > 0 and <= 1e4",
            **par))

    @classmethod
    def parameter_ranges(cls) -> tuple[ParameterRange, ...]:
        """The command limits' ranges (:data:`COMMAND_LIMIT_RANGES`); a controller adds its
        own parameters' ranges."""
        return COMMAND_LIMIT_RANGES

    def _command_limiter(self, start_deg: float) -> CommandLimiter:
        """Validate the limits (clear errors naming the parameter) and build the limiter."""
        fmu = self.FMU_NAME
        low_limit, high_limit, rate = COMMAND_LIMIT_RANGES
        low_limit.check(fmu, self.cmd_min_deg)
        high_limit.check(fmu, self.cmd_max_deg)
        require(self.cmd_min_deg < self.cmd_max_deg, fmu, "cmd_min_deg",
                f"< cmd_max_deg={self.cmd_max_deg!r} deg", self.cmd_min_deg)
        rate.check(fmu, self.cmd_max_rate_dps)
        return CommandLimiter(float(self.cmd_min_deg), float(self.cmd_max_deg),
                              float(self.cmd_max_rate_dps), start_deg)

    def _restored_limiter(self, last_deg: object, out_deg: object) -> CommandLimiter:
        """The limiter for a restored state: built from the restored limits (validated as at
        initialization), holding the restored last command.

        Parameters
        ----------
        last_deg : object
            The state's last applied command (deg), None when the state has none (taken
            before initialization): then ``out_deg``.
        out_deg : object
            The state's command output (deg).

        Raises
        ------
        FmuParameterError
            If a restored limit is invalid, or a restored command is not a finite number
            within the restored limits.
        """
        last_deg = out_deg if last_deg is None else last_deg
        limiter = self._command_limiter(0.0)
        for name, value in (("last command", last_deg), ("command output", out_deg)):
            require(isinstance(value, (int, float)) and not isinstance(value, bool)
                    and limiter.cmd_min_deg <= value <= limiter.cmd_max_deg, self.FMU_NAME,
                    f"state's {name}", f"finite and in [cmd_min_deg, cmd_max_deg] = "
                    f"[{limiter.cmd_min_deg!r}, {limiter.cmd_max_deg!r}] deg", value)
        limiter.last_deg = float(last_deg)
        return limiter


CMD_RANGE_DEG = (-90.0, 90.0)
"""Range the command limits ``cmd_min_deg`` / ``cmd_max_deg`` must lie in (deg)."""
MAX_CMD_RATE_DPS = 1e4
"""Largest ``cmd_max_rate_dps`` (deg/s)."""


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


INT32_MAX = INT32_RANGE[1]
"""Largest fmi2Integer (a C int)."""
SEED_RANGE = (0, INT32_MAX)
"""Range of the Integer seeds: non-negative, up to the type's own limit."""
_DEFAULT_WORDING = "finite and in {interval}{unit}"


@dataclass(frozen=True)
class ParameterRange:
    """The fixed range of one parameter: the FMU refuses a value outside it at initialization
    (:meth:`check`) and the build declares it as the variable's ``min`` / ``max``.

    Parameters
    ----------
    name : str
        The parameter (a registered Real or Integer with causality parameter).
    low, high : float
        The bounds (ints for an Integer parameter).
    unit : str
        Text after the bounds in the refusal (``" s"``, ``" s (0 = off)"``).
    low_open, high_open : bool
        The bound itself is refused too. The model description can only say ``min`` /
        ``max`` (closed), so the build declares the nearest value inside the bound.
    wording : str
        What the refusal says was expected; a template of ``interval`` (``"[0, 1)"``),
        ``low``, ``high`` and ``unit``.
    """

    name: str
    low: float
    high: float
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    wording: str = _DEFAULT_WORDING

    def contains(self, value: object) -> bool:
        """Whether ``value`` is a number in the range (NaN, Inf and non-numbers are not)."""
        return (isinstance(value, (int, float)) and self.low <= value <= self.high
                and not (self.low_open and value == self.low)
                and not (self.high_open and value == self.high))

    def expected(self) -> str:
        """The range in words, as the refusal states it (``"finite and in (0, 10] s"``)."""
        interval = (f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                    f"{')' if self.high_open else ']'}")
        return self.wording.format(interval=interval, low=self.low, high=self.high,
                                   unit=self.unit)

    def check(self, fmu: str, value: object) -> None:
        """Raise :class:`FmuParameterError` naming the parameter, its range and ``value``
        unless the value is in the range."""
        require(self.contains(value), fmu, self.name, self.expected(), value)


def seed_range(name: str) -> ParameterRange:
    """The range of an Integer seed; the refusal names its lower bound only (no fmi2Integer
    exceeds the upper one)."""
    return ParameterRange(name, *SEED_RANGE, wording=">= {low:g}")


COMMAND_LIMIT_RANGES = (
    ParameterRange("cmd_min_deg", *CMD_RANGE_DEG, " deg"),
    ParameterRange("cmd_max_deg", *CMD_RANGE_DEG, " deg"),
    ParameterRange("cmd_max_rate_dps", 0.0, MAX_CMD_RATE_DPS, " deg/s", low_open=True,
                   wording="finite, > {low:g} and <= {high:g}{unit}"),
)
"""Ranges of the controllers' command limits (``cmd_min_deg < cmd_max_deg`` is checked
apart: a relation, not a range)."""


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
            Time since the previous command (s), finite and > 0.
        fallback_deg : float, optional
            Used instead of the held command when the raw one is not finite (for example the
            prior mean at the current phase); ignored when not finite itself.

        Returns
        -------
        int
            Status bits (``STATUS_CMD_*``) describing what was done.

        Raises
        ------
        FmuParameterError
            If ``dt_s`` is not finite and > 0 (the command is left unchanged).
        """
        if not 0.0 < dt_s < math.inf:
            raise FmuParameterError(f"command limiter: time step must be finite and > 0 s, "
                                    f"got {dt_s!r}")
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
        If ``step_size_s`` is not a positive integer multiple of ``sample_period_s``, or
        needs more than :data:`MAX_SAMPLES_PER_STEP` samples.
    """
    ratio = step_size_s / sample_period_s
    if not 0.0 < ratio <= MAX_SAMPLES_PER_STEP + 0.5:
        raise FmuParameterError(
            f"{fmu}: communication step must be a positive integer multiple of "
            f"sample_period_s={sample_period_s!r} s of at most {MAX_SAMPLES_PER_STEP} "
            f"samples, got {step_size_s!r} s"
        )
    n = round(ratio)
    if n < 1 or abs(n * sample_period_s - step_size_s) > 1e-9 * max(1.0, step_size_s):
        raise FmuParameterError(
            f"{fmu}: communication step must be a positive integer multiple of "
            f"sample_period_s={sample_period_s!r} s, got {step_size_s!r} s"
        )
    return n
