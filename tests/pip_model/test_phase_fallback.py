"""The fallback phase pair's lookup and its online bias calibration."""

import numpy as np
import pytest

from pip_model.errors import PIPValueError
from pip_model.phase import PhaseLookupTable, phase_difference
from pip_model.phase_fallback import CALIBRATION_BINS, PhaseFallback
from pip_model.synthetic import synthetic_recording


@pytest.fixture(scope="module")
def table_and_walk():
    """A table of the synthetic angle pair, and a held-out walk with its true phase."""
    train = [synthetic_recording(s, n_strides=20, noise_sd=0.0) for s in range(3)]
    table = PhaseLookupTable(100, 100).fit(
        np.concatenate([r.channel("angle") for r in train]),
        np.concatenate([r.channel("velocity") for r in train]),
        np.concatenate([r.phase_pct for r in train]),
    )
    walk = synthetic_recording(99, n_strides=30, noise_sd=0.0)
    return table, walk.channel("angle"), walk.channel("velocity"), walk.phase_pct


def _errors(fallback, angle, velocity, truth, bias_pct=0.0):
    """Lookup errors (%) against ``truth`` shifted by ``bias_pct`` (what the fallback should
    take out), binned by the true phase."""
    return np.array([
        phase_difference(fallback.lookup(a, v, t)[0], t) for a, v, t in
        zip(angle, velocity, (truth - bias_pct) % 100.0, strict=True)
    ])


def test_calibration_takes_a_persons_bias_out(table_and_walk):
    """A person whose thigh runs 6 % of the cycle ahead of the phase the tracker holds: the
    raw lookup is 6 % off, the calibrated one after a few strides is not."""
    table, angle, velocity, truth = table_and_walk
    running = (truth - 6.0) % 100.0  # the tracker's phase; the lookup reads 6 % ahead of it
    fallback = PhaseFallback(table, max_distance=1.0, spread_scale_pct=0.0)
    raw = _errors(fallback, angle, velocity, truth, 6.0)
    assert abs(np.median(raw) - 6.0) < 1.0  # uncalibrated: the bias is all there
    half = len(truth) // 2
    for a, v, p in zip(angle[:half], velocity[:half], running[:half], strict=True):
        fallback.calibrate(a, v, p)
    calibrated = _errors(fallback, angle[half:], velocity[half:], truth[half:], 6.0)
    assert abs(np.median(calibrated)) < 1.0, np.median(calibrated)
    assert np.allclose(fallback.bias_pct, 6.0, atol=1.5), fallback.bias_pct


def test_nothing_measured_and_no_phase_to_bin_by_leave_the_lookup_raw(table_and_walk):
    table, angle, velocity, _ = table_and_walk
    fallback = PhaseFallback(table, max_distance=1.0, spread_scale_pct=1.5)
    fallback.calibrate(float("nan"), 1.0, 50.0)  # a missing value is skipped
    assert not fallback.bias_pct.any()
    for a, v in zip(angle[:200], velocity[:200], strict=True):
        fallback.calibrate(a, v, 10.0)
    assert fallback.bias_pct.any()
    raw = table.lookup(angle[300], velocity[300])
    assert fallback.lookup(angle[300], velocity[300], float("nan")) == raw
    fallback.reset()
    assert fallback.lookup(angle[300], velocity[300], 10.0) == raw


def test_ambiguous_cells_move_the_bias_by_their_trust(table_and_walk):
    """A lookup from a cell with a wide phase spread counts for less: the same error moves
    the bias less than from a clear cell."""
    table, angle, velocity, truth = table_and_walk
    clear = PhaseFallback(table, max_distance=1.0, spread_scale_pct=0.0)
    wary = PhaseFallback(table, max_distance=1.0, spread_scale_pct=1e-3)
    a, v = angle[100], velocity[100]
    phase = (table.lookup(a, v)[0] - 10.0) % 100.0
    clear.calibrate(a, v, phase)
    wary.calibrate(a, v, phase)
    b = int(phase * CALIBRATION_BINS / 100.0)
    assert clear.bias_pct[b] == pytest.approx(10.0)
    spread = table.lookup(a, v)[2]
    assert 0 < wary.bias_pct[b] <= 10.0 / (1.0 + (spread / 1e-3) ** 2) + 1e-12


def test_state_round_trips_and_is_validated(table_and_walk):
    table, angle, velocity, truth = table_and_walk
    a = PhaseFallback(table, max_distance=1.0, spread_scale_pct=1.5)
    for x, v, p in zip(angle[:500], velocity[:500], truth[:500], strict=True):
        a.calibrate(x, v, p)
    b = PhaseFallback(table, max_distance=1.0, spread_scale_pct=1.5)
    b.set_state(a.get_state())
    assert np.array_equal(a.get_state(), b.get_state())
    assert b.lookup(angle[600], velocity[600], 40.0) == a.lookup(angle[600], velocity[600], 40.0)
    for bad in (np.zeros((2, CALIBRATION_BINS - 1)), np.full((2, CALIBRATION_BINS), np.nan)):
        with pytest.raises(PIPValueError, match="phase fallback's calibration"):
            b.set_state(bad)
