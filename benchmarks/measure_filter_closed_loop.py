"""Filter memory, observation noise and command smoothing, decided in the closed loop.

For each setting of the PipController parameters ``forgetting_tau_s``, ``noise_scale`` and
``cmd_smoothing_s`` (FMU parameters: no retraining), runs the demo's scenario (speed ramping
0.6 -> 1.3 m/s, CAN latency 1 ms) for several unseen subjects with the FMUs of a build folder
such as ``out/demo/fmus``, and writes the tracking RMSE (prosthesis vs natural ankle, from
t = 3 s) per subject and its RMS over subjects (JSON, default
``out/bench/filter_closed_loop.json``). With ``--baseline`` the BaselineController runs the
same walks once (it has none of these parameters), for the ratio baseline / PIP. With
``--sensors`` only those sensors reach the PipController (e.g. the four IMU channels: the
controller without an insole); the others stay unconnected, i.e. missing.

    python benchmarks/measure_filter_closed_loop.py --fmus out/demo/fmus
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from cosim.demo import demo_gait_start, demo_plant_start, system_toml  # noqa: E402
from cosim.master import run_system  # noqa: E402
from plant_models.channels import OBSERVED_CHANNELS  # noqa: E402

RECORD = ["gait.ankle_angle_deg", "plant.ankle_angle_deg"]


def _summary(per_subject: dict[str, float]) -> dict[str, float]:
    values = np.array(list(per_subject.values()))
    return {"rmse_deg_rms_over_subjects": float(np.sqrt(np.mean(values**2))),
            "rmse_deg_median": float(np.median(values))}


def run_baseline(fmu_dir: Path, subjects, duration_s: float, tmp: Path) -> dict[str, float]:
    """Tracking RMSE of the BaselineController per subject, on the same walks."""
    per_subject = {}
    for seed in subjects:
        gait = demo_gait_start(seed, (0.6, 1.3), duration_s, noise_seed=1)
        text = system_toml("baseline", str(fmu_dir), gait, {}, demo_plant_start(0.001),
                           duration_s, RECORD, connect_sensors=False)
        path = tmp / f"sys_baseline_{seed}.toml"
        path.write_text(text)
        per_subject[str(seed)] = run_system(path, progress=False).metrics["metrics"][
            "tracking"]["rmse"]
    return per_subject


def run(fmu_dir: Path, subjects, taus_s, noise_scales, duration_s: float,
        smoothings_s=(0.0,), baseline: bool = False, sensors=None) -> dict:
    """Tracking RMSE for every (forgetting_tau_s, noise_scale, cmd_smoothing_s) and subject."""
    fmu_dir = fmu_dir.resolve()
    rows = []
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        if baseline:
            t0 = time.perf_counter()
            per = run_baseline(fmu_dir, subjects, duration_s, Path(tmp))
            base = {**_summary(per), "rmse_deg_per_subject": per,
                    "seconds": time.perf_counter() - t0}
            print(json.dumps({"baseline": {k: v for k, v in base.items()
                                           if k != "rmse_deg_per_subject"}}), flush=True)
        for tau, noise, smooth in itertools.product(taus_s, noise_scales, smoothings_s):
            t0 = time.perf_counter()
            per_subject = {}
            for seed in subjects:
                gait = demo_gait_start(seed, (0.6, 1.3), duration_s, noise_seed=1)
                ctrl = {"lookahead_s": 0.02, "forgetting_tau_s": float(tau),
                        "noise_scale": float(noise), "cmd_smoothing_s": float(smooth)}
                text = system_toml("pip", str(fmu_dir), gait, ctrl, demo_plant_start(0.001),
                                   duration_s, RECORD, connect_sensors=True, sensors=sensors)
                path = Path(tmp) / f"sys_{tau}_{noise}_{smooth}_{seed}.toml"
                path.write_text(text)
                res = run_system(path, progress=False)
                per_subject[str(seed)] = res.metrics["metrics"]["tracking"]["rmse"]
            rows.append({
                "forgetting_tau_s": float(tau),
                "noise_scale": float(noise),
                "cmd_smoothing_s": float(smooth),
                **_summary(per_subject),
                "rmse_deg_per_subject": per_subject,
                "seconds": time.perf_counter() - t0,
            })  # fmt: skip
            if base is not None:
                ratio = {k: base["rmse_deg_per_subject"][k] / v for k, v in per_subject.items()}
                rows[-1]["baseline_over_pip"] = {
                    "of_rms": base["rmse_deg_rms_over_subjects"]
                    / rows[-1]["rmse_deg_rms_over_subjects"],
                    "per_subject": ratio,
                    "subjects_2x_better": int(sum(r >= 2.0 for r in ratio.values())),
                    "subjects_pip_better": int(sum(r > 1.0 for r in ratio.values())),
                }
            print(json.dumps({k: v for k, v in rows[-1].items() if k != "rmse_deg_per_subject"}),
                  flush=True)
    doc = {"scenario": {"speed": "0.6 -> 1.3 m/s ramp", "duration_s": duration_s,
                        "can_latency_s": 0.001, "subjects": list(map(int, subjects)),
                        "sensors": list(sensors) if sensors is not None else "all"},
           "rows": rows}
    if base is not None:
        doc["baseline"] = base
    return doc


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmus", type=Path, default=Path("out/demo/fmus"),
                        help="folder with the four FMUs (default: out/demo/fmus)")
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(1000, 1008)),
                        help="GaitSource subject seeds (unseen by the demo's model)")
    parser.add_argument("--taus", type=float, nargs="+", default=[0.2, 0.5, 1.0])
    parser.add_argument("--noise-scales", type=float, nargs="+", default=[1.0, 3.0],
                        help="PipController noise_scale (on top of the model's own)")
    parser.add_argument("--smoothing-ms", type=float, nargs="+", default=[0.0],
                        help="PipController cmd_smoothing_s values, in ms")
    parser.add_argument("--duration", type=float, default=60.0, help="walk length (s)")
    parser.add_argument("--baseline", action="store_true",
                        help="also run the BaselineController on the same walks")
    parser.add_argument("--sensors", nargs="+", default=None, metavar="NAME",
                        help="connect only these PipController sensor inputs (default: all "
                             "8), e.g. the IMUs: shank_angle_deg shank_velocity_dps "
                             "thigh_angle_deg thigh_velocity_dps")
    parser.add_argument("--out", type=Path, default=Path("out/bench/filter_closed_loop.json"))
    args = parser.parse_args(argv)
    if not (args.fmus / "PipController.fmu").is_file():
        parser.error(f"no PipController.fmu in {args.fmus}: run `make demo` first")
    if args.sensors is not None:
        unknown = sorted(set(args.sensors) - set(OBSERVED_CHANNELS))
        if unknown:
            parser.error(f"--sensors: unknown {unknown}; the sensors are {list(OBSERVED_CHANNELS)}")
    doc = run(args.fmus, args.subjects, args.taus, args.noise_scales, args.duration,
              [ms / 1000.0 for ms in args.smoothing_ms], baseline=args.baseline,
              sensors=args.sensors)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
