"""Exceptions of the PIP model library: one base, subclasses of the right built-ins."""


class PIPError(Exception):
    """Base of every error raised by :mod:`pip_model`."""


class PIPValueError(PIPError, ValueError):
    """An argument, configuration value or input array is invalid."""


class PIPFileError(PIPError, ValueError):
    """A recording or model file is missing, corrupt, truncated or foreign."""


class NotFittedError(PIPError, RuntimeError):
    """A model was used before ``fit``."""
