"""The system files the project ships parse, and connect the sensors they say they do (no FMU
is needed for that)."""

from pathlib import Path

import pytest

from cosim.system import load_system
from plant_models.channels import OBSERVED_CHANNELS

SYSTEMS = Path(__file__).resolve().parents[2] / "systems"
IMU_CHANNELS = ("shank_angle_deg", "shank_velocity_dps", "thigh_angle_deg", "thigh_velocity_dps")


def _controller_inputs(name: str) -> set[str]:
    system = load_system(SYSTEMS / name)
    return {c.target.split(".", 1)[1] for c in system.connections
            if c.target.startswith("controller.")}


@pytest.mark.parametrize("name", sorted(p.name for p in SYSTEMS.glob("*.toml")))
def test_shipped_system_parses(name):
    assert load_system(SYSTEMS / name).components


def test_the_pip_systems_connect_the_sensors_they_state():
    assert _controller_inputs("prosthesis.toml") >= set(OBSERVED_CHANNELS)
    imu_only = _controller_inputs("prosthesis_imu_only.toml")
    assert imu_only & set(OBSERVED_CHANNELS) == set(IMU_CHANNELS)  # no pressure input
