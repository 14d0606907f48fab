"""Test FMU that loads scipy's LAPACK (and with it scipy's libgfortran) on instantiation.

Output ``y``: the Cholesky factor's first entry of ``[[u + 4, 1], [1, 3]]`` (``u`` an input),
computed by LAPACK on every doStep.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class CosimtestLapack(Fmi2Slave):
    """A doStep through scipy.linalg."""

    description = "cosim test FMU calling LAPACK"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        import scipy.linalg  # the first import of scipy's LAPACK may be this one

        self._cholesky = scipy.linalg.cholesky
        self.u = 0.0
        self.y = 2.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = float(self._cholesky([[self.u + 4.0, 1.0], [1.0, 3.0]])[0, 0])
        return True
