"""FMU script: the walking human (pythonfmu; copied into the FMU, never imported).

Wraps :class:`plant_models.gait.GaitStream`. Outputs the 8 sensors, the 6 latent ground-truth
channels, ``phase_pct``, ``gait_event`` (1 on the sample of a heel strike) and
``load_torque_Nm`` (the ankle moment times body mass, the actuator's load). Output values after
``doStep(t, dt)`` are the stream's sample at ``t + dt``; after initialization, the sample at 0.

Speed: constant ``speed_mps`` unless ``speed_end_mps != speed_start_mps``, in which case the
speed ramps linearly from ``speed_start_mps`` to ``speed_end_mps`` over
``[ramp_start_s, ramp_end_s]``.
"""

from __future__ import annotations

import math

import numpy as np
from pythonfmu import Boolean, DefaultExperiment, Fmi2Causality, Fmi2Variability, Integer, Real

from fmu_src.runtime import (
    COMMUNICATION_STEP_S,
    MAX_SAMPLES_PER_STEP,
    GuardedSlave,
    ParameterRange,
    require,
    seed_range,
    substeps,
)
from plant_models.channels import LATENT_CHANNELS, OBSERVED_CHANNELS

_FMU = "GaitSource"
_REAL_OUT = (*OBSERVED_CHANNELS, *LATENT_CHANNELS, "phase_pct", "load_torque_Nm")
SPEED_RANGE_MPS = (0.2, 2.5)
"""Walking speeds the gait model covers (m/s; plant_models.gait MIN/MAX_SPEED_MPS)."""
SAMPLE_PERIOD_RANGE_S = (1e-5, 0.05)
"""Range of ``sample_period_s`` (s), the gait model's own."""
MAX_NOISE_SCALE = 100.0
"""Largest ``sensor_noise_scale``."""
MAX_RAMP_TIME_S = 1e6
"""Latest ``ramp_start_s`` / ``ramp_end_s`` (s)."""
PRECOMPUTE_MAX_S = 3600.0
"""Most walk ``precompute_s`` may compute at initialization, s (an hour: 490 MB at 1 kHz)."""

PARAMETER_RANGES = (
    seed_range("subject_seed"),
    seed_range("noise_seed"),
    ParameterRange("sensor_noise_scale", 0.0, MAX_NOISE_SCALE),
    ParameterRange("sample_period_s", *SAMPLE_PERIOD_RANGE_S, " s"),
    ParameterRange("speed_mps", *SPEED_RANGE_MPS, " m/s"),
    ParameterRange("speed_start_mps", *SPEED_RANGE_MPS, " m/s"),
    ParameterRange("speed_end_mps", *SPEED_RANGE_MPS, " m/s"),
    ParameterRange("ramp_start_s", 0.0, MAX_RAMP_TIME_S, " s"),
    ParameterRange("precompute_s", 0.0, PRECOMPUTE_MAX_S, " s (0 = none)"),
)
"""Ranges of the walker's parameters (``ramp_end_s > ramp_start_s`` is a relation, checked
apart). Initialization checks the speeds the profile uses and ``ramp_start_s`` only when
ramping."""
_RANGE_OF = {r.name: r for r in PARAMETER_RANGES}


class GaitSource(GuardedSlave):
    """Synthetic walker: sensors, ground truth, phase, heel strikes and ankle load."""

    FMU_NAME = _FMU

    author = "pipcosim"
    description = ("Synthetic walking human (plant_models.gait): 8 sensors, 6 latent "
                   "ground-truth channels, phase, heel-strike events and ankle load torque")
    FMU_STATE_SUPPORTED = True
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0,
                                           step_size=COMMUNICATION_STEP_S)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.subject_seed = 0
        self.speed_mps = 1.1
        self.speed_start_mps = 1.1
        self.speed_end_mps = 1.1
        self.ramp_start_s = 0.0
        self.ramp_end_s = 0.0
        self.sensor_noise_scale = 1.0
        self.noise_seed = 0
        self.sample_period_s = COMMUNICATION_STEP_S
        self.compute_ahead = False
        self.precompute_s = 0.0
        self._stop_time_s = None  # fmi2SetupExperiment's stop time, if the host set one
        self._out = np.zeros(len(_REAL_OUT))
        self._event = 0
        self._stream = None

        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Integer(
            "subject_seed", description="Seed of the synthetic subject (>= 0)", **par))
        self.register_variable(Real(
            "speed_mps", description="Constant walking speed (m/s), in [0.2, 2.5] (used unless "
            "a ramp is given)", **par))
        self.register_variable(Real(
            "speed_start_mps", description="Ramp start speed (m/s), in [0.2, 2.5]; a ramp is "
            "used when speed_end_mps != speed_start_mps", **par))
        self.register_variable(Real(
            "speed_end_mps", description="Ramp end speed (m/s), in [0.2, 2.5]", **par))
        self.register_variable(Real(
            "ramp_start_s", description="Ramp start time (s), in [0, 1e6]", **par))
        self.register_variable(Real(
            "ramp_end_s", description="Ramp end time (s), > ramp_start_s and <= 1e6 when "
            "ramping", **par))
        self.register_variable(Real(
            "sensor_noise_scale", description="Multiplier of the default sensor noise and "
            "bias SDs (dimensionless), in [0, 100]; 0 = noiseless", **par))
        self.register_variable(Integer(
            "noise_seed", description="Seed of the sensor noise (>= 0)", **par))
        self.register_variable(Real(
            "sample_period_s", description="Internal sample period (s), in [1e-5, 0.05]; the "
            "communication step must be an integer multiple of it (of at most 3.6e6 samples)",
            **par))
        self.register_variable(Boolean(
            "compute_ahead", description="Compute the walk's next 1 s chunk on a background "
            "thread (for runs paced to the wall clock: no step then waits for a whole chunk, "
            "40-50 ms at 1 kHz; in runs as fast as possible it slows the other FMUs' steps)",
            **par))
        self.register_variable(Real(
            "precompute_s", description="Seconds of walk computed at initialization, before "
            "the first step (at most to the experiment's stop time when the host sets one; "
            f"0 = none, at most {PRECOMPUTE_MAX_S:g} s; 136 kB per second at 1 kHz): no step "
            "then computes a chunk, and no thread competes with the steps (for runs paced to "
            "the wall clock)", **par))
        for i, name in enumerate(_REAL_OUT):
            if name in OBSERVED_CHANNELS:
                what = f"Sensor {name}, with sensor noise"
            elif name in LATENT_CHANNELS:
                what = f"Ground truth {name} (noise-free)"
            elif name == "phase_pct":
                what = "True gait phase (%), 0..100"
            else:
                what = ("Ankle load torque (N.m): ankle moment x body mass, positive "
                        "dorsiflexion")
            self.register_variable(Real(name, causality=Fmi2Causality.output, description=what,
                                        getter=lambda i=i: self._out[i]))
        self.register_variable(Integer(
            "gait_event", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
            description="1 if a heel strike happened in the last step, else 0",
            getter=lambda: self._event))


    @classmethod
    def parameter_ranges(cls) -> tuple[ParameterRange, ...]:
        """:data:`PARAMETER_RANGES`."""
        return PARAMETER_RANGES

    def _check_range(self, name: str) -> None:
        """Refuse the parameter ``name`` outside its range in :data:`PARAMETER_RANGES`."""
        self._check_ranges((_RANGE_OF[name],))

    def _configure(self):
        from plant_models.gait import GaitStream, SpeedProfile
        from plant_models.population import draw_subject
        from plant_models.sensors import SensorConfig

        for name in ("subject_seed", "noise_seed", "sensor_noise_scale", "sample_period_s"):
            self._check_range(name)
        ramp = self.speed_end_mps != self.speed_start_mps
        speeds = ("speed_start_mps", "speed_end_mps") if ramp else ("speed_mps",)
        for name in speeds:  # (a speed the profile does not use is not checked)
            self._check_range(name)
        if ramp:
            self._check_range("ramp_start_s")
            require(isinstance(self.ramp_end_s, (int, float))
                    and self.ramp_start_s < self.ramp_end_s <= MAX_RAMP_TIME_S, _FMU,
                    "ramp_end_s", f"finite, > ramp_start_s={self.ramp_start_s!r} s and <= "
                    f"{MAX_RAMP_TIME_S:g} s", self.ramp_end_s)
            profile = SpeedProfile.ramp(float(self.speed_start_mps), float(self.speed_end_mps),
                                        float(self.ramp_start_s), float(self.ramp_end_s))
        else:
            profile = SpeedProfile.constant(float(self.speed_mps))
        sensors = _scaled_sensor_config(SensorConfig(), float(self.sensor_noise_scale))
        try:
            self._stream = GaitStream(draw_subject(int(self.subject_seed)), profile,
                                      sample_period_s=float(self.sample_period_s),
                                      sensor_config=sensors, seed=int(self.noise_seed),
                                      prefetch=bool(self.compute_ahead))
        except ValueError as exc:
            raise ValueError(f"{_FMU}: invalid gait parameters: {exc}") from exc
        self._check_range("precompute_s")
        # the cost is per sample: an hour at 1 kHz took 490 MB, at 100 kHz it would be 49 GB
        max_s = MAX_SAMPLES_PER_STEP * float(self.sample_period_s)
        require(self.precompute_s <= max_s, _FMU, "precompute_s",
                f"at most {MAX_SAMPLES_PER_STEP} samples of sample_period_s="
                f"{self.sample_period_s!r} s, that is <= {max_s:g} s", self.precompute_s)
        if self.precompute_s > 0.0:
            until_s = float(self.precompute_s)
            if self._stop_time_s is not None:
                until_s = min(until_s, self._stop_time_s)
            self._stream.precompute(until_s)
        names = self._stream.row_names
        self._row_index = np.array([names.index(name) for name in _REAL_OUT])
        self._step_size_s = math.nan
        self._take(*self._stream.advance(1))
        self._record_built_with()

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        super().setup_experiment(start_time, stop_time, tolerance)
        # None when the host sets no stop time (older pythonfmu versions pass none at all)
        self._stop_time_s = (float(stop_time) if stop_time is not None
                             and math.isfinite(stop_time) else None)

    def _take(self, row, event: int) -> None:
        """Outputs from a row of :meth:`GaitStream.advance` and its heel-strike flag."""
        self._out[:] = row[self._row_index]
        self._event = event

    def _step(self, current_time, step_size):
        if step_size != self._step_size_s:  # validated once per distinct step size
            self._n_samples = substeps(step_size, self.sample_period_s, _FMU)
            self._step_size_s = step_size
        self._take(*self._stream.advance(self._n_samples))
        return True

    def terminate(self):
        if self._stream is not None:
            self._stream.close()  # the chunk being computed ahead
        super().terminate()

    def __del__(self):  # fmi2FreeInstance without fmi2Terminate: no thread outlives the FMU
        stream = getattr(self, "_stream", None)
        if stream is not None:
            stream.close()

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        stream = self._stream.get_state() if self._stream is not None else None
        state["_gs"] = (stream, self._out.copy(), self._event)
        return state

    def _restore_state(self, state):
        state = dict(state)
        stream, out, event = state.pop("_gs")
        super()._restore_state(state)
        self._check_built_with()  # the model was built from the initialization's values
        if stream is not None and self._stream is not None:
            self._stream.set_state(stream)
        self._out[:] = out
        self._event = event


def _scaled_sensor_config(config, scale: float):
    """Scale every noise / bias SD of a SensorConfig by ``scale`` (lag, gain, rate kept)."""
    import dataclasses

    changes = {f.name: getattr(config, f.name) * scale for f in dataclasses.fields(config)
               if f.name.endswith(("_sd_deg", "_sd_dps", "_sd_mbar"))}
    return dataclasses.replace(config, **changes)
