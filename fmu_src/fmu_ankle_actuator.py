"""FMU script: the ankle actuator plant (pythonfmu; copied into the FMU, never imported).

Wraps :class:`plant_models.actuator.AnkleActuator` (motor, gearbox, series spring, drive
controller, CAN link). Each ``doStep`` integrates with internal steps of ``internal_step_s``
(finer than the communication step); the CAN link delays, jitters and drops commands.
"""

from __future__ import annotations

import math

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real

from fmu_src.runtime import (
    MAX_SAMPLES_PER_STEP,
    FmuParameterError,
    GuardedSlave,
    ParameterRange,
    seed_range,
)

_FMU = "AnkleActuator"
MAX_SPRING_STIFFNESS_NM_PER_RAD = 1e5
"""Stiffest series spring (N.m/rad): with the default 0.01 kg.m^2 foot its natural frequency
``sqrt(k / J_f)`` is 503 Hz (3.2 krad/s), a fifth of the Nyquist frequency of the default
0.2 ms internal step, where the trapezoidal update (and the explicit hard-stop and friction
terms beside it) still resolve the spring; 170 x the default 600 N.m/rad."""
INTERNAL_STEP_RANGE_S = (1e-6, 1e-2)
"""Range of ``internal_step_s`` (s), the plant's own."""
MAX_CAN_DELAY_S = 10.0
"""Largest ``can_latency_s`` and ``can_jitter_s`` (s), the CAN link's own."""
MAX_CAN_BURST_S = 1e6
"""Longest ``can_burst_s`` (s), the CAN link's own."""
PARAMETER_RANGES = (
    ParameterRange("can_latency_s", 0.0, MAX_CAN_DELAY_S, " s"),
    ParameterRange("can_jitter_s", 0.0, MAX_CAN_DELAY_S, " s"),
    ParameterRange("can_burst_s", 0.0, MAX_CAN_BURST_S, " s"),
    ParameterRange("spring_stiffness_Nm_per_rad", 0.0, MAX_SPRING_STIFFNESS_NM_PER_RAD,
                   " N.m/rad", low_open=True),
    ParameterRange("internal_step_s", *INTERNAL_STEP_RANGE_S, " s"),
    ParameterRange("can_loss_probability", 0.0, 1.0, high_open=True,
                   wording="in {interval}"),
    seed_range("seed"),
)
"""Ranges of the actuator's parameters, checked in this order at initialization."""
_OUTPUTS = (
    ("ankle_angle_deg", "Ankle joint angle (deg), positive dorsiflexion"),
    ("spring_torque_Nm", "Series-spring torque at the ankle (N.m), positive dorsiflexion"),
    ("motor_current_A", "Motor (q-axis) current (A)"),
    ("motor_temperature_C", "Winding temperature (degC)"),
)


class AnkleActuator(GuardedSlave):
    """Series-elastic ankle actuator behind a CAN link."""

    FMU_NAME = _FMU

    author = "pipcosim"
    description = ("Powered ankle actuator: motor, gearbox, series elastic spring, drive "
                   "controller and CAN command link (latency, jitter, loss)")
    FMU_STATE_SUPPORTED = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ankle_angle_cmd_deg = 0.0
        self.load_torque_Nm = 0.0
        self.can_latency_s = 0.002
        self.can_jitter_s = 0.0
        self.can_loss_probability = 0.0
        self.can_burst_s = 0.0
        self.spring_stiffness_Nm_per_rad = 600.0
        self.internal_step_s = 2e-4
        self.seed = 0
        self._out = np.zeros(len(_OUTPUTS))
        self._act = None

        self.register_variable(Real(
            "ankle_angle_cmd_deg", causality=Fmi2Causality.input,
            description="Ankle-angle command (deg), sent over the CAN link; NaN/Inf = lost"))
        self.register_variable(Real(
            "load_torque_Nm", causality=Fmi2Causality.input,
            description="External load torque on the ankle (N.m), positive dorsiflexion; "
            "NaN/Inf = 0"))
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real(
            "can_latency_s", description="CAN command latency (s), in [0, 10]", **par))
        self.register_variable(Real(
            "can_jitter_s", description="CAN latency jitter (s), in [0, 10]", **par))
        self.register_variable(Real(
            "can_loss_probability", description="Probability that a CAN command frame is "
            "lost, in [0, 1)", **par))
        self.register_variable(Real(
            "can_burst_s", description="Duration of a loss burst (s), in [0, 1e6]; 0 = "
            "independent frame losses", **par))
        self.register_variable(Real(
            "spring_stiffness_Nm_per_rad", description="Series spring stiffness (N.m/rad), "
            "in (0, 1e5]: at most 170 x the default, a spring-foot natural frequency of 503 Hz "
            "with the default foot, a fifth of the default internal step's Nyquist frequency, "
            "which the integration still resolves", **par))
        self.register_variable(Real(
            "internal_step_s", description="Internal integration step (s), in [1e-6, 1e-2] and "
            "<= the communication step (of at most 3.6e6 internal steps)", **par))
        self.register_variable(Integer(
            "seed", description="Seed of the CAN jitter / loss randomness (>= 0)", **par))
        for i, (name, what) in enumerate(_OUTPUTS):
            self.register_variable(Real(name, causality=Fmi2Causality.output, description=what,
                                        getter=lambda i=i: self._out[i]))


    @classmethod
    def parameter_ranges(cls) -> tuple[ParameterRange, ...]:
        """:data:`PARAMETER_RANGES`."""
        return PARAMETER_RANGES

    def _configure(self):
        from plant_models.actuator import AnkleActuator as Plant
        from plant_models.actuator_params import ActuatorParameters

        self._check_ranges(PARAMETER_RANGES)
        try:
            params = ActuatorParameters(
                spring_stiffness_Nm_per_rad=float(self.spring_stiffness_Nm_per_rad))
            self._act = Plant(params=params, can_latency_s=float(self.can_latency_s),
                              can_jitter_s=float(self.can_jitter_s),
                              can_loss_probability=float(self.can_loss_probability),
                              can_burst_s=float(self.can_burst_s),
                              seed=int(self.seed), internal_step_s=float(self.internal_step_s))
        except ValueError as exc:
            raise ValueError(f"{_FMU}: invalid actuator parameters: {exc}") from exc
        # at rest after reset: initial angle, unloaded spring, no current, ambient temperature
        self._take({"ankle_angle_deg": 0.0, "spring_torque_Nm": 0.0, "motor_current_A": 0.0,
                    "motor_temperature_C": params.ambient_C})
        self._record_built_with()

    def _take(self, result) -> None:
        out = self._out
        for i, (name, _) in enumerate(_OUTPUTS):
            out[i] = result[name]

    def _step(self, current_time, step_size):
        if step_size < self.internal_step_s * (1.0 - 1e-9):
            raise ValueError(f"{_FMU}: communication step {step_size!r} s is shorter than "
                             f"internal_step_s={self.internal_step_s!r} s")
        if not step_size / self.internal_step_s <= MAX_SAMPLES_PER_STEP + 0.5:
            raise FmuParameterError(
                f"{_FMU}: communication step must be finite and at most "
                f"{MAX_SAMPLES_PER_STEP} internal steps of internal_step_s="
                f"{self.internal_step_s!r} s, got {step_size!r} s")
        # (the plant checks that the step is a whole multiple of internal_step_s)
        cmd = self.ankle_angle_cmd_deg
        load = self.load_torque_Nm
        if not math.isfinite(load):
            load = 0.0
        if not math.isfinite(cmd):
            cmd = math.nan  # the link treats a non-finite command as a lost frame
        self._take(self._act.step(step_size, cmd, load))
        return True

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        act = self._act.get_state() if self._act is not None else None
        if act is not None:
            act = {k: np.array(v, copy=True) for k, v in act.items()}
        state["_aa"] = (act, self._out.copy())
        return state

    def _restore_state(self, state):
        state = dict(state)
        act, out = state.pop("_aa")
        super()._restore_state(state)
        self._check_built_with()  # the model was built from the initialization's values
        if act is not None and self._act is not None:
            self._act.set_state(act)
        self._out[:] = out
