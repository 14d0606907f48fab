"""Wall-clock pacing of the stepping loop (real-time runs) and its step-deadline statistics.

In a run paced at factor ``f`` (1 = real time), base step ``k`` starts no earlier than
``t0 + k * h / f`` of wall time and is due at ``t0 + (k + 1) * h / f``: by then its outputs
must exist, as they would for hardware on a bus. A step that finishes later has missed its
deadline; the steps after it start at once (no step is skipped) until the loop is back on
time. The lateness of each step (finish minus deadline; negative = time to spare) is what a
hardware-in-the-loop rig would see.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

N_WORST_RUNS = 10
SPIN_NS = 200_000
"""The last 200 us of a wait are spun, not slept: a sleep overshoots by 50-100 us on Linux.

Spinning the whole wait (never sleeping at 1 ms steps) was tried: on the 3-FMU prosthesis
system, alternated 10 s runs, it made fewer steps late in all 5 pairs on a moderately loaded
host (14-21 -> 5.5-8 %; with the gait source computing ahead 3.3 -> 1.2 % and 19.8 -> 5.7 %)
but in only 1 of 4 pairs on a heavily loaded one (16.7-27.9 -> 18.5-35.8 %), and it keeps a
core busy: not adopted."""


def wait_until(deadline_ns: int) -> None:
    """Return at ``time.perf_counter_ns() >= deadline_ns`` (sleep, then spin the last
    :data:`SPIN_NS`)."""
    pc = time.perf_counter_ns
    remaining = deadline_ns - pc()
    if remaining > SPIN_NS:
        time.sleep((remaining - SPIN_NS) / 1e9)
    while pc() < deadline_ns:
        pass


def run_paced(loop: Callable[..., None], loop_args: tuple[Any, ...], k0: int, k1: int,
              t0_ns: int, period_ns: float, lateness_ns: np.ndarray) -> int:
    """Run base steps ``k0 <= k < k1`` one by one, each not before its wall-clock start.

    Parameters
    ----------
    loop : callable
        ``loop(slots, k_start, k_end, *rest)``, the master's stepping loop.
    loop_args : tuple
        ``(slots, n_steps, step_ns, rec_m, rec_pairs, publish, logs)`` for ``loop``.
    k0, k1 : int
        Steps to run.
    t0_ns : int
        Wall-clock start of step 0 (``time.perf_counter_ns``).
    period_ns : float
        Wall time per base step, ``step_ns / real_time_factor``.
    lateness_ns : ndarray of int64, shape (n_steps,)
        Filled at ``k0 .. k1 - 1``: each step's finish minus its deadline.

    Returns
    -------
    int
        Wall time spent waiting for the steps' starts (ns); when a step raises, the exception
        carries the wait so far as ``paced_wait_ns``.
    """
    slots, *rest = loop_args
    pc = time.perf_counter_ns
    waited = 0
    for k in range(k0, k1):
        start = t0_ns + int(k * period_ns)
        now = pc()
        if now < start:
            wait_until(start)
            waited += pc() - now
        try:
            loop(slots, k, k + 1, *rest)
        except BaseException as exc:  # a step ended the run: the caller still needs the wait
            exc.paced_wait_ns = waited  # type: ignore[attr-defined]
            raise
        lateness_ns[k] = pc() - (t0_ns + int((k + 1) * period_ns))
    return waited


def deadline_stats(lateness_ns: np.ndarray, step_s: float, factor: float) -> dict[str, Any]:
    """How a paced run kept its step deadlines.

    Parameters
    ----------
    lateness_ns : ndarray of int, shape (n_steps,)
        Finish minus deadline of each base step (negative = on time, with that much to spare).
    step_s : float
        Base step (simulated seconds).
    factor : float
        Real-time factor the run was paced at.

    Returns
    -------
    dict
        ``target_factor``, ``n_steps``, ``missed`` (steps finished after their deadline),
        ``missed_share``, ``lateness_us`` (p50 / p99 / max; negative = spare time),
        ``worst_step_time_s`` (simulated start time of the latest step),
        ``longest_late_run_steps`` and ``late_runs`` (maximal runs of consecutive late steps:
        one stall and the catching up after it), ``worst_late_runs`` (up to
        :data:`N_WORST_RUNS` of them by their maximum lateness: ``start_s``, ``steps``,
        ``max_lateness_us``; where the stalls are).
    """
    lat = np.asarray(lateness_ns, dtype=np.int64)
    late = lat > 0
    n = int(lat.size)
    runs = 0
    longest = 0
    worst = []
    if late.any():
        edges = np.diff(np.concatenate(([0], late.astype(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        runs = int(starts.size)
        longest = int((ends - starts).max())
        peak = np.maximum.reduceat(lat, starts)
        for j in np.argsort(-peak, kind="stable")[:N_WORST_RUNS]:
            worst.append({"start_s": float(starts[j] * step_s), "steps": int(ends[j] - starts[j]),
                          "max_lateness_us": float(peak[j] / 1e3)})
    us = lat / 1e3
    return {
        "target_factor": float(factor),
        "n_steps": n,
        "missed": int(late.sum()),
        "missed_share": float(late.mean()) if n else float("nan"),
        "lateness_us": {
            "p50": float(np.percentile(us, 50)) if n else float("nan"),
            "p99": float(np.percentile(us, 99)) if n else float("nan"),
            "max": float(us.max()) if n else float("nan"),
        },
        "worst_step_time_s": float(int(np.argmax(lat)) * step_s) if n else None,
        "late_runs": runs,
        "longest_late_run_steps": longest,
        "worst_late_runs": worst,
    }


def describe(stats: dict[str, Any]) -> str:
    """One line of :func:`deadline_stats`: late steps, late runs, lateness p50 / p99 / max."""
    if not stats["n_steps"]:  # a run that an FMU ended at its first step
        return "no step was paced"
    lat = stats["lateness_us"]
    return (f"{stats['missed']} of {stats['n_steps']} steps late "
            f"({100 * stats['missed_share']:.2f} %), {stats['late_runs']} late runs, the "
            f"longest {stats['longest_late_run_steps']} steps; lateness p50 {lat['p50']:.0f} us, "
            f"p99 {lat['p99']:.0f} us, max {lat['max']:.0f} us (step at "
            f"t = {stats['worst_step_time_s']:g} s)")
