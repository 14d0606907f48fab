"""Benchmark the co-simulation master: real-time factor and master overhead.

    python benchmarks/bench_cosim.py [--system systems/prosthesis.toml] [--stop-time 20]
                                     [--repeats 3] [--out out/bench_cosim.json]

Targets (issue 5): real-time factor >= 5 for the 3-FMU prosthesis system at a 1 ms step;
master overhead = loop wall time / summed FMU call time (get + set + doStep) <= 1.25.

Baseline in the same run: a naive master over the same FMUs that uses fmpy's per-variable
``getReal([vr])`` / ``setReal([vr], [v])`` / ``doStep`` wrappers (one call per connection, no
preallocation), the straightforward way to write a master on ``FMU2Slave``.

When the system file does not exist yet (the FMU engineer ships ``systems/prosthesis.toml``),
the benchmark builds the cosim test FMUs and runs a 3-FMU source -> delay -> sink chain.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.master import check_system, read_fmu_info, run_system  # noqa: E402
from cosim.system import SystemConfig, load_system  # noqa: E402

FALLBACK = """
[simulation]
step_size_s = 0.001
stop_time_s = 20.0
[components.gait]
fmu = "CosimtestStepSource.fmu"
start = { ramp_per_s = 0.1 }
[components.controller]
fmu = "CosimtestDelay.fmu"
start = { delay_steps = 2 }
[components.plant]
fmu = "CosimtestDelay.fmu"
[[connections]]
from = "gait.y"
to = "controller.u"
[[connections]]
from = "gait.y_int"
to = "controller.u_int"
[[connections]]
from = "controller.y"
to = "plant.u"
"""


def _fallback_system(tmp: Path) -> Path:
    fmus = ROOT / "tests" / "cosim" / "fmus"
    for script in ("cosimtest_step_source.py", "cosimtest_delay.py"):
        subprocess.run(
            [sys.executable, "-m", "pythonfmu", "build", "-f", str(fmus / script), "-d", str(tmp)],
            check=True,
            capture_output=True,
        )
    path = tmp / "bench_system.toml"
    path.write_text(FALLBACK, encoding="utf-8")
    return path


def naive_master(system: SystemConfig) -> float:
    """Gauss-Seidel with fmpy's per-variable wrappers; returns the loop wall time in s."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    infos = {c.name: read_fmu_info(c.fmu_path) for c in system.components}
    plan = check_system(system, infos)
    tmp = Path(tempfile.mkdtemp(prefix="bench_naive_"))
    fmus = {}
    try:
        for name in plan.order:
            info = infos[name]
            d = extract(str(info.path), unzipdir=str(tmp / name))
            fmu = FMU2Slave(
                guid=info.guid,
                unzipDirectory=d,
                modelIdentifier=info.model_identifier,
                instanceName=name,
            )
            fmu.instantiate()
            fmus[name] = fmu
            fmu.setupExperiment(startTime=0.0)
            for var, value in plan.start_values[name].items():
                v = info.variables[var]
                getattr(fmu, f"set{v.type}")([v.value_reference], [value])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        conns = {n: [] for n in plan.order}
        for c in system.connections:
            src = infos[c.source_component].variables[c.source_variable]
            dst = infos[c.target_component].variables[c.target_variable]
            conns[c.target_component].append(
                (
                    fmus[c.source_component],
                    src,
                    getattr(fmus[c.source_component], f"get{src.type}"),
                    getattr(fmus[c.target_component], f"set{dst.type}"),
                    dst,
                )
            )
        rec = [
            (fmus[s.split(".", 1)[0]], infos[s.split(".", 1)[0]].variables[s.split(".", 1)[1]])
            for s in plan.signals
        ]
        dt = system.simulation.step_size_s
        n = system.simulation.n_steps
        t0 = time.perf_counter()
        for k in range(n):
            t = k * dt
            for name in plan.order:
                for _src_fmu, src, get, set_, dst in conns[name]:
                    set_([dst.value_reference], get([src.value_reference]))
                fmus[name].doStep(t, dt)
            for fmu, v in rec:
                getattr(fmu, f"get{v.type}")([v.value_reference])
        return time.perf_counter() - t0
    finally:
        for fmu in fmus.values():
            try:
                fmu.terminate()
                fmu.freeInstance()
            except Exception:  # noqa: BLE001 - best effort cleanup in a benchmark
                pass
        shutil.rmtree(tmp, ignore_errors=True)


def _controller_p99(runs: list[dict]) -> dict | None:
    """p99 of the ``controller`` component's doStep in each run, and as a fraction of the step."""
    if not all("controller" in m["components"] for m in runs):
        return None
    p99 = [m["components"]["controller"]["do_step"]["p99_us"] for m in runs]
    step_us = runs[0]["step_size_s"] * 1e6
    return {
        "p99_us_per_run": p99,
        "median_p99_us": float(np.median(p99)),
        "median_fraction_of_step": float(np.median(p99)) / step_us,
        "target_fraction_max": 0.1,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--system", type=Path, default=ROOT / "systems" / "prosthesis.toml")
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench_cosim.json")
    args = parser.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="bench_cosim_"))
    try:
        path = args.system
        fallback = not path.is_file()
        if fallback:
            print(f"{path} not found: benchmarking the cosim test FMUs instead")
            path = _fallback_system(tmp)
        system = load_system(path).with_stop_time(args.stop_time)
        runs = []
        for _ in range(args.repeats):
            r = run_system(system, progress=False)
            runs.append(r.metrics)
        naive = [naive_master(system) for _ in range(args.repeats)]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    best = min(runs, key=lambda m: m["wall_time_s"])
    sim_s = best["stop_time_s"]
    result = {
        "system": str(path),
        "fallback_test_fmus": fallback,
        "step_size_s": best["step_size_s"],
        "stop_time_s": sim_s,
        "n_components": len(best["components"]),
        "repeats": args.repeats,
        "real_time_factor": {
            "best": best["real_time_factor"],
            "median": float(np.median([m["real_time_factor"] for m in runs])),
            "target_min": 5.0,
        },
        "master_overhead": {
            "best_run": best["master_overhead"],
            "median": float(np.median([m["master_overhead"] for m in runs])),
            "target_max": 1.25,
        },
        "controller_do_step_p99": _controller_p99(runs),
        "wall_per_step_us": best["wall_time_s"] / best["n_steps"] * 1e6,
        "fmu_calls_per_step_us": best["fmu_call_time_s"] / best["n_steps"] * 1e6,
        "components": {n: c["do_step"] for n, c in best["components"].items()},
        "baseline_naive_fmpy_master": {
            "wall_time_s_best": min(naive),
            "real_time_factor_best": sim_s / min(naive),
            "speedup_of_master": min(naive) / best["wall_time_s"],
        },
        "platform": {"python": platform.python_version(), "machine": platform.machine()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(
        json.dumps(
            {
                k: result[k]
                for k in (
                    "real_time_factor",
                    "master_overhead",
                    "wall_per_step_us",
                    "fmu_calls_per_step_us",
                    "baseline_naive_fmpy_master",
                )
            },
            indent=2,
        )
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
