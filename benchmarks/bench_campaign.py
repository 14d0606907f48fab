"""Benchmark campaigns: scenarios per minute on 1 and 2 local dask workers.

    python benchmarks/bench_campaign.py [--scenarios 20] [--stop-time 10] [--prosthesis]
                                        [--out out/bench/campaign.json]

The same 20-scenario campaign (a parameter axis x bias severities) runs once on a
``LocalCluster`` of 1 worker process and once on 2 (one thread each, fresh output directories,
so nothing is skipped). The rate is scenarios / time from submitting to the last result
(cluster start reported separately). Target: ratio rate(2) / rate(1) >= 1.6 on 2 cores.

Default system: the cosim test FMUs (source -> delay -> counter at 1 ms; built into a
temporary directory). ``--prosthesis`` uses ``systems/prosthesis.toml`` when its FMUs exist in
out/fmus (subjects x bias severities on the shank angle).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "tests" / "cosim" / "fmus"

TEST_SYSTEM = """
[simulation]
step_size_s = 0.001
stop_time_s = 10.0
[components.src]
fmu = "{fmus}/CosimtestStepSource.fmu"
start = {{ amplitude = 2.0, step_time_s = 0.5, ramp_per_s = 1.0 }}
[components.dly]
fmu = "{fmus}/CosimtestDelay.fmu"
start = {{ delay_steps = 2 }}
[components.cnt]
fmu = "{fmus}/CosimtestCounter.fmu"
[[connections]]
from = "src.y"
to = "dly.u"
[[connections]]
from = "dly.y"
to = "cnt.u"
[record]
signals = ["src.y", "dly.y", "cnt.acc"]
[metrics.tracking]
kind = "tracking"
actual = "dly.y"
reference = "src.y"
"""


def _test_campaign(work: Path, n: int, stop_time_s: float) -> Path:
    from fmu_src.build import build_fmu

    fmus = work / "fmus"
    for script in ("cosimtest_step_source.py", "cosimtest_delay.py", "cosimtest_counter.py"):
        build_fmu(FMU_DIR / script, fmus)
    (work / "system.toml").write_text(TEST_SYSTEM.format(fmus=fmus.as_posix()))
    n_amp = max(1, n // 5)  # amplitudes x (nominal + 4 severities) = n
    amps = ", ".join(str(1.0 + i) for i in range(n_amp))
    spec = work / "campaign.toml"
    spec.write_text(f"""
system = "system.toml"
stop_time_s = {stop_time_s}
[grid]
severities = [0.5, 1.0, 2.0, 4.0]
faults = [ {{ signal = "src.y", kind = "bias", offset = 0.5, start_s = 1.0 }} ]
[grid.parameters]
"src.amplitude" = [{amps}]
""")
    return spec


def _prosthesis_campaign(work: Path, n: int, stop_time_s: float) -> Path:
    spec = work / "campaign.toml"
    subjects = ", ".join(str(1001 + i) for i in range(max(1, n // 5)))
    spec.write_text(f"""
system = "{(ROOT / "systems" / "prosthesis.toml").as_posix()}"
stop_time_s = {stop_time_s}
[grid]
subjects = [{subjects}]
severities = [0.5, 1.0, 2.0, 4.0]
faults = [ {{ signal = "gait.shank_angle_deg", kind = "bias", offset = 2.0, start_s = 5.0 }} ]
""")
    return spec


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", type=int, default=20)
    p.add_argument("--stop-time", type=float, default=10.0)
    p.add_argument("--prosthesis", action="store_true")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "campaign.json")
    args = p.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    from cosim.campaign import expand, load_campaign, run_campaign

    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        work = Path(tmp)
        use_prosthesis = args.prosthesis and (ROOT / "out" / "fmus" / "GaitSource.fmu").is_file()
        make = _prosthesis_campaign if use_prosthesis else _test_campaign
        spec_path = make(work, args.scenarios, args.stop_time)
        spec = load_campaign(spec_path)
        n = len(expand(spec))
        runs = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            res = run_campaign(spec, work / f"out_{workers}", workers=workers, progress=False)
            total = time.perf_counter() - t0
            if res.n_error:
                errs = [r["error"] for r in res.records if r["status"] != "ok"]
                raise SystemExit(f"{res.n_error} scenarios failed: {errs[:3]}")
            sim = sum(r["metrics"]["wall_time_s"] for r in res.records)
            runs[str(workers)] = {
                "workers": workers,
                "n_scenarios": res.n_executed,
                "run_time_s": res.wall_time_s,
                "cluster_start_s": res.cluster_start_s,
                "total_time_s": total,
                "scenarios_per_minute": res.n_executed / res.wall_time_s * 60,
                "mean_scenario_elapsed_s": sum(r["elapsed_s"] for r in res.records) / n,
                "mean_cosim_loop_s": sim / n,
            }
            print(
                f"{workers} worker(s): {n} scenarios in {res.wall_time_s:.2f} s "
                f"({runs[str(workers)]['scenarios_per_minute']:.1f}/min; cluster start "
                f"{res.cluster_start_s:.2f} s)"
            )
    ratio = runs["2"]["scenarios_per_minute"] / runs["1"]["scenarios_per_minute"]
    result = {
        "benchmark": "campaign",
        "system": "prosthesis" if use_prosthesis else "cosim test FMUs",
        "stop_time_s": args.stop_time,
        "n_scenarios": n,
        "runs": runs,
        "speedup_2_over_1": ratio,
        "target_speedup": 1.6,
        "meets_target": ratio >= 1.6,
        "cpu_count": os.cpu_count(),
        "load_avg": os.getloadavg(),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"speed-up 2 vs 1 worker: {ratio:.2f} (target >= 1.6); wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
