"""The fallback phase pair: a second lookup table, calibrated online against the running phase.

While the phase sensors (the shank IMU) are out, the ``[channels] phase_fallback`` pair (the
thigh IMU) can still say where in the cycle the person is. Its table is built over the same
aligned training phases as the main one, but each person's own thigh timing biases it, by
-3 to +8 % of the cycle on average (subjects 3000-3011 on the walker) and by more in some
parts of the cycle. While both pairs are there, each of the fallback's lookups is compared with
the running phase, and a running mean of the difference is kept per bin of that phase. The
fallback then reports its lookup minus the mean of the bin of the phase the tracker predicts:
the person's bias, as measured on this walk, is taken out. At power-up (nothing measured yet,
and no phase to bin by) the bias is 0.

The bins are of the running phase, not of the lookup's own: where the thigh's cells are
ambiguous, one lookup phase comes from two parts of the cycle with different errors, and their
mean corrects neither (binned by the lookup's phase, the calibration made the fallback worse
than none: phase RMSE over a 10 s shank dropout without insole 3.28 -> 4.33 %).
"""

from __future__ import annotations

import math

import numpy as np

from pip_model.errors import PIPValueError
from pip_model.phase import PhaseLookupTable, cell_trust

CALIBRATION_BINS = 20
"""Bins (of 5 % each) of the running phase, each with a bias of its own."""

CALIBRATION_MIN_WEIGHT = 0.01
"""A bin's running mean becomes an exponential average over about 1 / this many lookups:
at 100 Hz and 1.1 s strides about 20 strides, so the bias follows a change of speed."""


class PhaseFallback:
    """A fallback lookup table with its online bias calibration.

    Parameters
    ----------
    table : PhaseLookupTable
        The fallback pair's table (fitted).
    max_distance : float
        Lookups farther than this (training SDs) from the training data are not used, as in
        the tracker.
    spread_scale_pct : float
        A lookup in a cell with circular spread ``s`` counts ``1 / (1 + (s / scale)**2)`` of a
        lookup in the calibration (0: all count fully), as in the tracker.
    """

    def __init__(self, table: PhaseLookupTable, max_distance: float, spread_scale_pct: float):
        self.table = table
        self.max_distance = float(max_distance)
        self.spread_scale_pct = float(spread_scale_pct)
        self._bin_per_pct = CALIBRATION_BINS / 100.0
        self.reset()

    def reset(self) -> None:
        """Forget the calibration (a new person)."""
        # Lists of Python floats: cheaper than numpy for one element per sample.
        self._bias = [0.0] * CALIBRATION_BINS
        self._count = [0.0] * CALIBRATION_BINS

    @property
    def bias_pct(self) -> np.ndarray:
        """The bias per bin of the running phase, %, shape (CALIBRATION_BINS,)."""
        return np.array(self._bias)

    def lookup(self, angle: float, velocity: float,
               predicted_pct: float) -> tuple[float, float, float]:
        """Phase (%) with the bias at ``predicted_pct`` (the tracker's prediction; NaN = none)
        taken out, distance (training SDs) and spread (%), as :meth:`PhaseLookupTable.lookup`."""
        phase, dist, spread = self.table.lookup(angle, velocity)
        if math.isfinite(predicted_pct):
            phase = (phase - self._bias[int(predicted_pct * self._bin_per_pct)
                                        % CALIBRATION_BINS]) % 100.0
        return phase, dist, spread

    def calibrate(self, angle: float, velocity: float, phase_pct: float) -> None:
        """Compare one lookup with the running phase ``phase_pct`` (NaN values are skipped)."""
        if not (math.isfinite(angle) and math.isfinite(velocity)):
            return
        phase, dist, spread = self.table.lookup(angle, velocity)
        if not dist <= self.max_distance:
            return
        trust = cell_trust(spread, self.spread_scale_pct)
        b = int(phase_pct * self._bin_per_pct) % CALIBRATION_BINS
        # A running mean (then an exponential one) of the errors, each moving it by its trust:
        # in ambiguous cells, where one lookup phase stands for two parts of the cycle, the
        # bias stays small instead of becoming the mean of the two (a trust-weighted mean
        # forgets the trust: phase RMSE over a 10 s shank dropout without insole 4.08 % with
        # it, 2.66 % with this, 3.28 % uncalibrated).
        self._count[b] += 1.0
        w = trust * max(1.0 / self._count[b], CALIBRATION_MIN_WEIGHT)
        error = (phase - phase_pct + 50.0) % 100.0 - 50.0
        self._bias[b] += w * (error - self._bias[b])

    def get_state(self) -> np.ndarray:
        """The calibration as one array, shape (2, CALIBRATION_BINS): bias (%) and lookups
        counted per bin."""
        return np.array([self._bias, self._count])

    def set_state(self, state: np.ndarray) -> None:
        """Restore :meth:`get_state`'s array."""
        state = np.asarray(state, dtype=float)
        if state.shape != (2, CALIBRATION_BINS) or not np.all(np.isfinite(state)):
            raise PIPValueError(f"set_state: the phase fallback's calibration must be 2 x "
                                f"{CALIBRATION_BINS} finite values, got shape {state.shape}")
        self._bias, self._count = state[0].tolist(), state[1].tolist()
