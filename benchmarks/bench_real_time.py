"""Benchmark a system paced to the wall clock: how many 1 ms steps miss their deadline.

    python benchmarks/bench_real_time.py [--system systems/prosthesis_real_time.toml]
                                         [--stop-time 20] [--repeats 2] [--factor 1]
                                         [--no-gc-freeze] [--out out/bench/real_time.json]

Each repeat is one ``run_system(..., real_time_factor=FACTOR)`` (``pipcosim run --real-time``)
in this process: step ``k`` starts at ``k * h / FACTOR`` of wall time and is due one step later
(:mod:`cosim.pacing`). Per run: the steps finished after their deadline, the lateness p50 /
p99 / max, the late runs (a stall and the catching up after it) and the worst of them with
their simulated start times, and each component's doStep p50 / p99 / max.

``--no-gc-freeze`` replaces the master's ``gc.freeze()`` before the loop by a no-op (the
ablation of that choice). A step that stalls by more than the slack of the following steps
makes a run of late steps; where they start tells the cause. The gait source computes its walk
in 1 s chunks, due at whole seconds: the steps within ``-5 .. +100 ms`` of a whole second (the
``chunk_window``) are scored apart from the others, which see only the host's own jitter.
Writes the JSON and a plot of every run's lateness over time beside it (``.png``).
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.master import run_system  # noqa: E402
from cosim.pacing import describe  # noqa: E402

CHUNK_WINDOW_S = (-0.005, 0.1)
"""Steps this close to a whole second of simulated time: the gait source's chunk boundaries."""


def _late_share(lateness_s: np.ndarray) -> dict:
    late = lateness_s > 0
    return {"n_steps": int(lateness_s.size), "late_share": float(late.mean()),
            "max_lateness_ms": float(lateness_s.max() * 1e3)}


def _one_run(system: Path, stop_time_s: float, factor: float) -> tuple[dict, np.ndarray]:
    t0 = time.perf_counter()
    res = run_system(system, stop_time_s=stop_time_s, progress=False, real_time_factor=factor)
    m = res.metrics
    lat = res.step_lateness_s
    step_s = m["step_size_s"]
    t = np.arange(lat.size) * step_s
    frac = t - np.round(t)  # signed distance to the nearest whole second
    near = (frac >= CHUNK_WINDOW_S[0] - 1e-9) & (frac < CHUNK_WINDOW_S[1] - 1e-9)
    return {
        "wall_s": time.perf_counter() - t0,
        "step_size_s": step_s,
        "real_time": m["real_time"],
        "chunk_window": _late_share(lat[near]),
        "elsewhere": _late_share(lat[~near]),
        "achieved_factor": m["real_time_factor"],
        "master_overhead": m["master_overhead"],
        "components": {name: c["do_step"] for name, c in m["components"].items()},
    }, lat


def _plot(lateness: list[np.ndarray], step_s: float, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.5))
    for r, lat in enumerate(lateness):
        ax.plot(np.arange(lat.size) * step_s, lat * 1e3, lw=0.6, label=f"run {r + 1}")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("step finish - deadline (ms)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--system", type=Path,
                    default=ROOT / "systems" / "prosthesis_real_time.toml")
    ap.add_argument("--stop-time", type=float, default=20.0, help="simulated s per run")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--factor", type=float, default=1.0, help="real-time factor to pace at")
    ap.add_argument("--no-gc-freeze", action="store_true",
                    help="ablation: leave the garbage collector's generations as they are")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "real_time.json")
    args = ap.parse_args(argv)
    if not args.system.is_file():
        ap.error(f"--system: no such file {args.system} (build the FMUs first: "
                 "pipcosim build-fmus --model MODEL --out out/fmus)")
    if args.no_gc_freeze:
        gc.freeze = lambda: None  # the master calls gc.freeze() before its loop

    runs, lateness = [], []
    for r in range(args.repeats):
        run, lat = _one_run(args.system, args.stop_time, args.factor)
        cw, el = run["chunk_window"], run["elsewhere"]
        print(f"run {r + 1}/{args.repeats}: {describe(run['real_time'])}; near whole seconds "
              f"{100 * cw['late_share']:.1f} % late (max {cw['max_lateness_ms']:.1f} ms), "
              f"elsewhere {100 * el['late_share']:.1f} % (max {el['max_lateness_ms']:.1f} ms)",
              flush=True)
        runs.append(run)
        lateness.append(lat)
    out = {
        "system": str(args.system),
        "stop_time_s": args.stop_time,
        "target_factor": args.factor,
        "gc_freeze": not args.no_gc_freeze,
        "runs": runs,
        "platform": {"python": platform.python_version(), "machine": platform.machine()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    png = args.out.with_suffix(".png")
    title = (f"{args.system.name} paced at {args.factor:g}x real time"
             f"{'' if out['gc_freeze'] else ', no gc.freeze'}")
    _plot(lateness, runs[0]["step_size_s"], title, png)
    print(f"wrote {args.out} and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
