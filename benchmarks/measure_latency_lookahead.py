"""CAN latency vs prediction lookahead: closed-loop tracking of the PIP prosthesis.

Runs the prosthesis system (GaitSource -> PipController -> AnkleActuator, FMUs from a build
folder such as ``out/demo/fmus``) for an unseen subject at constant speed with CAN latencies
0 and 5 ms (and more with ``--latencies-ms``), each with the lookahead that compensates it
(``base lookahead + latency``) and without compensation, and writes the tracking RMSE table
as JSON (default ``out/bench/latency_lookahead.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from cosim.demo import system_toml  # noqa: E402
from cosim.master import run_system  # noqa: E402

RECORD = ["gait.ankle_angle_deg", "plant.ankle_angle_deg", "controller.ankle_angle_cmd_deg"]


def run(
    fmu_dir: Path,
    out: Path,
    latencies_ms=(0.0, 5.0),
    base_lookahead_s: float = 0.02,
    speed_mps: float = 1.0,
    duration_s: float = 30.0,
    subject_seed: int = 1000,
) -> dict:
    """Tracking RMSE for each latency, with and without latency compensation."""
    fmu_dir = fmu_dir.resolve()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for lat_ms in latencies_ms:
            for compensate in (False, True):
                if lat_ms == 0 and compensate:
                    continue
                lookahead = base_lookahead_s + (lat_ms / 1000 if compensate else 0.0)
                text = system_toml(
                    "pip",
                    str(fmu_dir),
                    {
                        "subject_seed": subject_seed,
                        "speed_mps": speed_mps,
                        "speed_start_mps": speed_mps,
                        "speed_end_mps": speed_mps,
                        "noise_seed": 1,
                    },
                    {"lookahead_s": lookahead},
                    {"can_latency_s": lat_ms / 1000},
                    duration_s,
                    RECORD,
                    connect_sensors=True,
                )
                path = Path(tmp) / f"sys_{lat_ms}_{compensate}.toml"
                path.write_text(text)
                res = run_system(path, progress=False)
                tr = res.metrics["metrics"]["tracking"]
                rows.append(
                    {
                        "latency_ms": lat_ms,
                        "lookahead_s": lookahead,
                        "compensated": compensate,
                        "rmse_deg": tr["rmse"],
                        "mae_deg": tr["mae"],
                    }
                )
                print(rows[-1], flush=True)
    ref = next(r["rmse_deg"] for r in rows if r["latency_ms"] == 0)
    for r in rows:
        r["rmse_ratio_to_0ms"] = r["rmse_deg"] / ref
    doc = {
        "speed_mps": speed_mps,
        "duration_s": duration_s,
        "subject_seed": subject_seed,
        "base_lookahead_s": base_lookahead_s,
        "rows": rows,
        "target": "with 5 ms latency, compensated RMSE within 20 % of the 0 ms RMSE",
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2))
    return doc


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=Path, default=Path("out/demo/fmus"))
    parser.add_argument("--out", type=Path, default=Path("out/bench/latency_lookahead.json"))
    parser.add_argument("--latencies-ms", type=float, nargs="+", default=[0.0, 5.0])
    parser.add_argument("--duration-s", type=float, default=30.0)
    args = parser.parse_args(argv)
    run(args.fmus, args.out, tuple(args.latencies_ms), duration_s=args.duration_s)
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
