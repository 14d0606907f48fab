"""Test FMU: counts its doStep calls and records their times, to check stepping.

Outputs: ``calls`` (doStep count), ``last_time_s`` / ``last_step_s`` (arguments of the last
doStep), ``gaps`` (calls whose ``current_time`` differed from the previous ``t + h`` by more
than 1e-12 s), ``acc`` (integral of input ``u`` over time, ZOH). Parameter ``fail_at_s``: when
positive, doStep fails (returns fmi2Error, after logging) once ``current_time >= fail_at_s``.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

DISCRETE = Fmi2Variability.discrete
IN = Fmi2Causality.input
OUT = Fmi2Causality.output


class CosimtestCounter(Fmi2Slave):
    """A coarse-step counter and integrator."""

    description = "cosim test step counter"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_at_s = -1.0
        self.u = 0.0
        self.calls = 0
        self.gaps = 0
        self.last_time_s = -1.0
        self.last_step_s = 0.0
        self.acc = 0.0
        self.register_variable(
            Real("fail_at_s", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Integer("calls", causality=OUT, variability=DISCRETE))
        self.register_variable(Integer("gaps", causality=OUT, variability=DISCRETE))
        self.register_variable(Real("last_time_s", causality=Fmi2Causality.output))
        self.register_variable(Real("last_step_s", causality=Fmi2Causality.output))
        self.register_variable(Real("acc", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if 0.0 < self.fail_at_s <= current_time + 1e-12:
            self.log(f"counter refuses to step at t={current_time}", status=Fmi2Status.error)
            return False
        if self.calls > 0 and abs(current_time - (self.last_time_s + self.last_step_s)) > 1e-12:
            self.gaps += 1
        self.calls += 1
        self.last_time_s = current_time
        self.last_step_s = step_size
        self.acc += self.u * step_size
        return True
