"""The delayed-input check offline: false alarms on live sensors, and what it saves on late ones.

A trained model file (default: the demo's, ``out/demo/model.npz``) streams walks at 100 Hz
through the online estimator, once per setting: each threshold of ``delayed_input_s`` (0 = the
check off) with each bound of ``delayed_input_bound_s`` on the ``--bound-channels`` (0 = no
bound; the model's own bounds are replaced):

- ``fault_free``: 12 unseen subjects (seeds 2000-2011) x 3 walks (60 s ramp 0.6 -> 1.3 m/s,
  30 s at 0.8 and at 1.2 m/s): ankle RMSE from 3 s, over walks (RMS), and the seconds a live
  channel was flagged (a false alarm);
- ``fault_free_slow``: 12 other unseen subjects (seeds 3000-3011) x 30 s at each of
  ``--slow-speeds`` (default 0.3, 0.4, 0.5, 0.7 m/s; the training speeds start at 0.5): per
  speed, the walks with a live channel flagged, the share of samples flagged, and the ankle and
  knee RMSE from 3 s (the knee rests on the shank and thigh, which false alarms hide);
- ``delayed``: the sensor-fault campaign's 2 subjects (1001, 1002) at 1.1 m/s for 20 s, each
  observed channel 20 / 50 / 100 ms late from 10 s (the walker's own samples, shifted): ankle
  RMSE from 5 s and the seconds flagged; and each channel 50 / 100 ms late from the start
  (``... from start``), which only a bound can see.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_delay_check.py \\
        --model out/demo/model.npz --thresholds 0 0.03 --bounds 0 0.06 \\
        --out out/bench/delay_check.json
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pip_model.config import PIPConfig  # noqa: E402
from pip_model.online import Status  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subject  # noqa: E402

SAMPLE_RATE_HZ = 100.0
FREE_SUBJECTS = tuple(range(2000, 2012))
SLOW_SUBJECTS = tuple(range(3000, 3012))
SLOW_WALK_S = 30.0
FREE_WALKS = (
    ("ramp 0.6-1.3 m/s, 60 s", lambda: SpeedProfile.ramp(0.6, 1.3, 0.0, 60.0), 60.0, 9),
    ("0.8 m/s, 30 s", lambda: SpeedProfile.constant(0.8), 30.0, 3),
    ("1.2 m/s, 30 s", lambda: SpeedProfile.constant(1.2), 30.0, 4),
)
DELAY_SUBJECTS = (1001, 1002)
DELAYS_SAMPLES = (2, 5, 10)
FAULT_START_S = 10.0
ESTIMATOR_OPTIONS: dict = {}
"""Further keyword arguments of every estimator (``--drop-late-heel-strikes``)."""


def stream_channels(model, x: np.ndarray, threshold_s: float, channels=("ankle_angle_deg",)
                    ) -> tuple[np.ndarray, float]:
    """Estimates of ``channels`` per sample, shape (n_samples, len(channels)), and the seconds
    with DELAYED_INPUT set."""
    est = model.start_estimator(sample_period_s=1.0 / SAMPLE_RATE_HZ,
                                delayed_input_s=threshold_s, **ESTIMATOR_OPTIONS)
    idx = [model.channel_names.index(c) for c in channels]
    values, flagged = np.empty((len(x), len(idx))), 0
    for k, row in enumerate(x):
        r = est.step(row)
        values[k] = r.mean[idx]
        flagged += bool(r.status & Status.DELAYED_INPUT)
    return values, flagged / SAMPLE_RATE_HZ


def stream(model, x: np.ndarray, threshold_s: float) -> tuple[np.ndarray, float]:
    """Ankle estimate per sample and the seconds with DELAYED_INPUT set."""
    values, flagged_s = stream_channels(model, x, threshold_s)
    return values[:, 0], flagged_s


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


START_DELAYS_SAMPLES = (5, 10)


def with_bounds(model, channels, bound_s: float):
    """The model with ``delayed_input_bound_s`` set to ``bound_s`` on ``channels`` (0: none)."""
    bounds = {c: bound_s for c in channels} if bound_s > 0 else {}
    m = copy.copy(model)  # a shallow copy: the fitted arrays are shared
    m.config = dataclasses.replace(
        model.config, filter=dataclasses.replace(model.config.filter,
                                                 delayed_input_bound_s=bounds))
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=Path("out/demo/model.npz"))
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.0, 0.03],
                    help="delayed_input_s values to compare (0 = off)")
    ap.add_argument("--bounds", type=float, nargs="+", default=[0.0, 0.06],
                    help="delayed_input_bound_s values on --bound-channels (0 = none)")
    ap.add_argument("--bound-channels", nargs="+", default=None,
                    help="channels the bounds apply to (default: those of [filter] "
                         "delayed_input_bound_s in --config)")
    ap.add_argument("--config", type=Path, default=Path("configs/pip.toml"),
                    help="config whose bounded channels are the default --bound-channels")
    ap.add_argument("--slow-speeds", type=float, nargs="*", default=[0.3, 0.4, 0.5, 0.7],
                    help="speeds (m/s) of the slow fault-free walks (none: skip them)")
    ap.add_argument("--subjects-per-part", type=int, default=None, metavar="N",
                    help="only the first N subjects of each part (a quick run; default all)")
    ap.add_argument("--drop-late-heel-strikes", action="store_true",
                    help="drop a heel sensor flagged late with its strikes (as before they "
                         "were kept, shifted by its measured delay)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/delay_check.json"))
    args = ap.parse_args(argv)
    ESTIMATOR_OPTIONS.clear()
    if args.drop_late_heel_strikes:
        ESTIMATOR_OPTIONS["use_late_heel_strikes"] = False
    if args.subjects_per_part is not None and args.subjects_per_part < 1:
        ap.error(f"--subjects-per-part: expected >= 1, got {args.subjects_per_part}")
    n_part = args.subjects_per_part
    free_subjects, slow_subjects, delay_subjects = (
        part[:n_part] for part in (FREE_SUBJECTS, SLOW_SUBJECTS, DELAY_SUBJECTS))
    if any(not (0 < v <= 3) for v in args.slow_speeds):
        ap.error(f"--slow-speeds: expected speeds in (0, 3] m/s, got {args.slow_speeds}")
    if args.bound_channels is None:
        args.bound_channels = [c for c, _ in
                               PIPConfig.from_toml(args.config).filter.delayed_input_bound_s]
    base = PeriodicInteractionPrimitive.load(args.model)
    obs = list(base.observed_names)
    unknown = sorted(set(args.bound_channels) - set(obs))
    if unknown:
        ap.error(f"--bound-channels: {unknown} are not observed channels of the model: {obs}")
    # The check off is off whatever the bound: run it once.
    settings = [(f"{t}/{b}", with_bounds(base, args.bound_channels, b), t)
                for t in args.thresholds for b in (args.bounds if t > 0 else args.bounds[:1])]
    t0 = time.perf_counter()
    out: dict = {"model": str(args.model), "settings": [s[0] for s in settings],
                 "estimator_options": dict(ESTIMATOR_OPTIONS),
                 "bound_channels": args.bound_channels, "sample_rate_hz": SAMPLE_RATE_HZ,
                 "subjects": {"fault_free": list(free_subjects), "fault_free_slow":
                              list(slow_subjects), "delayed": list(delay_subjects)},
                 "fault_free": {}, "delayed": {}}
    errs = {name: [] for name, _, _ in settings}
    flagged = {name: 0.0 for name, _, _ in settings}
    total_s = 0.0
    for sid in free_subjects:
        for walk, profile, duration_s, seed in FREE_WALKS:
            rec = simulate_walk(draw_subject(sid), profile(), duration_s, SAMPLE_RATE_HZ,
                                seed=seed)
            x, truth = rec.select(obs), rec.data[:, rec.channel_names.index("ankle_angle_deg")]
            k0 = round(3.0 * SAMPLE_RATE_HZ)
            total_s += duration_s
            for name, m, t in settings:
                ankle, f = stream(m, x, t)
                errs[name].append(rmse(ankle[k0:], truth[k0:]))
                flagged[name] += f
                if f:
                    out["fault_free"].setdefault("walks_flagged", []).append(
                        {"subject": sid, "walk": walk, "setting": name, "flagged_s": f})
        print(f"fault-free subject {sid} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    out["fault_free"]["walking_s"] = total_s
    out["fault_free"]["per_setting"] = {
        name: {"ankle_rmse_deg": float(np.sqrt(np.mean(np.square(errs[name])))),
               "flagged_s": flagged[name]} for name, _, _ in settings}
    slow: dict = {}
    for v in args.slow_speeds:
        cells = {name: {"walks_flagged": 0, "flagged_s": 0.0, "ankle": [], "knee": []}
                 for name, _, _ in settings}
        for sid in slow_subjects:
            rec = simulate_walk(draw_subject(sid), SpeedProfile.constant(v), SLOW_WALK_S,
                                SAMPLE_RATE_HZ, seed=sid)
            x = rec.select(obs)
            truth = rec.select(["ankle_angle_deg", "knee_angle_deg"])
            k0 = round(3.0 * SAMPLE_RATE_HZ)
            for name, m, t in settings:
                est, f = stream_channels(m, x, t, ("ankle_angle_deg", "knee_angle_deg"))
                cell = cells[name]
                cell["walks_flagged"] += f > 0
                cell["flagged_s"] += f
                cell["ankle"].append(rmse(est[k0:, 0], truth[k0:, 0]))
                cell["knee"].append(rmse(est[k0:, 1], truth[k0:, 1]))
        slow[f"{v:g}"] = {
            name: {"walks_flagged": c["walks_flagged"], "walks": len(slow_subjects),
                   "flagged_share": c["flagged_s"] / (len(slow_subjects) * SLOW_WALK_S),
                   "ankle_rmse_deg": float(np.sqrt(np.mean(np.square(c["ankle"])))),
                   "knee_rmse_deg": float(np.sqrt(np.mean(np.square(c["knee"]))))}
            for name, c in cells.items()}
        print(f"slow walks at {v:g} m/s done ({time.perf_counter() - t0:.0f} s)", flush=True)
    out["fault_free_slow"] = slow
    keys = []
    for sid in delay_subjects:
        rec = simulate_walk(draw_subject(sid), SpeedProfile.constant(1.1), 20.0, SAMPLE_RATE_HZ,
                            seed=5)
        x, truth = rec.select(obs), rec.data[:, rec.channel_names.index("ankle_angle_deg")]
        k0, kf = round(5.0 * SAMPLE_RATE_HZ), round(FAULT_START_S * SAMPLE_RATE_HZ)
        rows = {"fault-free": {name: rmse(stream(m, x, t)[0][k0:], truth[k0:])
                               for name, m, t in settings}}
        cases = []
        for j, ch in enumerate(obs):
            for d in DELAYS_SAMPLES:
                late = x.copy()
                late[kf:, j] = x[kf - d:-d, j]
                cases.append((f"{ch} {1000 * d / SAMPLE_RATE_HZ:.0f} ms", late))
            for d in START_DELAYS_SAMPLES:
                late = x.copy()
                late[d:, j], late[:d, j] = x[:-d, j], x[0, j]
                cases.append((f"{ch} {1000 * d / SAMPLE_RATE_HZ:.0f} ms from start", late))
        for key, late in cases:
            cell = {}
            for name, m, t in settings:
                ankle, f = stream(m, late, t)
                cell[name] = {"ankle_rmse_deg": rmse(ankle[k0:], truth[k0:]), "flagged_s": f}
            rows[key] = cell
        keys = [k for k, _ in cases]
        out["delayed"][str(sid)] = rows
        print(f"delayed subject {sid} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    out["wall_time_s"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(json.dumps(out["fault_free"]["per_setting"], indent=1))
    for v, cells in slow.items():
        print(f"fault-free {v} m/s, walks flagged / share / ankle / knee RMSE (deg): " + "; ".join(
            f"{name} {c['walks_flagged']}/{c['walks']} {100 * c['flagged_share']:.1f} % "
            f"{c['ankle_rmse_deg']:.2f} {c['knee_rmse_deg']:.2f}" for name, c in cells.items()))
    print(f"{'mean of subjects ' + ', '.join(map(str, delay_subjects)):38s} "
          + " ".join(f"{name:>10s}" for name, _, _ in settings))
    for key in keys:
        cells = [out["delayed"][str(s)][key] for s in delay_subjects]
        print(f"{key:38s} " + " ".join(
            f"{np.mean([c[name]['ankle_rmse_deg'] for c in cells]):10.2f}"
            for name, _, _ in settings))
    print(f"wrote {args.out} ({out['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
