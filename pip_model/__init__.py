"""Periodic Interaction Primitives (PIP): probabilistic models of one gait cycle.

Pure numpy/scipy; never imports anything FMI.
"""

from pip_model.errors import NotFittedError, PIPError, PIPFileError, PIPValueError

__all__ = ["PIPError", "PIPValueError", "PIPFileError", "NotFittedError"]
