"""Benchmark: doStep cost of each FMU through fmpy (p50/p99), against the 1 ms step budget.

Usage::

    python benchmarks/bench_fmu_step.py --model model.npz [--out out/bench] [--steps 5000]

Builds the four FMUs into a temporary folder, drives each at a 1 ms communication step with
realistic inputs (GaitSource outputs feed the controllers, a sine command the actuator) and
times ``doStep`` alone and ``set inputs + doStep + get outputs`` with ``perf_counter_ns``.
Also times the bare estimator ``step`` in-process, the baseline the FMU overhead is measured
against. Writes ``fmu_step.json``; target: PipController doStep p99 <= 0.1 x the step.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

STEP_S = 0.001


def _pct(ns: list[int]) -> dict[str, float]:
    us = np.asarray(ns, dtype=float) / 1e3
    return {
        "p50_us": float(np.percentile(us, 50)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
    }


def _instance(path: Path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(path)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="bench",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vars_ = {v.name: v for v in md.modelVariables}
    return fmu, vars_


def gait_inputs(path: Path, n: int) -> dict[str, np.ndarray]:
    """Run GaitSource for n steps; its outputs by name, shape (n,) each."""
    fmu, vars_ = _instance(path)
    names = [k for k, v in vars_.items() if v.causality == "output" and v.type == "Real"]
    vrs = [vars_[k].valueReference for k in names]
    rows = np.empty((n, len(names)))
    for k in range(n):
        fmu.doStep(k * STEP_S, STEP_S)
        rows[k] = fmu.getReal(vrs)
    fmu.fmi2FreeInstance(fmu.component)
    return {name: rows[:, j] for j, name in enumerate(names)}


def bench_fmu(path: Path, inputs: dict[str, np.ndarray], n: int) -> dict:
    """Time doStep alone and set + doStep + get for one FMU."""
    fmu, vars_ = _instance(path)
    in_names = [k for k, v in vars_.items() if v.causality == "input"]
    in_vr = [vars_[k].valueReference for k in in_names]
    out_vr = [
        v.valueReference for v in vars_.values() if v.causality == "output" and v.type == "Real"
    ]
    data = np.column_stack([inputs[k][:n] for k in in_names]) if in_names else None
    step_ns, total_ns = [], []
    clock = time.perf_counter_ns
    for k in range(n):
        t0 = clock()
        if data is not None:
            fmu.setReal(in_vr, data[k].tolist())
        t1 = clock()
        fmu.doStep(k * STEP_S, STEP_S)
        t2 = clock()
        fmu.getReal(out_vr)
        t3 = clock()
        step_ns.append(t2 - t1)
        total_ns.append(t3 - t0)
    fmu.fmi2FreeInstance(fmu.component)
    warm = n // 10
    return {
        "doStep": _pct(step_ns[warm:]),
        "set_doStep_get": _pct(total_ns[warm:]),
        "n_inputs": len(in_vr),
        "n_outputs": len(out_vr),
    }


def bench_estimator(model: Path, inputs: dict[str, np.ndarray], n: int) -> dict:
    """The in-process estimator step (no FMI), for comparison."""
    from pip_model.primitive import PeriodicInteractionPrimitive

    pip = PeriodicInteractionPrimitive.load(model)
    est = pip.start_estimator(sample_period_s=STEP_S, lookahead_s=0.02)
    x = np.column_stack([inputs[k][:n] for k in pip.observed_names])
    ns = []
    for k in range(n):
        t0 = time.perf_counter_ns()
        est.step(x[k])
        ns.append(time.perf_counter_ns() - t0)
    return _pct(ns[n // 10 :])


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True, type=Path)
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--steps", type=int, default=30000,
                        help="doSteps per FMU (30000: p99 from 270 tail samples)")
    args = parser.parse_args(argv)
    from fmu_src.build_all import build_all_fmus

    n = args.steps
    with tempfile.TemporaryDirectory(prefix="bench_fmus_") as tmp:
        fmus = build_all_fmus(args.model, tmp)
        gait = gait_inputs(fmus["GaitSource"], n)
        t = np.arange(n) * STEP_S
        gait["ankle_angle_cmd_deg"] = 10.0 * np.sin(2 * np.pi * t)
        results = {name: bench_fmu(path, gait, n) for name, path in fmus.items()}
    results["estimator_in_process"] = bench_estimator(args.model, gait, n)
    p99 = results["PipController"]["doStep"]["p99_us"]
    report = {
        "step_s": STEP_S,
        "steps": n,
        "results": results,
        "target": {
            "PipController_doStep_p99_fraction_of_step_max": 0.1,
            "measured_fraction": p99 * 1e-6 / STEP_S,
            "met": p99 * 1e-6 / STEP_S <= 0.1,
        },
    }
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "fmu_step.json"
    path.write_text(json.dumps(report, indent=2))
    for name, r in results.items():
        d = r.get("doStep", r)
        print(f"{name:22s} doStep p50 {d['p50_us']:8.1f} us  p99 {d['p99_us']:8.1f} us")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
