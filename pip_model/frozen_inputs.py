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


@njit(cache=True)
def mark_frozen(
    x: np.ndarray,
    last: np.ndarray,
    count: np.ndarray,
    limit: int,
    lo: np.ndarray,
    hi: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Copy ``x`` to ``out`` with the frozen values replaced by NaN; True if any was.

    Parameters
    ----------
    x : ndarray, shape (n,)
        This sample (NaN = missing; not modified).
    last : ndarray, shape (n,)
        Each channel's previous value (updated in place).
    count : ndarray of float, shape (n,)
        Samples for which each channel has repeated ``last`` (updated in place).
    limit : int
        A value repeated on this many consecutive samples after its first is frozen.
    lo, hi : ndarray, shape (n,)
        Values ``<= lo`` or ``>= hi`` are never frozen (clip levels).
    out : ndarray, shape (n,)
        Receives the checked sample.
    """
    frozen = False
    for i in range(x.size):
        v = x[i]
        if v == last[i]:  # NaN never equals: a missing value resets the count
            count[i] += 1.0
        else:
            count[i] = 0.0
            last[i] = v
        if count[i] >= limit and lo[i] < v < hi[i]:
            out[i] = np.nan
            frozen = True
        else:
            out[i] = v
    return frozen


def warm_up() -> None:
    """Load (or compile) the kernel before the first real-time step."""
    one = np.zeros(1)
    mark_frozen(one, one.copy(), one.copy(), 1, one - 1.0, one + 1.0, np.empty(1))
