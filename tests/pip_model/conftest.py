"""Shared fitted models on synthetic periodic data (built once per session)."""

import pytest

from pip_model.config import PIPConfig
from pip_model.primitive import PeriodicInteractionPrimitive
from pip_model.synthetic import synthetic_config_dict, synthetic_recording


@pytest.fixture(scope="session")
def small_config():
    return PIPConfig.from_dict(synthetic_config_dict(n_observed_extra=2, n_latent=2, n_basis=10))


@pytest.fixture(scope="session")
def small_model(small_config):
    recs = [synthetic_recording(s, n_observed_extra=2, n_latent=2) for s in range(3)]
    return PeriodicInteractionPrimitive(small_config).fit(recs)


@pytest.fixture(scope="session")
def small_test_recording():
    return synthetic_recording(100, n_observed_extra=2, n_latent=2)


@pytest.fixture(scope="session")
def small_walker_model_path(tmp_path_factory):
    """A model file of ``configs/pip.toml`` fitted on 3 synthetic walkers x 2 speeds x 20 s
    (for the benchmark scripts' small runs)."""
    from pathlib import Path

    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subjects

    root = Path(__file__).resolve().parents[2]
    recs = [simulate_walk(s, SpeedProfile.constant(v), 20.0, 100.0, seed=10 * i + j)
            for i, s in enumerate(draw_subjects(3, 21)) for j, v in enumerate((0.7, 1.2))]
    model = PeriodicInteractionPrimitive(PIPConfig.from_toml(root / "configs" / "pip.toml"))
    path = tmp_path_factory.mktemp("walker_model") / "m.npz"
    model.fit(recs).save(path)
    return path
