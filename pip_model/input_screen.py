"""One compiled pass over a controller's inputs: frozen, implausible and missing values.

The PipController judges each communication step's inputs before the estimator sees them:
a value repeated for longer than ``frozen_input_s`` is frozen (:mod:`pip_model.frozen_inputs`,
whose rule this applies), a value outside the plausible range of its channel is a fault, and
NaN / Inf are missing. Each such value reaches the estimator as NaN (missing data). One
compiled loop does all three, where three numpy passes cost more than the check is worth on
every 1 ms step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pip_model.frozen_inputs import is_frozen

FROZEN = 1
"""Bit of :func:`screen`'s result: a value was frozen."""
MISSING = 2
"""Bit of :func:`screen`'s result: a value is NaN in the output (missing, frozen or
implausible)."""


@njit(cache=True)
def screen(x: np.ndarray, frozen: np.ndarray, limit: int, bounds: np.ndarray,
           out: np.ndarray) -> int:
    """Copy ``x`` to ``out`` with frozen, implausible and non-finite values as NaN.

    Parameters
    ----------
    x : ndarray, shape (n,)
        This step's inputs (not modified).
    frozen : ndarray, shape (4, n)
        The state of :func:`pip_model.frozen_inputs.mark_frozen` (updated in place): previous
        value, repeats, and the training range ``lo``, ``hi`` inside which a repeated value
        can be frozen.
    limit : int
        Repeats after which a value is frozen; 0 = no frozen check (``frozen`` then untouched).
    bounds : ndarray, shape (2, n)
        Plausible range per channel (``-inf``, ``inf`` for none); a finite value outside it is
        implausible.
    out : ndarray, shape (n,)
        Receives the checked inputs.

    Returns
    -------
    int
        :data:`FROZEN` | :data:`MISSING` bits.
    """
    flags = 0
    for i in range(x.size):
        v = x[i]
        if limit > 0 and is_frozen(v, frozen, i, limit):
            out[i] = np.nan
            flags |= FROZEN | MISSING
            continue
        if np.isfinite(v) and bounds[0, i] <= v <= bounds[1, i]:
            out[i] = v
        else:
            out[i] = np.nan
            flags |= MISSING
    return flags


def warm_up() -> None:
    """Load (or compile) the kernel before the first real-time step."""
    screen(np.zeros(1), np.zeros((4, 1)), 1, np.array([[-1.0], [1.0]]), np.empty(1))
