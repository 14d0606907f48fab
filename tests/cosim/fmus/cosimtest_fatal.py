"""Test FMU: raises a Python exception in exit_initialization_mode (pythonfmu -> fmi2Fatal)."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class CosimtestFatal(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        raise RuntimeError("broken on purpose")

    def do_step(self, current_time, step_size):
        return True
