"""Test FMU: a source whose outputs step (and optionally ramp) at ``step_time_s``.

After ``doStep(t, h)`` the outputs hold their value at ``t + h``; after initialisation they hold
the value at the start time. ``y_int`` counts the source's doStep calls, ``y_bool`` is True
once the step has happened.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

DISCRETE = Fmi2Variability.discrete
IN = Fmi2Causality.input
OUT = Fmi2Causality.output


class CosimtestStepSource(Fmi2Slave):
    """Step + ramp source: y = offset + amplitude * [t >= step_time_s] + ramp_per_s * t."""

    description = "cosim test source: step and ramp"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.step_time_s = 0.1
        self.amplitude = 1.0
        self.offset = 0.0
        self.ramp_per_s = 0.0
        self.y = 0.0
        self.y_int = 0
        self.y_bool = False
        for name in ("step_time_s", "amplitude", "offset", "ramp_per_s"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
            )
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("y_int", causality=OUT, variability=DISCRETE))
        self.register_variable(Boolean("y_bool", causality=OUT, variability=DISCRETE))

    def _update(self, t: float) -> None:
        on = t + 1e-9 >= self.step_time_s
        self.y = self.offset + (self.amplitude if on else 0.0) + self.ramp_per_s * t
        self.y_bool = bool(on)

    def exit_initialization_mode(self):
        self._update(0.0)

    def do_step(self, current_time, step_size):
        self.y_int += 1
        self._update(current_time + step_size)
        return True
