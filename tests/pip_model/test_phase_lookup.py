import numpy as np
import pytest

from pip_model.errors import NotFittedError, PIPValueError
from pip_model.phase import PhaseLookupTable, phase_difference, wrap_phase
from pip_model.synthetic import synthetic_recording


def _angle_velocity(rec):
    return rec.channel("angle"), rec.channel("velocity"), rec.phase_pct


def test_lookup_recovers_the_phase_of_a_held_out_cycle():
    train = [synthetic_recording(s, n_strides=20, noise_sd=0.0) for s in range(3)]
    a = np.concatenate([r.channel("angle") for r in train])
    v = np.concatenate([r.channel("velocity") for r in train])
    p = np.concatenate([r.phase_pct for r in train])
    table = PhaseLookupTable(100, 100).fit(a, v, p)
    held = synthetic_recording(99, n_strides=3, noise_sd=0.0)
    ha, hv, hp = _angle_velocity(held)
    est = np.array([table.lookup(x, y)[0] for x, y in zip(ha, hv, strict=True)])
    rmse = np.sqrt(np.mean(phase_difference(est, hp) ** 2))
    assert rmse < 2.0  # % of the cycle, on a 100 x 100 grid
    assert np.allclose(table.lookup_many(ha, hv), est)


def test_outside_the_grid_the_distance_grows():
    rec = synthetic_recording(0, n_strides=10)
    table = PhaseLookupTable(50, 50).fit(*_angle_velocity(rec))
    inside = table.lookup(0.0, 0.0)[1]
    outside = table.lookup(1000.0, 0.0)[1]
    assert outside > inside and outside > 10


def test_wrap_never_clips():
    assert wrap_phase(100.0) == 0.0
    assert wrap_phase(-1.0) == 99.0
    assert phase_difference(1.0, 99.0) == pytest.approx(2.0)
    assert phase_difference(99.0, 1.0) == pytest.approx(-2.0)


def test_lookup_errors():
    with pytest.raises(PIPValueError, match="n_angle/n_velocity"):
        PhaseLookupTable(1, 10)
    with pytest.raises(PIPValueError, match="constant"):
        PhaseLookupTable().fit(np.zeros(20), np.arange(20.0), np.arange(20.0))
    with pytest.raises(NotFittedError, match="fit"):
        PhaseLookupTable().lookup_many(np.zeros(2), np.zeros(2))
