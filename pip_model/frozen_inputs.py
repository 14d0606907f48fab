"""Frozen-input check: an observed value that stops changing is a fault, not a measurement.

A sensor that hangs, or a bus that keeps delivering its last frame, repeats one value
bit for bit. A live sensor never does for long: its noise changes the value on every sample it
takes. So a value that has stayed identical for longer than ``[filter] frozen_input_s`` is
treated as missing until it changes. The exception is a value at or beyond the channel's
training range: a clipped channel (an unloaded insole at its floor) repeats its clip level
legitimately, for as long as the foot is in the air.

A stuck value is the fault the innovation gate sees worst: frozen at the right moment it is
plausible for a while and corrupts the phase before the gate rejects it (README, "The
sensor-fault campaign").
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def is_frozen(v: float, state: np.ndarray, i: int, limit: int) -> bool:
    """Count channel ``i``'s repeat of ``v`` in ``state`` (updated in place); whether ``v`` is
    now frozen (see :func:`mark_frozen`). Shared with :func:`pip_model.input_screen.screen`."""
    if v == state[0, i]:  # NaN never equals: a missing value resets the count
        state[1, i] += 1.0
    else:
        state[1, i] = 0.0
        state[0, i] = v
    return state[1, i] >= limit and state[2, i] < v < state[3, i]


@njit(cache=True)
def mark_frozen(x: np.ndarray, state: np.ndarray, limit: int, out: np.ndarray) -> bool:
    """Copy ``x`` to ``out`` with the frozen values replaced by NaN; True if any was.

    Parameters
    ----------
    x : ndarray, shape (n,)
        This sample (NaN = missing; not modified).
    state : ndarray, shape (4, n)
        Rows: each channel's previous value and the samples for which it has repeated
        (both updated in place), then the bounds ``lo``, ``hi``: values ``<= lo`` or
        ``>= hi`` are never frozen (clip levels). One array, so that a call unboxes few.
    limit : int
        A value repeated on this many consecutive samples after its first is frozen.
    out : ndarray, shape (n,)
        Receives the checked sample.
    """
    frozen = False
    for i in range(x.size):
        v = x[i]
        if is_frozen(v, state, i, limit):
            out[i] = np.nan
            frozen = True
        else:
            out[i] = v
    return frozen


def new_state(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The ``state`` of :func:`mark_frozen` before the first sample, shape (4, n)."""
    lo = np.asarray(lo, dtype=float)
    return np.vstack([np.full(lo.shape, np.nan), np.zeros(lo.shape), lo,
                      np.asarray(hi, dtype=float)])


def warm_up() -> None:
    """Load (or compile) the kernel before the first real-time step."""
    mark_frozen(np.zeros(1), new_state(np.full(1, -1.0), np.ones(1)), 1, np.empty(1))
