"""The actuator's compiled inner loop: bit-identical when interpreted, frames, state."""

import math
from collections import deque

import numpy as np
import pytest

from plant_models.actuator import AnkleActuator
from plant_models.actuator_kernel import advance, due_frames
from plant_models.can_link import CanLink
from plant_models.errors import PlantValueError


def _state(act: AnkleActuator):
    return [a.copy() for a in (act._x, act._ctrl, act._aux, act._energy)]


def test_compiled_loop_is_bit_identical_to_the_interpreted_one():
    """Same function, compiled and interpreted: equal to the last bit (no fastmath in it)."""
    act = AnkleActuator(can_latency_s=0.0)
    compiled, interpreted = _state(act), _state(act)
    ticks = np.empty(64, dtype=np.int64)
    values = np.empty(64)
    n0 = 0
    for step in range(400):
        m = 5 if step % 7 else 10
        # A new command on the first tick of most steps, none on some, a NaN now and then,
        # an out-of-range one (clipped by the drive) and a second frame within a step.
        nf = 0 if step % 11 == 3 else 1
        ticks[0] = n0
        values[0] = math.nan if step % 13 == 5 else (
            2.0 if step % 50 == 9 else 0.4 * math.sin(step / 15.0))
        if step % 17 == 2:
            ticks[1], values[1], nf = n0 + 3, -0.2, 2
        load = 150.0 * math.sin(step / 9.0) ** 3
        advance(*compiled, act._params, load, n0, m, ticks, values, nf)
        advance.py_func(*interpreted, act._params, load, n0, m, ticks, values, nf)
        n0 += m
    for got, want in zip(compiled, interpreted, strict=True):
        assert np.array_equal(got, want)
    # It did something: the joint moved, energy flowed, the winding warmed.
    assert abs(compiled[0][3]) > 0.01 and compiled[1][0] != 0.0 and compiled[3][0] > 0.0


def test_due_frames_delivers_what_the_link_would_receive_tick_by_tick():
    """Frames due within a step, at max(arrival, first tick), the newest of a tick winning."""
    link = CanLink(2e-4, latency_s=0.0006, jitter_s=0.0009, seed=3)
    reference = CanLink(2e-4, latency_s=0.0006, jitter_s=0.0009, seed=3)
    ticks = np.empty(64, dtype=np.int64)
    values = np.empty(64)
    n0 = 0
    for step in range(300):
        for k in range(3):  # bursts of frames, some arriving at the same tick
            link.send("cmd", n0 + k, (float(step * 10 + k),))
            reference.send("cmd", n0 + k, (float(step * 10 + k),))
        m = 5
        nf = due_frames(link.queues["cmd"], n0, m, ticks, values)
        want = []
        for n in range(n0, n0 + m):
            frame = reference.receive("cmd", n)
            if frame is not None:
                want.append((n, frame[0]))
        assert [(int(t), float(v)) for t, v in zip(ticks[:nf], values[:nf], strict=True)] == want
        n0 += m
    # A frame that arrived before the step (a restored queue) is delivered at its first tick.
    q = deque([(2, (1.0,)), (4, (2.0,)), (9, (3.0,))])
    nf = due_frames(q, 5, 5, ticks, values)
    assert nf == 2 and list(ticks[:2]) == [5, 9] and list(values[:2]) == [2.0, 3.0] and not q


def test_state_round_trip_continues_identically_and_bad_shapes_are_refused():
    act = AnkleActuator(can_latency_s=0.001, can_jitter_s=0.0004, can_loss_probability=0.1)
    for n in range(300):
        act.step(0.001, 10.0 * math.sin(n / 40.0), 30.0)
    state = act.get_state()
    twin = AnkleActuator(can_latency_s=0.001, can_jitter_s=0.0004, can_loss_probability=0.1)
    twin.set_state(state)
    for n in range(300, 500):
        a = act.step(0.001, 10.0 * math.sin(n / 40.0), 30.0)
        b = twin.step(0.001, 10.0 * math.sin(n / 40.0), 30.0)
        assert a == pytest.approx(b, rel=0, abs=0, nan_ok=True)
    # The restored arrays are copies: stepping the twin did not touch the saved state.
    assert not np.array_equal(state["plant"], twin.get_state()["plant"])
    bad = dict(state, plant=np.zeros(4))
    with pytest.raises(PlantValueError, match=r"state\['plant'\]: expected shape \(5,\)"):
        twin.set_state(bad)
    missing = {k: v for k, v in state.items() if k != "energy"}
    with pytest.raises(PlantValueError, match="missing key 'energy'"):
        twin.set_state(missing)
