"""FMU script: the baseline ("commercial") ankle controller (pythonfmu; never imported).

Heel-strike-triggered, time-indexed playback of the mean ankle trajectory: a heel strike is a
rising edge of ``heel_pressure_mbar`` through ``heel_strike_threshold_mbar`` (re-armed below
``threshold - hysteresis``, at most one per ``min_stride_s``); from it, the phase advances at
``100 % / stride duration``, where the stride duration is the previous measured stride (when
``adapt_stride_duration``) clamped to [0.5, 2] x the nominal one, else the nominal one. Past
100 % the playback holds its end. The trajectory (``resources/baseline_trajectory.npz``:
``ankle_angle_deg`` over evenly spaced phase 0..100 %, ``mean_stride_duration_s``) is written by
the build from the PIP model's prior mean. The command passes the same safety stage as the PIP
controller (finite, clipped, slew-rate limited).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real

from fmu_src.runtime import (
    CONTROLLER_STATUS_BITS,
    STATUS_INPUT_MISSING,
    CommandLimitedSlave,
    FmuParameterError,
    ParameterRange,
    require,
    require_int32,
)

TRAJECTORY_RESOURCE = "baseline_trajectory.npz"
_FMU = "BaselineController"
STRIDE_DURATION_RANGE_S = (0.2, 10.0)
"""Range of ``stride_duration_s`` (s)."""
MAX_MIN_STRIDE_S = 10.0
"""Longest ``min_stride_s`` (s)."""
MAX_PRESSURE_MBAR = 1e5
"""Largest magnitude of a plausible heel pressure, and of the pressure thresholds (mbar): a
heel pressure beyond it is missing data (the baseline has no training range)."""
PLAYBACK_RANGES = (
    ParameterRange("stride_duration_s", *STRIDE_DURATION_RANGE_S, " s"),
    ParameterRange("heel_strike_threshold_mbar", -MAX_PRESSURE_MBAR, MAX_PRESSURE_MBAR,
                   " mbar"),
    ParameterRange("heel_strike_hysteresis_mbar", 0.0, MAX_PRESSURE_MBAR, " mbar"),
    ParameterRange("min_stride_s", 0.0, MAX_MIN_STRIDE_S, " s", low_open=True),
)
"""Ranges of the playback's parameters (the command limits' are the base class's)."""
STATUS_WAITING_FOR_HEEL_STRIKE = 1 << 21
"""No heel strike seen yet: the command holds the trajectory's start (heel-strike posture)."""
STATUS_PLAYBACK_ENDED = 1 << 22
"""The stride lasted longer than the playback: the command holds the trajectory's end."""


def _load_trajectory(resources: str | None) -> tuple[np.ndarray, float]:
    if resources is None:
        raise FileNotFoundError(f"{_FMU}: no resources folder was given to the FMU instance")
    path = Path(resources) / TRAJECTORY_RESOURCE
    if not path.is_file():
        raise FileNotFoundError(f"{_FMU}: trajectory resource missing: expected {path}, got "
                                "no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            traj = np.array(data["ankle_angle_deg"], dtype=float)
            stride = float(data["mean_stride_duration_s"])
    except Exception as exc:  # report any corrupt file readably
        raise ValueError(f"{_FMU}: {path.name} is not a valid trajectory file: {exc}") from exc
    if traj.ndim != 1 or traj.size < 2 or not np.all(np.isfinite(traj)):
        raise ValueError(f"{_FMU}: {path.name}: ankle_angle_deg must be a finite 1-D array of "
                         f">= 2 points, got shape {traj.shape}")
    if not (math.isfinite(stride) and stride > 0):
        raise ValueError(f"{_FMU}: {path.name}: mean_stride_duration_s must be > 0, "
                         f"got {stride!r}")
    return traj, stride


class BaselineController(CommandLimitedSlave):
    """Heel-strike-triggered playback of the mean ankle trajectory."""

    FMU_NAME = _FMU

    author = "pipcosim"
    description = ("Baseline ankle controller: heel-strike-triggered, time-indexed playback of "
                   "the mean ankle trajectory, with the PIP controller's command limits")
    FMU_STATE_SUPPORTED = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._traj, nominal = _load_trajectory(self.resources)
        self.stride_duration_s = nominal
        self.adapt_stride_duration = True
        self.heel_strike_threshold_mbar = 100.0
        self.heel_strike_hysteresis_mbar = 60.0
        self.min_stride_s = 0.4
        self.heel_pressure_mbar = math.nan
        self._out = [0.0, 0.0]  # command (deg), phase (%)
        self._status = STATUS_WAITING_FOR_HEEL_STRIKE
        self._limiter = None
        self._t_hs = math.nan  # time of the last heel strike (s)
        self._duration = nominal
        self._armed = True

        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real(
            "stride_duration_s", description="Nominal stride duration (s), in [0.2, 10]; "
            "default: the training mean", **par))
        self.register_variable(Boolean(
            "adapt_stride_duration", description="Use the previous measured stride duration "
            "(clamped to 0.5..2 x nominal)", **par))
        self.register_variable(Real(
            "heel_strike_threshold_mbar", description="Heel pressure rising through this "
            "(mbar) is a heel strike; finite, |x| <= 1e5", **par))
        self.register_variable(Real(
            "heel_strike_hysteresis_mbar", description="Re-arm below threshold minus this "
            "(mbar), in [0, 1e5]", **par))
        self.register_variable(Real(
            "min_stride_s", description="Refractory time between heel strikes (s), in (0, 10]",
            **par))
        self._register_command_limits(par)
        self.register_variable(Real(
            "heel_pressure_mbar", causality=Fmi2Causality.input,
            description="Heel insole pressure (mbar); NaN/Inf or |x| > 1e5 = missing"))
        out = dict(causality=Fmi2Causality.output)
        self.register_variable(Real(
            "ankle_angle_cmd_deg", description="Ankle-angle command (deg), finite and within "
            "limits", getter=lambda: self._out[0], **out))
        self.register_variable(Real(
            "phase_pct", description="Playback phase (%), 0..100",
            getter=lambda: self._out[1], **out))
        bits = dict(CONTROLLER_STATUS_BITS)
        bits.pop("ESTIMATOR_ERROR")
        bits["WAITING_FOR_HEEL_STRIKE"] = STATUS_WAITING_FOR_HEEL_STRIKE
        bits["PLAYBACK_ENDED"] = STATUS_PLAYBACK_ENDED
        self.register_variable(Integer(
            "status", description="Status bit field (0 = nominal): "
            + ", ".join(f"{v}={k}" for k, v in bits.items()),
            variability=Fmi2Variability.discrete, getter=lambda: self._status, **out))


    @classmethod
    def parameter_ranges(cls) -> tuple[ParameterRange, ...]:
        """The command limits' ranges and :data:`PLAYBACK_RANGES`."""
        return (*super().parameter_ranges(), *PLAYBACK_RANGES)

    def _check_parameters(self) -> None:
        """Refuse a parameter outside its documented range (at initialization and for a
        restored state), naming it, its range and its value."""
        self._check_ranges(PLAYBACK_RANGES)

    def _configure(self):
        self._check_parameters()
        self._duration = float(self.stride_duration_s)
        self._limiter = self._command_limiter(self._at(0.0))
        self._out[0] = self._limiter.last_deg

    def _at(self, phase_pct: float) -> float:
        """Trajectory value at a phase in [0, 100] (linear interpolation, periodic grid)."""
        traj = self._traj
        n = traj.size
        x = phase_pct / 100.0 * n
        i = int(x)
        frac = x - i
        i %= n
        return float(traj[i] + frac * (traj[(i + 1) % n] - traj[i]))

    def _step(self, current_time, step_size):
        if not 0.0 < step_size < math.inf:  # (a non-finite time is refused by GuardedSlave)
            raise FmuParameterError(f"{_FMU}: communication step must be finite and > 0 s, "
                                    f"got {step_size!r} s at t={current_time!r} s")
        p = self.heel_pressure_mbar
        status = 0
        if not abs(p) <= MAX_PRESSURE_MBAR:  # NaN, Inf or implausible: missing
            status |= STATUS_INPUT_MISSING
        else:
            if p < self.heel_strike_threshold_mbar - self.heel_strike_hysteresis_mbar:
                self._armed = True
            elif (p >= self.heel_strike_threshold_mbar and self._armed
                  and not (current_time - self._t_hs < self.min_stride_s)):
                self._armed = False
                if math.isfinite(self._t_hs) and self.adapt_stride_duration:
                    nominal = float(self.stride_duration_s)
                    measured = current_time - self._t_hs
                    self._duration = min(max(measured, 0.5 * nominal), 2.0 * nominal)
                self._t_hs = current_time
        t = current_time + step_size
        if math.isfinite(self._t_hs):
            phase = 100.0 * (t - self._t_hs) / self._duration
            if phase >= 100.0:
                phase = 100.0
                status |= STATUS_PLAYBACK_ENDED
        else:
            phase = 0.0
            status |= STATUS_WAITING_FOR_HEEL_STRIKE
        status |= self._limiter.apply(self._at(phase), step_size)
        self._out[0] = self._limiter.last_deg
        self._out[1] = phase
        self._status = status
        return True

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_bc"] = (list(self._out), self._status, self._t_hs, self._duration, self._armed,
                        self._limiter.last_deg if self._limiter is not None else None)
        return state

    def _restore_state(self, state):
        state = dict(state)
        out, status, t_hs, duration, armed, last = state.pop("_bc")
        super()._restore_state(state)
        self._out[:] = out
        require_int32(status, "the state's status word")
        self._status, self._t_hs, self._duration, self._armed = status, t_hs, duration, armed
        self._check_parameters()
        require(isinstance(duration, (int, float)) and 0.0 < duration < math.inf, _FMU,
                "state's stride duration", "finite and > 0 s", duration)
        limiter = self._restored_limiter(last, self._out[0])
        if self._limiter is not None:
            self._limiter = limiter
