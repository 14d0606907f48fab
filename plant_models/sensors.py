"""Sensor models of the gait source: shank/thigh IMUs and air-bladder insoles.

Noise, bias, lag and hold are applied to the observed channels only; ground truth stays clean.

- IMU (angle and angular velocity of shank and thigh): a constant per-recording bias drawn once
  (SD ``imu_*_bias_sd``), white noise (SD ``imu_*_noise_sd``), then a zero-order hold at
  ``imu_sample_rate_hz`` (the output keeps the last IMU sample between IMU ticks).
- Insole air bladders (heel, first and fourth metatarsal, toe): gain ``insole_gain`` (air
  bladders read lower than in-shoe pressure), a first-order lag with time constant
  ``insole_time_constant_s`` (air volume + tubing), additive white noise, clipped at 0 mbar.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import lfilter

from plant_models.errors import PlantValueError

IMU_COLUMNS = (0, 1, 2, 3)
"""Columns of the observed block that are IMU channels (shank angle/vel, thigh angle/vel)."""
INSOLE_COLUMNS = (4, 5, 6, 7)
"""Columns of the observed block that are insole channels (heel, meta1, meta4, toe)."""


@dataclass(frozen=True)
class SensorConfig:
    """Sensor noise, bias, lag and sample rate.

    Parameters
    ----------
    imu_angle_noise_sd_deg, imu_velocity_noise_sd_dps : float
        White-noise SD of IMU angle (deg) and angular velocity (deg/s), >= 0.
    imu_angle_bias_sd_deg, imu_velocity_bias_sd_dps : float
        SD of the constant per-recording bias (drawn from the recording seed), >= 0.
    imu_sample_rate_hz : float or None
        IMU rate; the output holds the last IMU sample in between. None: every output sample.
    insole_time_constant_s : float
        First-order lag of the air bladders, >= 0 (0 = no lag).
    insole_noise_sd_mbar : float
        White-noise SD of the insole readings, >= 0.
    insole_gain : float
        Reading per true in-shoe pressure, in (0, 2].
    """

    imu_angle_noise_sd_deg: float = 0.3
    imu_velocity_noise_sd_dps: float = 2.0
    imu_angle_bias_sd_deg: float = 0.5
    imu_velocity_bias_sd_dps: float = 0.5
    imu_sample_rate_hz: float | None = 200.0
    insole_time_constant_s: float = 0.03
    insole_noise_sd_mbar: float = 15.0
    insole_gain: float = 0.85

    def __post_init__(self) -> None:
        for name in (
            "imu_angle_noise_sd_deg",
            "imu_velocity_noise_sd_dps",
            "imu_angle_bias_sd_deg",
            "imu_velocity_bias_sd_dps",
            "insole_time_constant_s",
            "insole_noise_sd_mbar",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise PlantValueError(f"{name}: expected a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        r = self.imu_sample_rate_hz
        if r is not None and not (isinstance(r, (int, float)) and np.isfinite(r) and r > 0):
            raise PlantValueError(f"imu_sample_rate_hz: expected > 0 Hz or None, got {r!r}")
        g = self.insole_gain
        if not (isinstance(g, (int, float)) and 0 < g <= 2):
            raise PlantValueError(f"insole_gain: expected a number in (0, 2], got {g!r}")

    @classmethod
    def ideal(cls) -> SensorConfig:
        """Perfect sensors: no noise, bias, lag or hold; gain 1."""
        return cls(0.0, 0.0, 0.0, 0.0, None, 0.0, 0.0, 1.0)

    def to_dict(self) -> dict:
        """JSON-friendly description."""
        return asdict(self)


class SensorChain:
    """Chunked, causal application of a :class:`SensorConfig` (identical for any chunking
    as long as chunk indices and sizes are the same).

    Parameters
    ----------
    config : SensorConfig
    seed : int
        Recording seed (bias drawn once; noise per chunk from ``[seed, 12, chunk_index]``).
    sample_period_s : float
        Output sample period.
    """

    def __init__(self, config: SensorConfig, seed: int, sample_period_s: float) -> None:
        self.config = config
        self.seed = int(seed)
        self.dt = float(sample_period_s)
        rng = np.random.default_rng([self.seed, 11])
        b = rng.standard_normal(4)
        self.imu_bias = np.array(
            [
                config.imu_angle_bias_sd_deg * b[0],
                config.imu_velocity_bias_sd_dps * b[1],
                config.imu_angle_bias_sd_deg * b[2],
                config.imu_velocity_bias_sd_dps * b[3],
            ]
        )
        tau = config.insole_time_constant_s
        self.lag_a = 1.0 if tau <= 0 else 1.0 - float(np.exp(-self.dt / tau))

    def initial_state(self) -> dict:
        """Carry state before the first chunk."""
        return {"lag_y": np.full(4, np.nan), "imu_tick": np.array(-1.0), "imu_held": np.zeros(4)}

    def apply(self, observed: np.ndarray, sample_index: np.ndarray, chunk_index: int,
              state: dict) -> tuple[np.ndarray, dict]:
        """Measure a chunk of true observed channels.

        Parameters
        ----------
        observed : ndarray, shape (n, 8)
            True values in the standard observed-channel order (not modified).
        sample_index : ndarray of int, shape (n,)
            Global sample indices k (time = k * sample_period_s).
        chunk_index : int
            Index of this chunk (selects the noise stream).
        state : dict
            Carry state from :meth:`initial_state` or the previous call (not modified).

        Returns
        -------
        measured : ndarray, shape (n, 8)
        state : dict
            Carry state for the next chunk.
        """
        cfg = self.config
        n = observed.shape[0]
        out = np.array(observed, dtype=float, copy=True)
        rng = np.random.default_rng([self.seed, 12, int(chunk_index)])
        noise = rng.standard_normal((n, 8))
        imu_sd = np.array([cfg.imu_angle_noise_sd_deg, cfg.imu_velocity_noise_sd_dps] * 2)
        imu = out[:, IMU_COLUMNS] + self.imu_bias + noise[:, :4] * imu_sd
        held = state["imu_held"].copy()
        last_tick = float(state["imu_tick"])
        if cfg.imu_sample_rate_hz is not None:
            ticks = np.floor(sample_index * self.dt * cfg.imu_sample_rate_hz + 1e-9)
            new = ticks != np.concatenate(([last_tick], ticks[:-1]))
            src = np.where(new, np.arange(n), -1)
            src = np.maximum.accumulate(src)
            imu = np.where((src >= 0)[:, None], imu[np.maximum(src, 0)], held)
            last_tick = float(ticks[-1])
        held = imu[-1].copy()
        out[:, IMU_COLUMNS] = imu
        p = out[:, INSOLE_COLUMNS] * cfg.insole_gain
        y0 = state["lag_y"]
        if np.any(np.isnan(y0)):
            y0 = p[0].copy()
        a = self.lag_a
        if a < 1.0:
            zi = ((1.0 - a) * y0)[None, :]
            p, _ = lfilter([a], [1.0, -(1.0 - a)], p, axis=0, zi=zi)
        lag_y = p[-1].copy()
        out[:, INSOLE_COLUMNS] = np.maximum(p + noise[:, 4:] * cfg.insole_noise_sd_mbar, 0.0)
        return out, {"lag_y": lag_y, "imu_tick": np.array(last_tick), "imu_held": held}
