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
