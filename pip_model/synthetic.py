"""Small synthetic periodic data for tests and benchmarks of the model library.

Not a walker (that is :mod:`plant_models.gait`): a phase-angle / velocity pair plus coupled
channels whose per-stride amplitude and shape share one latent factor, so the latent channels are
predictable from the observed ones but not copies of them.
"""

from __future__ import annotations

import numpy as np

from pip_model.io import Recording


def synthetic_recording(
    seed: int = 0,
    n_strides: int = 30,
    sample_rate_hz: float = 100.0,
    n_observed_extra: int = 6,
    n_latent: int = 6,
    noise_sd: float = 0.02,
    stride_s: float = 1.0,
) -> Recording:
    """A recording with channels ``angle``, ``velocity``, ``obs<i>`` and ``lat<i>``.

    Parameters
    ----------
    seed : int
    n_strides : int
    sample_rate_hz : float
    n_observed_extra : int
        Observed channels besides the angle/velocity pair.
    n_latent : int
    noise_sd : float
        Measurement noise on the observed channels (latent ones stay clean).
    stride_s : float
        Mean stride duration; strides vary by 5 % SD.

    Returns
    -------
    Recording
        With ``gait_event`` and the true ``phase_pct``.
    """
    rng = np.random.default_rng(seed)
    durations = stride_s * (1.0 + 0.05 * rng.standard_normal(n_strides))
    edges = np.concatenate([[0.0], np.cumsum(durations)])
    t = np.arange(0.0, edges[-1], 1.0 / sample_rate_hz)
    k = np.searchsorted(edges, t, side="right") - 1
    phase = (t - edges[k]) / durations[k]
    amp = (1.0 + 0.1 * rng.standard_normal(n_strides))[k]
    th = 2.0 * np.pi * phase
    angle = 20.0 * amp * np.sin(th) + 5.0 * np.sin(2.0 * th)
    dth_dt = 2.0 * np.pi / durations[k]
    velocity = (20.0 * amp * np.cos(th) + 10.0 * np.cos(2.0 * th)) * dth_dt
    cols = [angle, velocity]
    names = ["angle", "velocity"]
    for i in range(n_observed_extra):
        cols.append(10.0 * amp ** (1 + i % 2) * np.cos((i + 1) * th + 0.3 * i))
        names.append(f"obs{i}")
    observed = np.column_stack(cols)
    observed = (
        observed
        + noise_sd
        * rng.standard_normal(observed.shape)
        * np.maximum(observed.std(axis=0), 1e-9)
        / 10.0
    )
    lat = [15.0 * amp ** (1 + i % 3) * np.sin((1 + i % 2) * th + 0.5 * i) for i in range(n_latent)]
    names += [f"lat{i}" for i in range(n_latent)]
    data = np.column_stack([observed, *lat]) if n_latent else observed
    events = np.zeros(t.size, dtype=np.int8)
    events[np.searchsorted(t, edges[:-1])] = 1
    return Recording(t, data, tuple(names), events, phase * 100.0, f"synthetic seed={seed}")


def synthetic_config_dict(n_observed_extra: int = 6, n_latent: int = 6, n_basis: int = 12) -> dict:
    """The ``PIPConfig.from_dict`` document matching :func:`synthetic_recording`."""
    return {
        "channels": {
            "observed": ["angle", "velocity"] + [f"obs{i}" for i in range(n_observed_extra)],
            "latent": [f"lat{i}" for i in range(n_latent)],
            "control": ["lat0"] if n_latent else [],
            "phase": ["angle", "velocity"],
        },
        "model": {"n_basis": n_basis},
        "cycles": {"event_channel": "angle"},
    }
