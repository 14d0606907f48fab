"""The fault-injection suite (issue 6): the PIP prosthesis under sensor and CAN faults.

One session fixture trains a PIP on synthetic walker data (3 subjects x 3 speeds x 30 s at
100 Hz) and builds the FMUs once; every run is an unseen subject (GaitSource
``subject_seed = 1000``) walking at a constant 1.0 m/s for 20 s with a 1 ms step, gait ->
PIP controller -> ankle actuator, with ``[[faults]]`` entries in the system file. Runs are
cached per fault list for the session, so the fault-free reference is simulated once.

Everything is marked ``faults`` (``make test-faults``) except a small part that runs in
``make test``: one fault kind end-to-end and the no-NaN / in-range check for three kinds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fmu_src.runtime import STATUS_FALLBACK, STATUS_PHASE_SENSORS_LOST, fallback_weight

pytestmark = pytest.mark.fmu

CMD_MIN, CMD_MAX = -30.0, 30.0
WALK_S = 20.0
SPEED_MPS = 1.0
UNSEEN_SEED = 1000
TRACK_START_S = 3.0
SD_TOLERANCE = 5e-3
"""Allowed decrease (relative) of the mean predicted SD when one more sensor fails: fewer
observations never shrink the posterior at a given phase, but a failed sensor moves the
estimated phase, and the SD is averaged over the phases the estimator visited (0.1 % seen)."""

_RECORD = ("gait.ankle_angle_deg", "plant.ankle_angle_deg", "controller.ankle_angle_cmd_deg",
           "controller.ankle_angle_deg_sd", "controller.status", "controller.phase_pct",
           "gait.phase_pct")


@dataclass
class Suite:
    root: Path
    fmus: dict[str, Path]
    cache: dict[str, Any]


@pytest.fixture(scope="session")
def suite(tmp_path_factory) -> Suite:
    """Train a PIP on synthetic walkers and build all FMUs once per session."""
    from cosim.demo import CONFIG_PATH
    from fmu_src.build_all import build_all_fmus
    from pip_model.config import PIPConfig
    from pip_model.primitive import PeriodicInteractionPrimitive
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subjects
    from plant_models.sensors import SensorConfig

    root = tmp_path_factory.mktemp("fault_suite")
    sensors = SensorConfig()
    recs = [simulate_walk(subj, SpeedProfile.constant(v), 30.0, 100.0, sensors, seed=17 * k + 1)
            for k, (subj, v) in enumerate((s, v) for s in draw_subjects(3, 0)
                                          for v in (0.7, 1.0, 1.3))]
    pip = PeriodicInteractionPrimitive(PIPConfig.from_toml(CONFIG_PATH)).fit(recs)
    model = pip.save(root / "model.npz")
    fmus = build_all_fmus(model, root / "fmus")
    return Suite(root=root, fmus=fmus, cache={})


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else repr(v)
    return json.dumps(str(v))


def system_text(fmus: dict[str, Path], faults: Sequence[dict[str, Any]] = (),
                stop_time_s: float = WALK_S, controller: dict[str, Any] | None = None) -> str:
    """A prosthesis system file (gait -> PIP controller -> actuator) with ``[[faults]]``."""
    from cosim.demo import system_toml

    gait = {"subject_seed": UNSEEN_SEED, "speed_mps": SPEED_MPS, "speed_start_mps": SPEED_MPS,
            "speed_end_mps": SPEED_MPS, "noise_seed": 1}
    ctrl = {"lookahead_s": 0.02, "cmd_min_deg": CMD_MIN, "cmd_max_deg": CMD_MAX,
            "cmd_max_rate_dps": 400.0, **(controller or {})}
    plant = {"can_latency_s": 0.001, "can_jitter_s": 0.0, "can_loss_probability": 0.0,
             "spring_stiffness_Nm_per_rad": 600.0}
    text = system_toml("pip", str(fmus["PipController"].parent), gait, ctrl, plant,
                       stop_time_s, _RECORD, connect_sensors=True)
    for f in faults:
        text += "\n[[faults]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in f.items())
    return text


def run(s: Suite, faults: Sequence[dict[str, Any]] = (),
        controller: dict[str, Any] | None = None):
    """Run (cached per fault list and controller parameters) and return the RunResult."""
    key = json.dumps([list(faults), controller or {}], sort_keys=True)
    if key not in s.cache:
        path = s.root / f"system_{len(s.cache)}.toml"
        path.write_text(system_text(s.fmus, faults, controller=controller), encoding="utf-8")
        from cosim.master import run_system

        s.cache[key] = run_system(path, progress=False)
    return s.cache[key]


def rmse(res, t0: float = TRACK_START_S, t1: float = math.inf) -> float:
    t = res.time_s
    e = res["plant.ankle_angle_deg"] - res["gait.ankle_angle_deg"]
    keep = (t >= t0) & (t < t1)
    return float(np.sqrt(np.mean(e[keep] ** 2)))


def stride_s(res) -> float:
    """Mean stride time of the walker (from the wraps of the true phase)."""
    ph = res["gait.phase_pct"]
    wraps = np.flatnonzero(np.diff(ph) < -50.0)
    return float(np.mean(np.diff(res.time_s[wraps])))


def assert_safe_command(res) -> None:
    cmd = res["controller.ankle_angle_cmd_deg"]
    assert np.all(np.isfinite(cmd)), "non-finite command reached the actuator"
    assert cmd.min() >= CMD_MIN and cmd.max() <= CMD_MAX, (cmd.min(), cmd.max())
    assert np.all(np.isfinite(res["plant.ankle_angle_deg"]))


SENSOR = "gait.shank_angle_deg"
WINDOW = {"start_s": 5.0, "end_s": 15.0}
SIGNAL_FAULTS = {
    "dropout_nan": {"kind": "dropout", "mode": "nan"},
    "dropout_zero": {"kind": "dropout", "mode": "zero"},
    "dropout_hold": {"kind": "dropout", "mode": "hold"},
    "stuck": {"kind": "stuck", "value": 45.0},
    "bias": {"kind": "bias", "offset": 25.0},
    "drift": {"kind": "drift", "rate_per_s": 10.0},
    "gain": {"kind": "gain", "factor": -3.0},
    "noise": {"kind": "noise", "sd": 20.0, "seed": 3},
    "spikes": {"kind": "spikes", "amplitude": 1e6, "rate_hz": 20.0, "seed": 4},
    "delay": {"kind": "delay", "delay_s": 0.3},
    "quantize": {"kind": "quantize", "step": 10.0},
}
CAN_FAULTS = {
    "can_latency": {"kind": "can_latency", "latency_s": 0.05},
    "can_jitter": {"kind": "can_jitter", "jitter_s": 0.02},
    "can_loss": {"kind": "can_loss", "probability": 0.3},
}


def fault_entries(name: str) -> list[dict[str, Any]]:
    if name in CAN_FAULTS:
        return [{"signal": "plant", **CAN_FAULTS[name]}]
    return [{"signal": SENSOR, **WINDOW, **SIGNAL_FAULTS[name]}]


QUICK = ("dropout_nan", "spikes", "can_loss")


# -- unmarked part (runs in `make test`) ------------------------------------------------------
@pytest.mark.parametrize("name", QUICK)
def test_quick_no_nan_or_out_of_range_command(suite, name):
    assert_safe_command(run(suite, fault_entries(name)))


def test_quick_spikes_end_to_end(suite):
    """Huge spikes on the shank angle: gated, the walk stays close to fault-free."""
    clean, res = run(suite), run(suite, fault_entries("spikes"))
    assert_safe_command(clean)
    assert rmse(res) <= 1.5 * rmse(clean), (rmse(res), rmse(clean))


def test_fallback_weight_is_smooth_and_bounded():
    assert fallback_weight(1.0, 8.0) == 0.0 and fallback_weight(8.0, 8.0) == 0.0
    assert fallback_weight(16.0, 8.0) == 1.0 and fallback_weight(math.nan, 8.0) == 1.0
    assert fallback_weight(12.0, 8.0) == pytest.approx(0.5)
    assert fallback_weight(1e9, 0.0) == 0.0  # 0 disables
    w = [fallback_weight(x, 8.0) for x in np.linspace(7.0, 17.0, 101)]
    assert np.all(np.diff(w) >= 0) and np.max(np.abs(np.diff(w))) < 0.02


def test_quick_sd_fallback_engages(suite):
    """A threshold below the predicted SD: FALLBACK is set and the command follows the prior."""
    clean = run(suite)
    res = run(suite, controller={"fallback_sd_deg": 1.0})
    assert_safe_command(res)
    t = res.time_s
    fb = (res["controller.status"].astype(np.int64) & STATUS_FALLBACK) != 0
    assert fb[t >= TRACK_START_S].mean() > 0.9
    assert not ((clean["controller.status"].astype(np.int64) & STATUS_FALLBACK) != 0).any()
    print(f"\nfallback everywhere: RMSE {rmse(res):.3f} deg vs PIP {rmse(clean):.3f} deg")
    assert rmse(res) <= 3.0 * rmse(clean)


# -- the faults suite -------------------------------------------------------------------------
@pytest.mark.faults
@pytest.mark.parametrize("name", [n for n in (*SIGNAL_FAULTS, *CAN_FAULTS) if n not in QUICK])
def test_no_nan_or_out_of_range_command(suite, name):
    assert_safe_command(run(suite, fault_entries(name)))


FAIL_ORDER = ("heel_pressure_mbar", "meta1_pressure_mbar", "meta4_pressure_mbar",
              "toe_pressure_mbar", "thigh_angle_deg", "thigh_velocity_dps")


def _failing(k: int) -> list[dict[str, Any]]:
    return [{"signal": f"gait.{s}", "kind": "dropout", "mode": "nan"} for s in FAIL_ORDER[:k]]


@pytest.mark.faults
def test_graceful_degradation_as_sensors_fail_one_after_another(suite):
    clean = run(suite)
    base = rmse(clean)
    rows = []
    for k in range(len(FAIL_ORDER) + 1):
        res = run(suite, _failing(k))
        assert_safe_command(res)
        t = res.time_s
        sd = float(np.mean(res["controller.ankle_angle_deg_sd"][t >= TRACK_START_S]))
        rows.append((k, rmse(res), sd))
    print("\nk failed, RMSE (deg), mean SD (deg):", rows)
    for k, err, _ in rows:
        assert err <= (1.0 + 0.25 * k) * base, (k, err, base, rows)
    for (_, _, sd_a), (k, _, sd_b) in zip(rows, rows[1:], strict=False):
        assert sd_b >= sd_a * (1.0 - SD_TOLERANCE), (k, sd_a, sd_b, rows)


@pytest.mark.faults
def test_recovery_after_a_bias_ends(suite):
    faults = [{"signal": SENSOR, "kind": "bias", "offset": 20.0, "start_s": 8.0, "end_s": 10.0}]
    clean, res = run(suite), run(suite, faults)
    assert_safe_command(res)
    t0 = 10.0 + 2.0 * stride_s(clean)
    after, ref = rmse(res, t0), rmse(clean, t0)
    print(f"\nrecovery: stride {stride_s(clean):.3f} s; RMSE from {t0:.2f} s {after:.3f} deg "
          f"vs fault-free {ref:.3f} deg; during 8-10 s {rmse(res, 8.0, 10.0):.3f} deg vs "
          f"{rmse(clean, 8.0, 10.0):.3f}")
    assert after <= 1.10 * ref, (after, ref)


OUTAGE_BOUND = 3.0
"""RMSE during the 2 s phase-sensor outage at most this many times the fault-free RMSE."""


@pytest.mark.faults
def test_phase_sensor_outage_keeps_walking_and_recovers(suite):
    faults = [{"signal": f"gait.{s}", "kind": "dropout", "mode": "nan", "start_s": 8.0,
               "end_s": 10.0} for s in ("shank_angle_deg", "shank_velocity_dps")]
    clean, res = run(suite), run(suite, faults)
    assert_safe_command(res)
    t = res.time_s
    status = res["controller.status"].astype(np.int64)
    during = (t >= 8.05) & (t < 10.0)
    lost = (status & STATUS_PHASE_SENSORS_LOST) != 0
    out, ref_out = rmse(res, 8.0, 10.0), rmse(clean, 8.0, 10.0)
    t0 = 10.0 + 2.0 * stride_s(clean)
    after, ref = rmse(res, t0), rmse(clean, t0)
    print(f"\noutage: RMSE 8-10 s {out:.3f} deg (fault-free {ref_out:.3f}, whole fault-free "
          f"{rmse(clean):.3f}); after {t0:.2f} s {after:.3f} vs {ref:.3f}; "
          f"PHASE_SENSORS_LOST during {lost[during].mean():.3f}, "
          f"before {lost[(t >= TRACK_START_S) & (t < 8.0)].mean():.3f}, "
          f"after {lost[t >= 10.1].mean():.3f}")
    assert lost[during].all()
    assert not lost[(t >= TRACK_START_S) & (t < 8.0)].any()
    # Back in use within one stride: right after the outage the returning sensors may be held
    # out (plausibility gating) until they agree with the running phase again.
    assert not lost[t >= 10.0 + stride_s(clean)].any()
    assert out <= OUTAGE_BOUND * rmse(clean), (out, rmse(clean))
    assert after <= 1.10 * ref, (after, ref)


@pytest.mark.faults
def test_a_stuck_shank_imu_hands_the_phase_to_the_thigh(suite):
    """The shank IMU stuck for 2 s: its values stay finite, the frozen-input check holds them
    out, and the model's fallback pair (the thigh IMU, configs/pip.toml) tracks the phase.
    The status word says so (PHASE_FALLBACK from the estimator, and PHASE_SENSORS_LOST,
    which missing inputs alone would not set here)."""
    faults = [{"signal": f"gait.{s}", "kind": "stuck", "start_s": 8.0, "end_s": 10.0}
              for s in ("shank_angle_deg", "shank_velocity_dps")]
    res = run(suite, faults)
    assert_safe_command(res)
    t = res.time_s
    status = res["controller.status"].astype(np.int64)
    held = (t >= 8.2) & (t < 10.0)  # past the frozen-input check's 0.1 s
    fallback = (status & 256) != 0  # pip_model.online.Status.PHASE_FALLBACK
    assert fallback[held].mean() > 0.05  # on the update samples, every 10 ms
    assert not fallback[(t >= TRACK_START_S) & (t < 8.0)].any()
    assert ((status & STATUS_PHASE_SENSORS_LOST) != 0)[held].all()
    err = (res["controller.phase_pct"] - res["gait.phase_pct"] + 50.0) % 100.0 - 50.0
    print(f"\nstuck shank: fallback on {fallback[held].mean():.3f} of the samples, phase RMSE "
          f"8.2-10 s {np.sqrt(np.mean(err[held] ** 2)):.2f} %")
