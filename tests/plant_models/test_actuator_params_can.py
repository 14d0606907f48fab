"""Parameters validation and the CAN link (timing rule, losses, state)."""

import math

import numpy as np
import pytest

from plant_models.actuator_params import ActuatorParameters
from plant_models.can_link import CanLink
from plant_models.errors import PlantValueError


def test_defaults_and_derived():
    p = ActuatorParameters()
    assert p.gear_ratio == 41.5
    assert p.torque_gain_Nm_per_A * p.peak_current_A == pytest.approx(145.25)
    assert 5.0 < p.no_load_speed_rad_per_s < 6.5


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gear_ratio": -1.0}, "gear_ratio: expected a value > 0, got -1.0"),
        ({"gearbox_efficiency": 1.5}, r"gearbox_efficiency: expected a value in \(0, 1\]"),
        ({"spring_stiffness_Nm_per_rad": math.nan}, "spring_stiffness_Nm_per_rad: expected a"),
        ({"motor_encoder_bits": 2}, "motor_encoder_bits: expected an integer"),
        ({"motor_coulomb_Nm": -0.1}, "motor_coulomb_Nm: expected a value >= 0"),
        ({"peak_current_A": 1.0}, "peak_current_A: expected >= continuous_current_A"),
        ({"bus_voltage_V": "33"}, "bus_voltage_V: expected a real number, got '33'"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(PlantValueError, match=match):
        ActuatorParameters(**kwargs)


def test_link_latency_quantised_up_to_ticks():
    link = CanLink(tick_s=2e-4, latency_s=1e-3)
    assert link.delay_ticks(1e-3) == 5  # exact multiple: no extra tick
    assert link.delay_ticks(1.05e-3) == 6  # rounded up
    link.send("cmd", 10, (1.0,))
    assert link.receive("cmd", 14) is None
    assert link.receive("cmd", 15) == (1.0,)


def test_link_loss_probability_and_bursts_seeded():
    link = CanLink(tick_s=2e-4, latency_s=0.0, loss_probability=0.3, seed=3)
    ok = [link.send("cmd", 5 * k, (float(k),)) for k in range(4000)]
    frac = 1.0 - np.mean(ok)
    assert abs(frac - 0.3) < 0.03  # binomial sd 0.007; 4 sd
    burst = CanLink(tick_s=2e-4, latency_s=0.0, loss_probability=0.01, burst_s=0.02, seed=3)
    ok = np.array([burst.send("cmd", 5 * k, (0.0,)) for k in range(20000)])
    runs = np.diff(np.flatnonzero(np.diff(np.r_[1, ok.astype(int), 1]) != 0))[::2]
    assert runs[:-1].min() >= 20  # each burst loses every 1 ms frame for 20 ms


def test_link_jitter_bounds_and_order():
    link = CanLink(tick_s=2e-4, latency_s=1e-3, jitter_s=2e-3, seed=1)
    for k in range(50):
        link.send("cmd", 5 * k, (float(k),))
    arrivals = [a for a, _ in link.queues["cmd"]]
    sends = 5 * np.arange(50)
    delay = np.array(arrivals) - sends
    assert delay.min() >= 5 and delay.max() <= 15 + 1
    assert np.all(np.diff(arrivals) > 0)  # FIFO, never reordered


def test_link_state_roundtrip_exact():
    link = CanLink(tick_s=2e-4, latency_s=3e-3, jitter_s=1e-3, loss_probability=0.2, seed=7)
    for k in range(20):
        link.send("cmd", 5 * k, (float(k),))
    st = link.get_state()
    a = [link.send("cmd", 5 * k, (float(k),)) for k in range(20, 60)] + [link.rng.random()]
    link.set_state(st)
    b = [link.send("cmd", 5 * k, (float(k),)) for k in range(20, 60)] + [link.rng.random()]
    assert a == b


def test_link_bad_settings():
    with pytest.raises(PlantValueError, match="loss_probability: expected a value in"):
        CanLink(tick_s=2e-4, loss_probability=1.5)
    with pytest.raises(PlantValueError, match="latency_s: expected a finite number"):
        CanLink(tick_s=2e-4, latency_s=math.inf)
