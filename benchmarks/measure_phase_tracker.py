"""Phase-tracker gains on the walker, with and without the heel-pressure sensor.

A population of its own seed (no subject of the paper experiment or the demo): 3 training
subjects x 5 speeds x 60 s, 3 test subjects x 5 speeds x 40 s, 100 Hz, default sensors. The PIP
of ``configs/pip.toml`` is fitted once; each tracker setting streams every test recording
through the estimator twice, once as recorded and once with the heel-pressure channel missing
(NaN), and the phase RMSE (% of the cycle, after 5 s) is reported for both. This is the
measurement behind ``anchored_phase_gain`` and ``heel_strike_gain`` in ``configs/pip.toml``.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_phase_tracker.py --population 7 11
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pip_model.config import PIPConfig  # noqa: E402
from pip_model.phase import phase_difference  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subjects  # noqa: E402

SPEEDS_MPS = (0.5, 0.7, 0.9, 1.1, 1.3)
WARMUP_SAMPLES = 500
SETTINGS = {
    # name: (anchored_phase_gain, spread_scale_pct, heel_strike_gain); phase_gain stays 0.05
    "one_gain_0.05_strike_0.5": (None, 1.5, 0.5),
    "anchored_0.02_strike_0.5": (0.02, 1.5, 0.5),
    "anchored_0.02_strike_0.8": (0.02, 1.5, 0.8),
    "anchored_0.01_strike_0.5": (0.01, 1.5, 0.5),
    "anchored_0.01_strike_0.8": (0.01, 1.5, 0.8),
    "anchored_0.01_strike_0.8_spread_0.75": (0.01, 0.75, 0.8),
}


def measure(population: int) -> dict:
    """Phase RMSE per setting on one population; returns a JSON-friendly dict."""
    subjects = draw_subjects(6, population)
    recs = {}
    for k, (s, v) in enumerate((s, v) for s in subjects for v in SPEEDS_MPS):
        duration = 60.0 if s.subject_id < 3 else 40.0
        recs[(s.subject_id, v)] = simulate_walk(
            s, SpeedProfile.constant(v), duration, 100.0, seed=population * 1000 + k
        )
    cfg = PIPConfig.from_toml(Path(__file__).resolve().parents[1] / "configs" / "pip.toml")
    model = PeriodicInteractionPrimitive(cfg).fit(
        [recs[(i, v)] for i in range(3) for v in SPEEDS_MPS]
    )
    tests = [(sid, v) for sid in (3, 4, 5) for v in SPEEDS_MPS]
    inputs = {key: recs[key].select(model.observed_names) for key in tests}
    heel = model.observed_names.index("heel_pressure_mbar")

    def phase_rmse(tracker, heel_missing: bool) -> float:
        errors = []
        for key in tests:
            x = inputs[key].copy()
            if heel_missing:
                x[:, heel] = np.nan
            est = model.start_estimator(sample_period_s=0.01, tracker=tracker)
            phase = np.array([est.step(row).phase_pct for row in x])
            errors.append(phase_difference(phase, recs[key].phase_pct)[WARMUP_SAMPLES:])
        e = np.concatenate(errors)
        return float(np.sqrt(np.mean(e * e)))

    out = {}
    for name, (anchored, spread, strike) in SETTINGS.items():
        tracker = dataclasses.replace(
            cfg.tracker, anchored_phase_gain=anchored, spread_scale_pct=spread,
            heel_strike_gain=strike,
        )  # fmt: skip
        out[name] = {
            "phase_rmse_pct": phase_rmse(tracker, False),
            "phase_rmse_pct_heel_missing": phase_rmse(tracker, True),
        }
        print(f"population {population}  {name:40s} {out[name]['phase_rmse_pct']:6.2f} %"
              f"  heel missing {out[name]['phase_rmse_pct_heel_missing']:6.2f} %", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--population", type=int, nargs="+", default=[7, 11],
                        help="population seeds (default 7 11)")
    parser.add_argument("--out", type=Path, default=Path("out/bench/phase_tracker.json"))
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    result = {
        "protocol": "3 train / 3 test subjects x 5 speeds, 100 Hz, phase RMSE after 5 s",
        "settings": {k: dict(zip(("anchored_phase_gain", "spread_scale_pct",
                                  "heel_strike_gain"), v, strict=True))
                     for k, v in SETTINGS.items()},
        "populations": {str(p): measure(p) for p in args.population},
    }
    result["elapsed_s"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"written to {args.out} ({result['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
