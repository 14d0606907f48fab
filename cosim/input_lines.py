"""Interpolated inputs: a co-simulation FMU given a line, not a held value, over each step.

FMI 2.0 holds an input constant over a communication step unless the FMU declares
``canInterpolateInputs`` and the host sets derivatives with ``fmi2SetRealInputDerivatives``;
then the FMU uses ``u(t) = u(t_c) + du * (t - t_c)`` over the step from ``t_c``. Held inputs
cost a first-order error in the coupling: a signal passed one step late (Jacobi, or a
feedback connection in Gauss-Seidel order) or one step early (a Gauss-Seidel connection from a
component stepped before, whose newest output is of the step's end) is off by about
``h/2 * du/dt`` on average over the step. A line through the last two output samples of the
source that reached the component makes that second order:

* when the newest sample is of the step's end or later (a Gauss-Seidel connection from a
  component stepped before), the line interpolates between the samples and the FMU is given
  the value the line has at ``t_c``, not the newest sample;
* when it is of ``t_c`` or earlier (Jacobi, feedback, a coarser source in mid-step), the line
  extrapolates.

Which base step the newest sample is of follows from the stepping order and the source's
step (:func:`newest_sample_step`), not from the values, so a source holding a value does not
look like one that has not stepped.

Connection transforms (faults, unit conversions) act on the samples, each as of its own step
and time, once per sample. From a source coarser than the target a fault would see the signal
at the source's steps only (a fault window between two of its samples not seen, a ``delay``
that is not a multiple of the source's step acting as the next multiple, where held the
transforms act at every step of the target), so the master refuses faults on such a
connection; unit conversions, linear and constant, are the same either way.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence
from typing import Any

Transform = Callable[[int, float, float], float]


def newest_sample_step(k: int, source_multiple: int, n_steps: int, algorithm: str,
                       source_stepped_first: bool) -> int:
    """The base step index whose output the master passes on a connection at base step ``k``.

    Parameters
    ----------
    k : int
        Base step of the target's communication point (``t_c = k * step``).
    source_multiple : int
        The source's communication step in base steps.
    n_steps : int
        Base steps of the run (the source's last step ends at the stop time).
    algorithm : {"gauss-seidel", "jacobi"}
        The stepping algorithm.
    source_stepped_first : bool
        Gauss-Seidel: the source comes before the target in the stepping order (so at a
        base step where both are due the source has stepped already).

    Returns
    -------
    int
        Base step index of the sample (``k`` or earlier: extrapolation; later:
        interpolation).
    """
    start = (k // source_multiple) * source_multiple  # the source's step that contains k
    if algorithm == "jacobi":  # the outputs of its last communication point
        return start
    if start == k and not source_stepped_first:  # not stepped yet: its previous step's end
        return k
    return min(start + source_multiple, n_steps)


class InputLines:
    """The interpolated connections into one component and the derivative call's arrays.

    Each connection keeps the last two samples of its source (base step, value after the
    connection's transforms, applied as of that step and its time) that reached the
    component. At each of the component's communication points, :meth:`update` writes the
    line's value at ``t_c`` into the component's input array (set by the master's
    ``fmi2SetReal`` as usual) and its slope into :attr:`derivatives`, given by the
    ``set_derivatives`` function (:attr:`fn`).

    Parameters
    ----------
    connections : sequence of tuple
        Per connection ``(source values, source index, target values, target index,
        transforms, value reference, newest-sample function)``; the function maps the base
        step ``k`` to the step of the sample the source values hold then.
    step_ns : int
        The base step in nanoseconds (a sample of step ``k`` is of ``k * step_ns / 1e9`` s,
        the master's time of that communication point).
    set_derivatives : callable
        The FMU's raw ``fmi2SetRealInputDerivatives``.
    """

    def __init__(self, connections: Sequence[tuple[Any, int, Any, int, Sequence[Transform],
                                                   int, Callable[[int], int]]],
                 step_ns: int, set_derivatives: Any) -> None:
        n = len(connections)
        self.step_ns = step_ns
        self.step_s = step_ns / 1e9
        self.fn = set_derivatives
        self.n = n
        self.vrs = (ctypes.c_uint * n)(*[c[5] for c in connections])
        self.orders = (ctypes.c_int * n)(*([1] * n))
        self.derivatives = (ctypes.c_double * n)()
        self._lines = [[src, si, dst, di, tuple(tr), newest, None, 0.0, None, 0.0]
                       for src, si, dst, di, tr, _vr, newest in connections]

    def take_initial(self) -> None:
        """Record every source's initial output (step 0) as a line's first sample."""
        for line in self._lines:
            line[6], line[7] = 0, self._sample(line, 0)
            line[8] = None

    def _sample(self, line: list, k_sample: int) -> float:
        """The source's output now, the sample of base step ``k_sample``, transformed as of
        that step and its time: a time-dependent fault (a drift, a window) acts on the signal
        at the time the sample is of, not at the earlier step it reached the target in."""
        t_sample_s = k_sample * self.step_ns / 1e9
        v = line[0][line[1]]
        for f in line[4]:
            v = f(k_sample, t_sample_s, v)
        return float(v)

    def update(self, k: int) -> None:
        """At base step ``k`` (time ``t_c``): take new samples, write values and slopes.

        A non-finite sample (a fault, a failed sensor) or slope gives slope 0 and the sample
        nearest to ``t_c`` (the newer one at a tie), held over the step: where the source
        steps with the target, a NaN window on it starts and ends at its own times.
        """
        derivatives = self.derivatives
        h = self.step_s
        for j, line in enumerate(self._lines):
            newest = line[5](k)
            if newest != line[6]:
                line[8], line[9] = line[6], line[7]
                line[6], line[7] = newest, self._sample(line, newest)
            k1, v1, k0, v0 = line[6], line[7], line[8], line[9]
            slope = (v1 - v0) / ((k1 - k0) * h) if k0 is not None else 0.0
            if not math.isfinite(slope):
                line[2][line[3]] = v1 if k1 - k <= k - k0 else v0
                derivatives[j] = 0.0
                continue
            line[2][line[3]] = v1 + (k - k1) * h * slope
            derivatives[j] = slope


class LineSets:
    """Several components' :class:`InputLines` updated and given together, as one slot of
    the stepping loops holds them: a group's components.

    Has the attributes the loops use of one :class:`InputLines` (:meth:`update`, ``fn``
    called as ``fn(c, vrs, n, orders, derivatives)``, ``n``); ``fn`` gives each its own
    arrays and returns the worst status.
    """

    def __init__(self, line_sets: Sequence[InputLines]) -> None:
        self._sets = list(line_sets)
        self.n = sum(lines.n for lines in self._sets)
        self.vrs = self.orders = self.derivatives = None

    def update(self, k: int) -> None:
        for lines in self._sets:
            lines.update(k)

    def fn(self, c: Any, vrs: Any, n: int, orders: Any, derivatives: Any) -> int:
        del vrs, n, orders, derivatives  # each set has its own
        return max(lines.fn(c, lines.vrs, lines.n, lines.orders, lines.derivatives)
                   for lines in self._sets)

