"""One person walks alike in every recording: the individual signature is not per recording."""

import numpy as np

from plant_models.gait import SpeedProfile, simulate_walk
from plant_models.population import draw_subjects
from plant_models.sensors import SensorConfig


def _mean_cycle(subject, seed, channel="ankle_angle_deg", n_bins=50):
    rec = simulate_walk(subject, SpeedProfile.constant(1.0), 40.0, 100.0, SensorConfig.ideal(),
                        seed=seed)
    value = rec.data[:, rec.channel_names.index(channel)]
    bins = np.minimum((np.asarray(rec.phase_pct) / 100.0 * n_bins).astype(int), n_bins - 1)
    return np.array([value[bins == b].mean() for b in range(n_bins)])


def test_same_person_same_curves_across_recordings_other_person_differs():
    a, b = draw_subjects(2, 4)
    for channel in ("ankle_angle_deg", "knee_angle_deg", "heel_pressure_mbar"):
        first, second = _mean_cycle(a, 1, channel), _mean_cycle(a, 2, channel)
        other = _mean_cycle(b, 1, channel)
        same = np.sqrt(np.mean((first - second) ** 2))
        different = np.sqrt(np.mean((first - other) ** 2))
        assert same < 0.25 * different, (channel, same, different)
