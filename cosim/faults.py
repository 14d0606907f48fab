"""Fault injection for the co-simulation master (issue 6).

The master (:mod:`cosim.master`) imports this module when a system file has ``[[faults]]`` and
calls :func:`build_transforms` (signal faults, applied on connections between the get of the
source and the set of the target) and :func:`build_start_overrides` (faults on the actuator's
CAN link, which become start values of the actuator FMU's parameters).

Signal fault kinds (each also takes ``signal``, ``start_s``, ``end_s``; random ones ``seed``):

=========  ==============================  ===============================================
kind       settings                        value while active (``start_s <= t < end_s``)
=========  ==============================  ===============================================
dropout    ``mode`` = nan | zero | hold    NaN, 0, or the last value before the window
stuck      ``value`` (optional)            ``value``, default the last value before it
bias       ``offset``                      ``x + offset``
drift      ``rate_per_s``                  ``x + rate_per_s * (t - start_s)``
gain       ``factor``                      ``x * factor``
noise      ``sd``, ``seed``                ``x + sd * N(0, 1)``
spikes     ``amplitude``, ``rate_hz``,     ``x + amplitude * (+-1)`` with probability
           ``seed``                        ``rate_hz * dt`` per call (dt: time since the
                                           previous call), else ``x``
delay      ``delay_s``                     ``x`` of ``round(delay_s / step)`` base steps ago
quantize   ``step``                        ``step * round(x / step)``
=========  ==============================  ===============================================

CAN-link kinds (``signal`` names the actuator component, for example ``"plant"``); they set
FMU parameters for the whole run (the window is ignored: the actuator FMU has no time-varying
CAN settings, which is reported as an error if a finite ``end_s`` or a ``start_s > 0`` is
given): ``can_latency`` (``latency_s`` -> ``can_latency_s``), ``can_jitter`` (``jitter_s`` ->
``can_jitter_s``), ``can_loss`` (``probability`` -> ``can_loss_probability`` and/or ``burst_s``
-> ``can_burst_s``).

``signal`` of a signal fault is a connection source ``"comp.var"`` (every connection from it)
or one connection ``"comp.var->comp2.var2"``: faults act on what a component receives.

Determinism: random transforms draw from ``numpy.random.default_rng(seed)``; the default seed
is a stable CRC32 hash of the fault's index, signal and kind. Every transform has ``reset()``
that restores its initial state (a second run with the same transforms gives the same values).
"""

from __future__ import annotations

import math
import zlib
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosim.errors import CosimValueError
from cosim.system import FaultConfig, SystemConfig

SIGNAL_KINDS = ("dropout", "stuck", "bias", "drift", "gain", "noise", "spikes", "delay",
                "quantize")
CAN_KINDS = ("can_latency", "can_jitter", "can_loss")
FAULT_KINDS = SIGNAL_KINDS + CAN_KINDS
DROPOUT_MODES = ("nan", "zero", "hold")

#: settings each kind accepts (besides ``seed`` for the random ones)
SETTINGS: Mapping[str, tuple[str, ...]] = {
    "dropout": ("mode",),
    "stuck": ("value",),
    "bias": ("offset",),
    "drift": ("rate_per_s",),
    "gain": ("factor",),
    "noise": ("sd", "seed"),
    "spikes": ("amplitude", "rate_hz", "seed"),
    "delay": ("delay_s",),
    "quantize": ("step",),
    "can_latency": ("latency_s",),
    "can_jitter": ("jitter_s",),
    "can_loss": ("probability", "burst_s"),
}

#: CAN fault setting -> actuator FMU parameter
CAN_PARAMETERS: Mapping[str, str] = {
    "latency_s": "can_latency_s",
    "jitter_s": "can_jitter_s",
    "probability": "can_loss_probability",
    "burst_s": "can_burst_s",
}


# --------------------------------------------------------------------------- transforms


class FaultTransform:
    """Base of the connection transforms: ``f(k, t_s, value) -> value``, active in a window.

    Parameters
    ----------
    start_s, end_s : float
        Active for ``start_s <= t_s < end_s``.
    """

    def __init__(self, start_s: float = 0.0, end_s: float = math.inf) -> None:
        self.start_s = float(start_s)
        self.end_s = float(end_s)
        self.reset()

    def reset(self) -> None:
        """Restore the initial state (nothing to restore in stateless faults)."""

    def active(self, t_s: float) -> bool:
        # t_s = k * step_ns / 1e9 exactly; a tiny tolerance keeps 0.3 >= 0.30000000000000004
        return self.start_s - 1e-12 <= t_s < self.end_s - 1e-12

    def apply(self, k: int, t_s: float, value: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def observe(self, k: int, t_s: float, value: float) -> None:
        """Called with the clean value while inactive (stateful faults keep history)."""

    def __call__(self, k: int, t_s: float, value: float) -> float:
        if self.active(t_s):
            return self.apply(k, t_s, value)
        self.observe(k, t_s, value)
        return value

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({fields})"


class Dropout(FaultTransform):
    """Signal lost: NaN (``mode="nan"``), 0 (``"zero"``) or the last value before (``"hold"``;
    the first value seen if the window starts at the first call)."""

    def __init__(self, mode: str = "nan", start_s: float = 0.0, end_s: float = math.inf):
        if mode not in DROPOUT_MODES:
            raise CosimValueError(f"dropout.mode: expected one of {DROPOUT_MODES}, got {mode!r}")
        self.mode = mode
        super().__init__(start_s, end_s)

    def reset(self) -> None:
        self._last: float | None = None

    def observe(self, k, t_s, value):
        self._last = value

    def apply(self, k, t_s, value):
        if self.mode == "nan":
            return math.nan
        if self.mode == "zero":
            return 0.0
        if self._last is None:
            self._last = value
        return self._last


class Stuck(FaultTransform):
    """Signal stuck at ``value`` (default: the last value before the window)."""

    def __init__(self, value: float | None = None, start_s: float = 0.0,
                 end_s: float = math.inf):
        self.value = None if value is None else float(value)
        super().__init__(start_s, end_s)

    def reset(self) -> None:
        self._last: float | None = None

    def observe(self, k, t_s, value):
        self._last = value

    def apply(self, k, t_s, value):
        if self.value is not None:
            return self.value
        if self._last is None:
            self._last = value
        return self._last


class Bias(FaultTransform):
    """Constant offset: ``x + offset``."""

    def __init__(self, offset: float, start_s: float = 0.0, end_s: float = math.inf):
        self.offset = float(offset)
        super().__init__(start_s, end_s)

    def apply(self, k, t_s, value):
        return value + self.offset


class Drift(FaultTransform):
    """Offset growing from the window start: ``x + rate_per_s * (t - start_s)``."""

    def __init__(self, rate_per_s: float, start_s: float = 0.0, end_s: float = math.inf):
        self.rate_per_s = float(rate_per_s)
        super().__init__(start_s, end_s)

    def apply(self, k, t_s, value):
        return value + self.rate_per_s * (t_s - self.start_s)


class Gain(FaultTransform):
    """Scale error: ``x * factor``."""

    def __init__(self, factor: float, start_s: float = 0.0, end_s: float = math.inf):
        self.factor = float(factor)
        super().__init__(start_s, end_s)

    def apply(self, k, t_s, value):
        return value * self.factor


class Noise(FaultTransform):
    """Additive white Gaussian noise ``x + sd * N(0, 1)``, one draw per active call."""

    def __init__(self, sd: float, seed: int = 0, start_s: float = 0.0, end_s: float = math.inf):
        self.sd = float(sd)
        self.seed = int(seed)
        super().__init__(start_s, end_s)

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def apply(self, k, t_s, value):
        return value + self.sd * float(self._rng.standard_normal())


class Spikes(FaultTransform):
    """Random spikes ``x +- amplitude`` at mean rate ``rate_hz`` (Bernoulli per call with
    probability ``min(1, rate_hz * dt)``, dt the time since the previous call; the sign is
    drawn with equal probability)."""

    def __init__(self, amplitude: float, rate_hz: float, seed: int = 0, start_s: float = 0.0,
                 end_s: float = math.inf):
        self.amplitude = float(amplitude)
        self.rate_hz = float(rate_hz)
        self.seed = int(seed)
        super().__init__(start_s, end_s)

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._t_prev: float | None = None

    def observe(self, k, t_s, value):
        self._t_prev = t_s

    def apply(self, k, t_s, value):
        dt = (t_s - self._t_prev) if self._t_prev is not None else 0.0
        self._t_prev = t_s
        u, s = self._rng.random(2)
        if u < min(1.0, self.rate_hz * dt):
            return value + (self.amplitude if s < 0.5 else -self.amplitude)
        return value


class Delay(FaultTransform):
    """Transport delay by ``delay_steps`` base steps: the value seen at step ``k -
    delay_steps`` (the newest call at or before it; the oldest value kept if the history is
    shorter). The history is kept also while inactive, so the delay starts with real data."""

    def __init__(self, delay_steps: int, start_s: float = 0.0, end_s: float = math.inf):
        if int(delay_steps) < 0:
            raise CosimValueError(f"delay.delay_steps: expected >= 0, got {delay_steps!r}")
        self.delay_steps = int(delay_steps)
        super().__init__(start_s, end_s)

    def reset(self) -> None:
        self._buf: deque[tuple[int, float]] = deque()

    def _push(self, k: int, value: float) -> None:
        buf = self._buf
        buf.append((k, value))
        # keep exactly one entry at or before k - delay_steps
        while len(buf) > 1 and buf[1][0] <= k - self.delay_steps:
            buf.popleft()

    def observe(self, k, t_s, value):
        self._push(k, value)

    def apply(self, k, t_s, value):
        self._push(k, value)
        return self._buf[0][1]


class Quantize(FaultTransform):
    """Quantisation to multiples of ``step``: ``step * round(x / step)`` (NaN stays NaN)."""

    def __init__(self, step: float, start_s: float = 0.0, end_s: float = math.inf):
        if not (math.isfinite(step) and step > 0):
            raise CosimValueError(f"quantize.step: expected a finite number > 0, got {step!r}")
        self.step = float(step)
        super().__init__(start_s, end_s)

    def apply(self, k, t_s, value):
        if not math.isfinite(value):
            return value
        return self.step * round(value / self.step)


# --------------------------------------------------------------------------- validation


def _what(index: int, fault: FaultConfig) -> str:
    return f"faults[{index}] ({fault.kind} on {fault.signal})"


def _num(fault: FaultConfig, index: int, key: str, *, default: Any = None,
         required: bool = True, minimum: float | None = None, maximum: float | None = None,
         lower_open: bool = False, upper_open: bool = False) -> float | None:
    what = f"{_what(index, fault)}: setting {key!r}"
    if key not in fault.settings:
        if required and default is None:
            raise CosimValueError(f"{what} is missing: expected a number")
        return default
    value = fault.settings[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CosimValueError(f"{what}: expected a finite number, got {value!r}")
    lo_bad = minimum is not None and (value <= minimum if lower_open else value < minimum)
    hi_bad = maximum is not None and (value >= maximum if upper_open else value > maximum)
    if lo_bad or hi_bad:
        lo = "" if minimum is None else f"{'>' if lower_open else '>='} {minimum:g}"
        hi = "" if maximum is None else f"{'<' if upper_open else '<='} {maximum:g}"
        expected = " and ".join(x for x in (lo, hi) if x)
        raise CosimValueError(f"{what}: expected {expected}, got {value!r}")
    return float(value)


def default_seed(index: int, fault: FaultConfig) -> int:
    """Stable default seed of fault ``index``: CRC32 of ``"index:signal:kind"``."""
    return zlib.crc32(f"{index}:{fault.signal}:{fault.kind}".encode())


def _seed(fault: FaultConfig, index: int) -> int:
    if "seed" not in fault.settings:
        return default_seed(index, fault)
    s = fault.settings["seed"]
    if isinstance(s, bool) or not isinstance(s, int) or s < 0:
        raise CosimValueError(f"{_what(index, fault)}: setting 'seed': expected an integer "
                              f">= 0, got {s!r}")
    return int(s)


def _check_kind_and_keys(fault: FaultConfig, index: int) -> None:
    if fault.kind not in FAULT_KINDS:
        raise CosimValueError(f"faults[{index}].kind: unknown fault kind {fault.kind!r}; valid "
                              f"kinds are {list(FAULT_KINDS)}")
    unknown = sorted(set(fault.settings) - set(SETTINGS[fault.kind]))
    if unknown:
        raise CosimValueError(f"{_what(index, fault)}: unknown settings {unknown}; {fault.kind} "
                              f"takes {list(SETTINGS[fault.kind])}")


def make_transform(fault: FaultConfig, index: int = 0, step_size_s: float = 0.001
                   ) -> FaultTransform:
    """The transform of one signal fault (settings validated).

    Parameters
    ----------
    fault : FaultConfig
    index : int
        Position of the fault in the system file (error messages, default seed).
    step_size_s : float
        Base communication step (``delay`` counts in base steps).
    """
    _check_kind_and_keys(fault, index)
    w = {"start_s": fault.start_s, "end_s": fault.end_s}
    kind = fault.kind
    if kind == "dropout":
        mode = fault.settings.get("mode", "nan")
        if mode not in DROPOUT_MODES:
            raise CosimValueError(f"{_what(index, fault)}: setting 'mode': expected one of "
                                  f"{list(DROPOUT_MODES)}, got {mode!r}")
        return Dropout(mode, **w)
    if kind == "stuck":
        return Stuck(_num(fault, index, "value", required=False), **w)
    if kind == "bias":
        return Bias(_num(fault, index, "offset"), **w)
    if kind == "drift":
        return Drift(_num(fault, index, "rate_per_s"), **w)
    if kind == "gain":
        return Gain(_num(fault, index, "factor"), **w)
    if kind == "noise":
        return Noise(_num(fault, index, "sd", minimum=0.0), _seed(fault, index), **w)
    if kind == "spikes":
        return Spikes(_num(fault, index, "amplitude"),
                      _num(fault, index, "rate_hz", minimum=0.0), _seed(fault, index), **w)
    if kind == "delay":
        d = _num(fault, index, "delay_s", minimum=0.0)
        steps = d / step_size_s
        if abs(steps - round(steps)) > 1e-6:
            raise CosimValueError(f"{_what(index, fault)}: setting 'delay_s': expected a whole "
                                  f"number of base steps ({step_size_s:g} s), got {d!r}")
        return Delay(int(round(steps)), **w)
    if kind == "quantize":
        return Quantize(_num(fault, index, "step", minimum=0.0, lower_open=True), **w)
    raise CosimValueError(f"{_what(index, fault)}: {kind} is a CAN-link fault, not a signal "
                          "fault")


def _connection_keys(system: SystemConfig) -> list[str]:
    keys: list[str] = []
    for c in system.connections:
        if c.source not in keys:
            keys.append(c.source)
    keys.extend(f"{c.source}->{c.target}" for c in system.connections)
    return keys


def _check_signal(fault: FaultConfig, index: int, system: SystemConfig) -> None:
    valid = _connection_keys(system)
    if fault.signal not in valid:
        raise CosimValueError(
            f"faults[{index}].signal: unknown signal {fault.signal!r} for a {fault.kind} fault; "
            f"valid signals are the outputs that feed a connection (or one connection "
            f"'a.x->b.y'): {valid}"
        )


def _fmu_parameters(system: SystemConfig, component: str) -> list[str] | None:
    """Parameter names of a component's FMU, or None if its description cannot be read."""
    try:
        from cosim.master import read_fmu_info

        info = read_fmu_info(system.component(component).fmu_path)
    except (OSError, CosimValueError):
        return None
    return [v.name for v in info.variables.values() if v.causality == "parameter"]


def validate_faults(faults: Sequence[FaultConfig], system: SystemConfig) -> None:
    """Check kinds, settings and signals of every fault before a run (CosimValueError)."""
    build_transforms(faults, system)
    build_start_overrides(faults, system)


# --------------------------------------------------------------------------- master hooks


def build_transforms(faults: Sequence[FaultConfig], system: SystemConfig
                     ) -> dict[str, list[FaultTransform]]:
    """Connection transforms of the signal faults, keyed like the master expects.

    Every fault (CAN ones included) is validated here, so that a system with any invalid fault
    is refused before an FMU is instantiated.

    Returns
    -------
    dict
        ``"comp.var"`` or ``"comp.var->comp2.var2"`` -> list of transforms in file order.
    """
    out: dict[str, list[FaultTransform]] = {}
    step = system.simulation.step_size_s
    for i, fault in enumerate(faults):
        _check_kind_and_keys(fault, i)
        if fault.kind in CAN_KINDS:
            _can_values(fault, i, system)
            continue
        _check_signal(fault, i, system)
        out.setdefault(fault.signal, []).append(make_transform(fault, i, step))
    return out


def _can_values(fault: FaultConfig, index: int, system: SystemConfig) -> dict[str, float]:
    what = _what(index, fault)
    names = [c.name for c in system.components]
    if fault.signal not in names:
        raise CosimValueError(f"faults[{index}].signal: a {fault.kind} fault names the actuator "
                              f"component, got {fault.signal!r}; components are {names}")
    if fault.start_s > 0 or math.isfinite(fault.end_s):
        raise CosimValueError(f"{what}: CAN-link faults apply to the whole run (FMU "
                              f"parameters); expected no start_s/end_s, got start_s="
                              f"{fault.start_s!r}, end_s={fault.end_s!r}")
    if fault.kind == "can_latency":
        values = {"latency_s": _num(fault, index, "latency_s", minimum=0.0)}
    elif fault.kind == "can_jitter":
        values = {"jitter_s": _num(fault, index, "jitter_s", minimum=0.0)}
    else:
        if "probability" not in fault.settings and "burst_s" not in fault.settings:
            raise CosimValueError(f"{what}: expected setting 'probability' (in [0, 1)) and/or "
                                  f"'burst_s' (>= 0 s), got neither")
        values = {}
        p = _num(fault, index, "probability", required=False, minimum=0.0, maximum=1.0,
                 upper_open=True)
        if p is not None:
            values["probability"] = p
        b = _num(fault, index, "burst_s", required=False, minimum=0.0)
        if b is not None:
            values["burst_s"] = b
    params = _fmu_parameters(system, fault.signal)
    if params is not None:
        for key in values:
            if CAN_PARAMETERS[key] not in params:
                raise CosimValueError(
                    f"{what}: component {fault.signal!r} has no parameter "
                    f"{CAN_PARAMETERS[key]!r} (needed for setting {key!r}); is it the actuator? "
                    f"its parameters are {params}"
                )
    return {CAN_PARAMETERS[k]: v for k, v in values.items()}


def build_start_overrides(faults: Sequence[FaultConfig], system: SystemConfig
                          ) -> dict[str, dict[str, float]]:
    """Start values of the actuator's CAN parameters from the CAN-link faults.

    Returns
    -------
    dict
        component -> {parameter: value}; later faults override earlier ones.
    """
    out: dict[str, dict[str, float]] = {}
    for i, fault in enumerate(faults):
        if fault.kind in CAN_KINDS:
            _check_kind_and_keys(fault, i)
            out.setdefault(fault.signal, {}).update(_can_values(fault, i, system))
    return out
