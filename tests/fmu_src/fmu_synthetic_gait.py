"""Test helper: small synthetic walking recordings with coupled observed and latent channels.

Independent of :mod:`plant_models.gait` so that the FMU tests run (and stay fast) whatever
the walker does; the signals are smooth periodic shapes whose latent channels are functions
of the same phase and amplitude factor as the observed ones, so a PIP can infer them.
"""

from __future__ import annotations

import numpy as np

from pip_model.io import Recording
from plant_models.channels import LATENT_CHANNELS, OBSERVED_CHANNELS

CHANNELS = OBSERVED_CHANNELS + LATENT_CHANNELS


def _bump(p: np.ndarray, centre: float, width: float) -> np.ndarray:
    d = (p - centre + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / width) ** 2)


def synthetic_recording(seed: int, duration_s: float = 20.0,
                        sample_period_s: float = 0.01) -> Recording:
    """One recording, ``(n_samples, 14)`` standard channels, heel strikes marked.

    Parameters
    ----------
    seed : int
        Seed of the walker's stride duration, amplitude factor and noise.
    duration_s : float
        Length (s).
    sample_period_s : float
        Sample period (s).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, sample_period_s)
    stride = 1.1 * (1.0 + 0.05 * rng.standard_normal())
    amp = 1.0 + 0.1 * rng.standard_normal()
    p = (t / stride) % 1.0
    w = 2.0 * np.pi
    shank = amp * (20.0 * np.sin(w * p) + 5.0 * np.sin(2 * w * p))
    shank_v = amp * (20.0 * w * np.cos(w * p) + 10.0 * w * np.cos(2 * w * p)) / stride
    thigh = amp * 25.0 * np.cos(w * p)
    thigh_v = -amp * 25.0 * w * np.sin(w * p) / stride
    heel = 800.0 * amp * _bump(p, 0.08, 0.06)
    meta1 = 700.0 * amp * _bump(p, 0.35, 0.08)
    meta4 = 650.0 * amp * _bump(p, 0.40, 0.08)
    toe = 600.0 * amp * _bump(p, 0.55, 0.05)
    ankle = amp * (12.0 * np.sin(w * p + 0.6) - 3.0)
    ankle_m = amp * 1400.0 * _bump(p, 0.5, 0.08)
    ankle_f = amp * 11.0 * (_bump(p, 0.15, 0.08) + _bump(p, 0.45, 0.08))
    knee = amp * (30.0 + 25.0 * np.sin(w * p - 1.0))
    knee_m = amp * 500.0 * np.sin(w * p)
    knee_f = amp * 9.0 * _bump(p, 0.3, 0.15)
    data = np.column_stack([shank, shank_v, thigh, thigh_v, heel, meta1, meta4, toe,
                            ankle, ankle_m, ankle_f, knee, knee_m, knee_f])
    data[:, :8] += rng.normal(0.0, 0.2, size=(t.size, 8))
    events = np.zeros(t.size, dtype=np.int8)
    events[1:][np.diff(p) < 0] = 1
    return Recording(time_s=t, data=data, channel_names=CHANNELS, gait_event=events,
                     phase_pct=100.0 * p, source=f"synthetic seed={seed}")


def fit_model(path, n_recordings: int = 4):
    """Fit a small PIP on synthetic recordings and save it to ``path``; returns the model."""
    from pip_model.config import PIPConfig
    from pip_model.primitive import PeriodicInteractionPrimitive

    config = PIPConfig(observed=OBSERVED_CHANNELS, latent=LATENT_CHANNELS,
                       control=("ankle_angle_deg",),
                       phase=("shank_angle_deg", "shank_velocity_dps"),
                       n_basis=10, lookup_shape=(40, 40), cadence_prior=True)
    pip = PeriodicInteractionPrimitive(config).fit(
        [synthetic_recording(s) for s in range(n_recordings)])
    # The recordings' cadences differ, so the FMU tests run the prior that follows them.
    assert pip.cadence_prior_ is not None
    pip.save(path)
    return pip
