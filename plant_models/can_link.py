"""CAN bus link between the high-level controller (host) and the ankle drive.

Two directions share one model: ``"cmd"`` (host -> drive, ankle-angle commands) and ``"tel"``
(drive -> host, telemetry). Time is an integer count of the drive's internal ticks (period
``tick_s``), so no floating-point drift accumulates.

Timing rule (what the co-simulation relies on): a frame sent at tick ``n`` with one-way delay
``d = latency_s + jitter`` arrives at tick ``n + ceil(d / tick_s - 1e-9)``, i.e. the delay is
rounded *up* to whole internal ticks (1 ms at 0.2 ms ticks is exactly 5 ticks). ``jitter`` is
drawn uniformly from ``[0, jitter_s]`` per frame, so ``latency_s`` is the minimum delay. Frames
of one direction are delivered in order (a CAN identifier is a FIFO) and no closer together than
one frame time ``frame_bits / bus_rate_bps`` (rounded up to ticks): a bus too slow for the
traffic queues frames, up to ``max_queue`` per direction (then the oldest pending is dropped).
A frame is lost with probability ``loss_probability``; with ``burst_s > 0`` a loss starts a
burst in which every frame sent within ``burst_s`` is lost too; :meth:`CanLink.drop_until`
forces losses (fault injection). The receiver holds the last frame it got (the caller keeps it).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from plant_models.errors import PlantValueError

DIRECTIONS: tuple[str, ...] = ("cmd", "tel")
_MASK64 = (1 << 64) - 1


def _check(name: str, value: float, low: float = 0.0, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlantValueError(f"{name}: expected a finite number, got {value!r}")
    if not low <= value <= high:
        raise PlantValueError(f"{name}: expected a value in [{low}, {high}], got {value!r}")
    return float(value)


class CanLink:
    """A two-direction CAN link with latency, jitter, bus rate, losses and bursts.

    Parameters
    ----------
    tick_s : float
        The drive's internal step (s); all times are quantised to it.
    latency_s : float
        Minimum one-way delay (s), default 1 ms.
    jitter_s : float
        Maximum extra delay (s), uniform in ``[0, jitter_s]`` per frame.
    bus_rate_bps : float
        Bus bit rate (default 1 Mbit/s, classical CAN).
    frame_bits : int
        Bits per frame on the wire (default 135: 8-byte standard frame with worst-case
        bit stuffing).
    loss_probability : float
        Probability that a frame is lost, in [0, 1].
    burst_s : float
        Duration of a loss burst started by each random loss (s); 0 = independent losses.
    seed : int or numpy.random.Generator
        Randomness (jitter, losses) only through this generator (PCG64).
    max_queue : int
        Pending frames per direction beyond which the oldest is dropped.
    """

    def __init__(
        self,
        tick_s: float,
        latency_s: float = 0.001,
        jitter_s: float = 0.0,
        bus_rate_bps: float = 1e6,
        frame_bits: int = 135,
        loss_probability: float = 0.0,
        burst_s: float = 0.0,
        seed: int | np.random.Generator = 0,
        max_queue: int = 64,
    ) -> None:
        self.tick_s = _check("tick_s", tick_s, 1e-7, 1.0)
        self.bus_rate_bps = _check("bus_rate_bps", bus_rate_bps, 1e3, 1e9)
        if isinstance(frame_bits, bool) or not isinstance(frame_bits, int) or frame_bits < 1:
            raise PlantValueError(f"frame_bits: expected a positive integer, got {frame_bits!r}")
        self.frame_bits = frame_bits
        if isinstance(max_queue, bool) or not isinstance(max_queue, int) or max_queue < 1:
            raise PlantValueError(f"max_queue: expected a positive integer, got {max_queue!r}")
        self.max_queue = max_queue
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        if not isinstance(self.rng.bit_generator, np.random.PCG64):
            raise PlantValueError(
                f"seed: expected an int or a PCG64 Generator, got {type(self.rng.bit_generator)}"
            )
        self.spacing_ticks = max(1, math.ceil(frame_bits / self.bus_rate_bps / self.tick_s - 1e-9))
        self.configure(latency_s=latency_s, jitter_s=jitter_s,
                       loss_probability=loss_probability, burst_s=burst_s)
        self.reset()

    # configuration ---------------------------------------------------------------------------
    def configure(
        self,
        latency_s: float | None = None,
        jitter_s: float | None = None,
        loss_probability: float | None = None,
        burst_s: float | None = None,
    ) -> None:
        """Change link properties (validated); ``None`` leaves a property unchanged."""
        if latency_s is not None:
            self.latency_s = _check("latency_s", latency_s, 0.0, 10.0)
        if jitter_s is not None:
            self.jitter_s = _check("jitter_s", jitter_s, 0.0, 10.0)
        if loss_probability is not None:
            self.loss_probability = _check("loss_probability", loss_probability, 0.0, 1.0)
        if burst_s is not None:
            self.burst_s = _check("burst_s", burst_s, 0.0, 1e6)

    def reset(self) -> None:
        """Empty both queues and clear counters (the rng is not re-seeded)."""
        self.queues: dict[str, deque] = {d: deque() for d in DIRECTIONS}
        self.last_arrival = {d: -(10**12) for d in DIRECTIONS}
        self.burst_until = {d: -1 for d in DIRECTIONS}
        self.forced_until = -1
        self.sent = {d: 0 for d in DIRECTIONS}
        self.lost = {d: 0 for d in DIRECTIONS}

    def drop_until(self, tick: int) -> None:
        """Lose every frame (both directions) sent before internal tick ``tick``."""
        self.forced_until = int(tick)

    def delay_ticks(self, delay_s: float) -> int:
        """The quantisation rule: ``ceil(delay_s / tick_s - 1e-9)`` ticks."""
        return max(0, math.ceil(delay_s / self.tick_s - 1e-9))

    # traffic ---------------------------------------------------------------------------------
    def send(self, direction: str, tick: int, payload: tuple) -> bool:
        """Put a frame on the bus at internal tick ``tick``.

        Parameters
        ----------
        direction : {"cmd", "tel"}
        tick : int
        payload : tuple of float

        Returns
        -------
        bool
            False if the frame was lost.
        """
        self.sent[direction] += 1
        lost = tick < self.forced_until or tick < self.burst_until[direction]
        if not lost and self.loss_probability > 0.0 and self.rng.random() < self.loss_probability:
            lost = True
            if self.burst_s > 0.0:
                self.burst_until[direction] = tick + self.delay_ticks(self.burst_s)
        if lost:
            self.lost[direction] += 1
            return False
        delay = self.latency_s
        if self.jitter_s > 0.0:
            delay += self.jitter_s * self.rng.random()
        arrival = tick + self.delay_ticks(delay)
        arrival = max(arrival, self.last_arrival[direction] + self.spacing_ticks)
        self.last_arrival[direction] = arrival
        q = self.queues[direction]
        q.append((arrival, payload))
        if len(q) > self.max_queue:
            q.popleft()
            self.lost[direction] += 1
        return True

    def receive(self, direction: str, tick: int) -> tuple | None:
        """Deliver every frame due by ``tick``; return the newest payload, or None if none."""
        q = self.queues[direction]
        out = None
        while q and q[0][0] <= tick:
            out = q.popleft()[1]
        return out

    # state -----------------------------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        """Exact state (queues, counters, rng) as arrays."""
        st = self.rng.bit_generator.state
        s, inc = st["state"]["state"], st["state"]["inc"]
        out = {
            "rng": np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64,
                             st["has_uint32"], st["uinteger"]], dtype=np.uint64),
            "counters": np.array(
                [self.last_arrival["cmd"], self.last_arrival["tel"], self.burst_until["cmd"],
                 self.burst_until["tel"], self.forced_until, self.sent["cmd"], self.sent["tel"],
                 self.lost["cmd"], self.lost["tel"]], dtype=np.int64),
            "config": np.array([self.latency_s, self.jitter_s, self.loss_probability,
                                self.burst_s]),
        }
        for d in DIRECTIONS:
            q = self.queues[d]
            out[f"{d}_arrival"] = np.array([a for a, _ in q], dtype=np.int64)
            width = len(q[0][1]) if q else 0
            out[f"{d}_payload"] = np.array([p for _, p in q], dtype=float).reshape(len(q), width)
        return out

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`get_state` exactly."""
        r = [int(v) for v in np.asarray(state["rng"], dtype=np.uint64)]
        self.rng.bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": (r[0] << 64) | r[1], "inc": (r[2] << 64) | r[3]},
            "has_uint32": r[4],
            "uinteger": r[5],
        }
        c = [int(v) for v in state["counters"]]
        self.last_arrival = {"cmd": c[0], "tel": c[1]}
        self.burst_until = {"cmd": c[2], "tel": c[3]}
        self.forced_until = c[4]
        self.sent = {"cmd": c[5], "tel": c[6]}
        self.lost = {"cmd": c[7], "tel": c[8]}
        cfg = [float(v) for v in state["config"]]
        self.configure(*cfg)
        for d in DIRECTIONS:
            arr = state[f"{d}_arrival"]
            pay = state[f"{d}_payload"]
            self.queues[d] = deque(
                (int(a), tuple(float(x) for x in p)) for a, p in zip(arr, pay, strict=True)
            )
