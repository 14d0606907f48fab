"""GaitSource.fmu: the walking human as an FMU, identical to plant_models.gait."""

from __future__ import annotations

import numpy as np
import pytest
from fmu_harness import FmuInstance, assert_refused, upstream_missing

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(bool(upstream_missing("plant_models.gait")),
                       reason="upstream module plant_models.gait not available yet"),
]


def _run(fmu_path, n_steps, step_s=0.001, start=None, state_at=None):
    inst = FmuInstance(fmu_path)
    inst.instantiate()
    inst.initialize(start)
    names = [n for n in inst.names("output") if inst.vars[n].type == "Real"]
    vr = [inst.vr(n) for n in names]
    ev = inst.vr("gait_event")
    rows = [inst.fmu.getReal(vr) + [0]]
    for k in range(n_steps):
        inst.fmu.doStep(k * step_s, step_s)
        rows.append(inst.fmu.getReal(vr) + inst.fmu.getInteger([ev]))
    inst.close()
    return names + ["gait_event"], np.array(rows)


CHUNKING = [{"compute_ahead": False}, {"compute_ahead": True}, {"precompute_s": 1.7},
            {"precompute_s": 1.7, "compute_ahead": True}]
"""The ways the walk is computed: chunks in the step, ahead on a thread, before the run."""


@pytest.mark.parametrize("chunking", CHUNKING)
def test_outputs_equal_simulate_walk(built_fmus, chunking):
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subject
    from plant_models.sensors import SensorConfig

    start = {"subject_seed": 5, "speed_mps": 1.3, "noise_seed": 2, "speed_start_mps": 1.3,
             "speed_end_mps": 1.3, **chunking}
    names, out = _run(built_fmus.fmus["GaitSource"], 2500, start=start)
    rec = simulate_walk(draw_subject(5), SpeedProfile.constant(1.3), 2.501, 1000.0,
                        SensorConfig(), seed=2)
    for j, name in enumerate(names[:-2]):
        ref = rec.phase_pct if name == "phase_pct" else rec.data[:, rec.channel_names.index(name)]
        np.testing.assert_allclose(out[:, j], ref[: out.shape[0]], rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    events = out[:, -1]
    assert events.sum() >= 2
    np.testing.assert_array_equal(events[1:], rec.gait_event[1: out.shape[0]])


def test_coarser_step_takes_every_nth_sample_and_keeps_events(built_fmus):
    _, fine = _run(built_fmus.fmus["GaitSource"], 3000)
    _, coarse = _run(built_fmus.fmus["GaitSource"], 600, step_s=0.005)
    np.testing.assert_allclose(coarse[:, :-1], fine[::5, :-1], rtol=0, atol=0)
    assert coarse[:, -1].sum() == fine[:, -1].sum()


def test_noise_scale_zero_is_noiseless_and_ramp_changes_cadence(built_fmus):
    names, quiet = _run(built_fmus.fmus["GaitSource"], 500, start={"sensor_noise_scale": 0.0})
    _, noisy = _run(built_fmus.fmus["GaitSource"], 500)
    i = names.index("heel_pressure_mbar")
    assert not np.allclose(quiet[:, i], noisy[:, i])
    j = names.index("ankle_angle_deg")  # ground truth is never noisy
    np.testing.assert_allclose(quiet[:, j], noisy[:, j], rtol=1e-12, atol=1e-12)
    ramp = {"speed_start_mps": 0.8, "speed_end_mps": 1.6, "ramp_start_s": 1.0,
            "ramp_end_s": 6.0}
    _, out = _run(built_fmus.fmus["GaitSource"], 10000, step_s=0.001, start=ramp)
    hs = np.flatnonzero(out[:, -1]) * 0.001
    strides = np.diff(hs)
    assert strides[-1] < strides[0] - 0.1  # faster walking, shorter strides


@pytest.mark.parametrize("chunking", CHUNKING)
def test_gait_state_round_trip(built_fmus, chunking):
    inst = FmuInstance(built_fmus.fmus["GaitSource"])
    inst.instantiate()
    inst.initialize({"subject_seed": 1, **chunking})
    vr = [inst.vr(n) for n in inst.names("output") if inst.vars[n].type == "Real"]

    def run(k0, k1):
        out = []
        for k in range(k0, k1):
            inst.fmu.doStep(k * 0.001, 0.001)
            out.append(inst.fmu.getReal(vr))
        return np.array(out)

    run(0, 900)
    state = inst.fmu.getFMUstate()
    a = run(900, 2600)  # crosses an internal chunk boundary
    inst.fmu.setFMUstate(state)
    b = run(900, 2600)
    inst.fmu.freeFMUstate(state)
    inst.close()
    np.testing.assert_array_equal(a, b)


def test_precompute_stops_at_the_stop_time_and_is_validated(built_fmus):
    """With the host's stop time set, the walk is precomputed only up to it (an hour asked
    for, 1.2 s computed) and the outputs are the same."""
    import gc

    fmu = built_fmus.fmus["GaitSource"]
    _, ref = _run(fmu, 1500)
    inst = FmuInstance(fmu)
    inst.instantiate()
    inst.fmu.setupExperiment(startTime=0.0, stopTime=1.2)
    inst.fmu.enterInitializationMode()
    inst.set("precompute_s", 3600.0)
    inst.fmu.exitInitializationMode()
    # The FMU's Python object lives in this interpreter (fmpy loads the binary in-process).
    slave, = (o for o in gc.get_objects() if type(o).__name__ == "GaitSource"
              and getattr(o, "precompute_s", None) == 3600.0)
    assert sorted(slave._stream._ready) == [1]  # chunk 0 is the current one
    vr = [inst.vr(n) for n in inst.names("output") if inst.vars[n].type == "Real"]
    out = []
    for k in range(1500):  # past the stop time: computed in the steps, as without
        inst.fmu.doStep(k * 0.001, 0.001)
        out.append(inst.fmu.getReal(vr))
    inst.close()
    np.testing.assert_array_equal(np.array(out), ref[1:, :-1])  # ref: from the sample at 0
    for bad in (-1.0, float("nan"), 7200.0):
        inst = FmuInstance(fmu)
        inst.instantiate()
        inst.initialize({"precompute_s": bad})
        assert_refused(inst, "precompute_s")


def test_invalid_speed_is_named(built_fmus):
    inst = FmuInstance(built_fmus.fmus["GaitSource"])
    inst.instantiate()
    inst.initialize({"speed_mps": -1.0})
    assert_refused(inst, "GaitSource: parameter speed_mps must be finite and in [0.2, 2.5] m/s, "
                         "got -1.0")


@pytest.mark.parametrize(
    ("start", "name", "expected"),
    [
        ({"speed_start_mps": 0.8, "speed_end_mps": 9.0, "ramp_end_s": 5.0}, "speed_end_mps",
         "finite and in [0.2, 2.5] m/s, got 9.0"),
        ({"speed_start_mps": -1.0, "speed_end_mps": 1.0, "ramp_end_s": 5.0}, "speed_start_mps",
         "finite and in [0.2, 2.5] m/s, got -1.0"),
        ({"sensor_noise_scale": 1.797e308}, "sensor_noise_scale",
         "finite and in [0, 100], got 1.797e+308"),
        ({"sample_period_s": 1e-300}, "sample_period_s",
         "finite and in [1e-05, 0.05] s, got 1e-300"),
        ({"subject_seed": -1}, "subject_seed", ">= 0, got -1"),
        ({"noise_seed": -2}, "noise_seed", ">= 0, got -2"),
    ],
)
def test_invalid_parameters_are_named_as_the_fmu_calls_them(built_fmus, start, name,
                                                           expected):
    inst = FmuInstance(built_fmus.fmus["GaitSource"])
    inst.instantiate()
    inst.initialize(start)
    assert_refused(inst, f"GaitSource: parameter {name} must be {expected}")
