"""Exceptions of the co-simulation package: one base, subclasses of the right built-ins."""


class CosimError(Exception):
    """Base of every error raised by :mod:`cosim`."""


class CosimValueError(CosimError, ValueError):
    """A system file, configuration value or variable name is invalid."""


class CosimRuntimeError(CosimError, RuntimeError):
    """An FMU call or a co-simulation run failed."""
