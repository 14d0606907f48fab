"""Test FMU: gain and delay by ``delay_steps`` doStep calls, for Real, Integer and Boolean.

In each doStep the FMU stores its current inputs; afterwards the outputs are the inputs it saw
``delay_steps`` doStep calls earlier (``delay_steps = 0``: the inputs of this very call), times
``gain`` for the Real. Before enough calls the outputs keep their start values (0 / False).
"""

from collections import deque

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

DISCRETE = Fmi2Variability.discrete
IN = Fmi2Causality.input
OUT = Fmi2Causality.output


class CosimtestDelay(Fmi2Slave):
    """Delay-by-N-steps with gain, over Real, Integer and Boolean channels."""

    description = "cosim test delay line"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.delay_steps = 0
        self.gain = 1.0
        self.u = 0.0
        self.u_int = 0
        self.u_bool = False
        self.y = 0.0
        self.y_int = 0
        self.y_bool = False
        self._buffer = None
        self.register_variable(
            Integer("delay_steps", causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("gain", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
        )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Integer("u_int", causality=IN, variability=DISCRETE))
        self.register_variable(Boolean("u_bool", causality=IN, variability=DISCRETE))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("y_int", causality=OUT, variability=DISCRETE))
        self.register_variable(Boolean("y_bool", causality=OUT, variability=DISCRETE))

    def exit_initialization_mode(self):
        self._buffer = deque(maxlen=int(self.delay_steps) + 1)

    def do_step(self, current_time, step_size):
        self._buffer.append((self.u, self.u_int, self.u_bool))
        if len(self._buffer) == self._buffer.maxlen:
            u, u_int, u_bool = self._buffer[0]
            self.y = self.gain * u
            self.y_int = int(u_int)
            self.y_bool = bool(u_bool)
        return True
