"""Cadence guard: the shank gyroscope's mid-swing peaks catch a phase rate locked far off.

Without heel strikes the tracker's cadence comes from the phase lookup alone. When it starts far
from the walker's (the prior's mean cadence is 78 %/s; a person walking 0.3 m/s has about 41),
the running phase can lap the lookup: the wrapped innovation then points the wrong way and the
rate settles far from the true one (offline, IMUs alone, 0.3 m/s: 2 of 12 unseen subjects with
a phase RMSE of 27 % and the rate near twice the true one, the command cycling at double
cadence). The angular velocity of the shank has one large positive peak per stride, in
mid-swing (on the demo's model 295 deg/s at 87.5 % of the cycle, every other local maximum below
zero): the time between two peaks is a stride, whatever the lookup says. The guard measures it
and, when two consecutive strides agree with each other and put the cadence more than
:data:`GUARD_FRACTION` away from the tracker's, sets the tracker's rate to theirs.

A tracker within that margin is never touched. On the demo's model it never fired on the 24
fault-free closed-loop ramps of 12 unseen subjects (every sensor, and the IMUs alone), in any of
the 74 scenarios of the IMU-only fault campaign (outputs identical to the last digit), nor
offline at 0.5-1.9 m/s; on the IMUs alone it fired for 4 of 12 subjects at 0.3 m/s (phase RMSE
12.3 -> 6.1 %, ankle 9.62 -> 9.12 deg) and for 1 at 0.4 m/s (8.68 -> 8.83 deg for that one)
(``benchmarks/measure_speed_range.py``); in the closed loop at 0.3 m/s it took one locked walk
from 11.51 to 10.13 deg and cost another 0.28 deg (README "Walking speeds inside and outside the
trained range").
"""

from __future__ import annotations

import math

import numpy as np

from pip_model.errors import PIPValueError

THRESHOLD_FRACTION = 0.4
"""A peak starts above this fraction of the prior's mid-swing peak velocity."""
REARM_FRACTION = 0.2
"""The next peak may start once the velocity has fallen below this fraction (hysteresis)."""
MIN_ABOVE_S = 0.03
"""Consecutive time above the threshold that makes a peak (a spike is one sample)."""
AGREE_FRACTION = 0.1
"""Two consecutive strides agree when their cadences differ by at most this fraction."""
GUARD_FRACTION = 0.25
"""The guard fires when the strides' cadence is this fraction or more away from the tracker's."""

_N_STATE = 5


class CadenceGuard:
    """Mid-swing peak detector and cadence check on the phase pair's angular velocity.

    Parameters
    ----------
    peak_velocity : float
        The prior's mean mid-swing peak of the velocity channel (its units, > 0).
    sample_period_s : float
        Time between samples (s), > 0.
    rate_range_pct_per_s : tuple of float
        Plausible cadences (phase %/s), ``(low, high)``; strides outside are ignored.
    """

    def __init__(self, peak_velocity: float, sample_period_s: float,
                 rate_range_pct_per_s: tuple[float, float]) -> None:
        if not (math.isfinite(peak_velocity) and peak_velocity > 0.0):
            raise PIPValueError(
                f"peak_velocity: expected a finite value > 0, got {peak_velocity!r}")
        if not (math.isfinite(sample_period_s) and sample_period_s > 0.0):
            raise PIPValueError(f"sample_period_s: expected > 0 s, got {sample_period_s!r}")
        lo, hi = (float(v) for v in rate_range_pct_per_s)
        if not (0.0 < lo < hi):
            raise PIPValueError(f"rate_range_pct_per_s: expected 0 < low < high, got {(lo, hi)}")
        self._threshold = THRESHOLD_FRACTION * peak_velocity
        self._rearm = REARM_FRACTION * peak_velocity
        self._min_above = max(2, math.ceil(MIN_ABOVE_S / sample_period_s - 1e-9))
        self._dt = float(sample_period_s)
        self._lo, self._hi = lo, hi
        self.fired = 0
        """How often the guard has set the rate (since the last reset)."""
        self.reset()

    def reset(self) -> None:
        """Forget every peak (as at power-up)."""
        self._armed = False  # the velocity has been below the re-arm level since the last peak
        self._run = 0  # consecutive samples above the threshold while armed
        self._run_start_k = -1
        self._last_peak_k = -1  # sample at which the last peak's run started
        self._last_rate = math.nan  # cadence of the last measured stride
        self.fired = 0

    def observe(self, velocity: float, k: int, rate_pct_per_s: float) -> float | None:
        """One sample of the velocity channel (NaN changes nothing).

        A peak is dated at the first of :data:`MIN_ABOVE_S` consecutive samples above the
        threshold, once the velocity has been below the re-arm level since the last one: a
        one-sample spike never makes a run, and one inside a swing changes nothing.

        Parameters
        ----------
        velocity : float
            The sample (missing, frozen or late values as NaN).
        k : int
            Its sample index.
        rate_pct_per_s : float
            The tracker's current cadence.

        Returns
        -------
        float or None
            The cadence to set (phase %/s) when the guard fires on this sample, else None.
        """
        if not velocity > self._threshold:
            if velocity <= self._threshold:  # not NaN
                self._run = 0
                if velocity < self._rearm:
                    self._armed = True
            return None
        if not self._armed:
            return None
        if self._run == 0:
            self._run_start_k = k
        self._run += 1
        if self._run < self._min_above:
            return None
        self._armed, self._run = False, 0
        start_k, previous_k = self._run_start_k, self._last_peak_k
        if previous_k < 0 or start_k <= previous_k:
            self._last_peak_k = start_k
            return None
        rate = 100.0 / ((start_k - previous_k) * self._dt)
        if rate > self._hi:
            # Too soon for a new stride: a second hump of the same swing (slow walks have
            # them), or a disturbance. The stride runs on from the last peak.
            return None
        self._last_peak_k = start_k
        if rate < self._lo:  # a stride too long to be one (a pause, or peaks missed)
            self._last_rate = math.nan
            return None
        previous, self._last_rate = self._last_rate, rate
        if not abs(rate - previous) <= AGREE_FRACTION * previous:  # NaN: not yet two
            return None
        pair = 0.5 * (rate + previous)
        if abs(pair - rate_pct_per_s) <= GUARD_FRACTION * rate_pct_per_s:
            return None
        self.fired += 1
        return pair

    def get_state(self) -> np.ndarray:
        """State as an array, shape (5,)."""
        return np.array([float(self._armed), float(self._run), float(self._run_start_k),
                         float(self._last_peak_k), self._last_rate])

    def set_state(self, state: np.ndarray) -> None:
        """Restore :meth:`get_state`."""
        s = np.asarray(state, dtype=float)
        if s.shape != (_N_STATE,):
            raise PIPValueError(f"cadence guard state: expected shape ({_N_STATE},), got {s.shape}")
        self._armed, self._run = bool(s[0]), int(s[1])
        self._run_start_k, self._last_peak_k = int(s[2]), int(s[3])
        self._last_rate = float(s[4])
