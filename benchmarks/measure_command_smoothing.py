"""Command smoothing of the PIP controller: closed-loop tracking on the demo's walk.

Runs the demo's scenario (unseen subject 1000 walking 60 s, speed ramping 0.6 -> 1.3 m/s,
CAN latency 1 ms) with the FMUs of a build folder such as ``out/demo/fmus`` (built from the
current ``fmu_src``) for several values of the PipController parameter ``cmd_smoothing_s``, and
writes, per value (JSON, default ``out/bench/command_smoothing.json``):

- tracking RMSE (prosthesis vs natural ankle), command RMSE (command vs natural ankle) and
  actuator RMSE (prosthesis vs command), from t = 3 s as in the demo;
- the command's high-frequency content: RMS of the command minus its 50 ms centred moving
  average (deg), which the posterior's small steps at each update make;
- the RMS motor current (A).

    python benchmarks/measure_command_smoothing.py --fmus out/demo/fmus
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from cosim.demo import (  # noqa: E402
    TRACKING_START_S,
    demo_gait_start,
    demo_plant_start,
    system_toml,
)
from cosim.master import run_system  # noqa: E402

RECORD = [
    "gait.ankle_angle_deg",
    "plant.ankle_angle_deg",
    "controller.ankle_angle_cmd_deg",
    "plant.motor_current_A",
]
SUBJECT_SEED = 1000  # the demo's unseen subject and sensor-noise seed
NOISE_SEED = 1
RAMP_MPS = (0.6, 1.3)
HF_WINDOW_S = 0.05


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def high_frequency_rms(x: np.ndarray, window: int) -> float:
    """RMS of ``x`` minus its centred moving average over ``window`` samples."""
    kernel = np.ones(window) / window
    smooth = np.convolve(x, kernel, mode="same")
    h = window // 2
    return _rms((x - smooth)[h:-h])


def run(fmu_dir: Path, smoothing_s=(0.0, 0.005, 0.01, 0.02, 0.04), duration_s: float = 60.0,
        lookahead_s: float = 0.02) -> dict:
    """One closed-loop run per smoothing time constant; the table as a dict."""
    fmu_dir = fmu_dir.resolve()
    gait = demo_gait_start(SUBJECT_SEED, RAMP_MPS, duration_s, NOISE_SEED)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for tau in smoothing_s:
            text = system_toml(
                "pip", str(fmu_dir), gait,
                {"lookahead_s": lookahead_s, "cmd_smoothing_s": float(tau)},
                demo_plant_start(0.001), duration_s, RECORD, connect_sensors=True,
            )  # fmt: skip
            path = Path(tmp) / f"sys_{tau}.toml"
            path.write_text(text)
            res = run_system(path, progress=False)
            cols = {s: res.values[:, j] for j, s in enumerate(res.signals)}
            keep = res.time_s >= TRACKING_START_S
            nat = cols["gait.ankle_angle_deg"][keep]
            pros = cols["plant.ankle_angle_deg"][keep]
            cmd = cols["controller.ankle_angle_cmd_deg"][keep]
            window = round(HF_WINDOW_S / 0.001)
            rows.append({
                "cmd_smoothing_s": float(tau),
                "tracking_rmse_deg": _rms(pros - nat),
                "command_rmse_deg": _rms(cmd - nat),
                "actuator_rmse_deg": _rms(pros - cmd),
                "command_high_frequency_rms_deg": high_frequency_rms(cmd, window),
                "motor_current_rms_A": _rms(cols["plant.motor_current_A"][keep]),
            })  # fmt: skip
            print(json.dumps(rows[-1]), flush=True)
    return {
        "scenario": {"gait": gait, "duration_s": duration_s, "lookahead_s": lookahead_s,
                     "can_latency_s": 0.001, "tracking_start_s": TRACKING_START_S},
        "high_frequency_window_s": HF_WINDOW_S,
        "rows": rows,
    }  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmus", type=Path, default=Path("out/demo/fmus"),
                        help="folder with the four FMUs (default: out/demo/fmus)")
    parser.add_argument("--smoothing-ms", type=float, nargs="+",
                        default=[0.0, 5.0, 10.0, 20.0, 40.0])
    parser.add_argument("--duration", type=float, default=60.0, help="walk length (s)")
    parser.add_argument("--out", type=Path, default=Path("out/bench/command_smoothing.json"))
    args = parser.parse_args(argv)
    if not (args.fmus / "PipController.fmu").is_file():
        parser.error(f"no PipController.fmu in {args.fmus}: run `make demo` or "
                     "`pipcosim build-fmus --model MODEL --out DIR` first")
    doc = run(args.fmus, [ms / 1000.0 for ms in args.smoothing_ms], args.duration)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
