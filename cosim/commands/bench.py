"""``pipcosim bench``: run the project's benchmarks (timings written as JSON, not asserted)."""

from __future__ import annotations

import argparse
import runpy
from pathlib import Path

NAME = "bench"
HELP = "run the benchmarks (inference, FMU step, co-simulation, campaign, real time) -> JSON"
DESCRIPTION = """\
Runs the benchmark scripts of benchmarks/ and writes their JSON into --out:

  inference   PIP step vs dense textbook update vs ProMP + DTW; lookup vs DTW phase;
              training time on 1,000 cycles                     -> inference.json
  fmu         doStep of each FMU through fmpy (needs --model)    -> fmu_step.json
  cosim       real-time factor and master overhead of the 3-FMU
              system (needs FMUs built into out/fmus, or --system) -> cosim.json
  campaign    scenarios per minute on 1 and 2 dask workers       -> campaign.json
  realtime    the real-time system paced to the wall clock: steps
              that miss their 1 ms deadline (needs FMUs in out/fmus,
              or --system)                                       -> real_time.json, .png

Benchmarks live in the source checkout (benchmarks/), not in the installed package.
example:
  pipcosim bench --out out/bench --only inference
  pipcosim bench --out out/bench --model out/demo/model.npz --only inference fmu
"""

BENCHES = ("inference", "fmu", "cosim", "campaign", "realtime")


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``bench``."""
    parser.add_argument("--out", type=Path, default=Path("out/bench"), help="output folder")
    parser.add_argument("--only", nargs="+", choices=BENCHES, default=["inference"])
    parser.add_argument("--model", type=Path, default=None, help="model file for 'fmu'")
    parser.add_argument("--system", type=Path, default=None,
                        help="system file for 'cosim' and 'realtime'")


def _script(name: str) -> Path:
    root = Path(__file__).resolve().parents[2]
    path = root / "benchmarks" / f"bench_{name}.py"
    if not path.is_file():
        raise FileNotFoundError(
            f"benchmark script {path} not found: run `pipcosim bench` from a source checkout"
        )
    return path


def _run_script(path: Path, argv: list[str]) -> None:
    module = runpy.run_path(str(path), run_name="pipcosim_bench")
    code = module["main"](argv)
    if code:
        raise RuntimeError(f"{path.name} exited with {code}")


def run(args: argparse.Namespace) -> int:
    """Run the chosen benchmarks."""
    from cosim.outpaths import check_output_dir

    check_output_dir(args.out)
    if "fmu" in args.only and args.model is None:
        raise ValueError("bench fmu: --model MODEL.npz is required")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only:
        print(f"== {name}")
        if name == "inference":
            _run_script(_script("inference"), ["--out", str(args.out / "inference.json")])
        elif name == "fmu":
            _run_script(_script("fmu_step"), ["--model", str(args.model), "--out", str(args.out)])
        elif name == "cosim":
            argv = ["--out", str(args.out / "cosim.json")]
            if args.system is not None:
                argv += ["--system", str(args.system)]
            _run_script(_script("cosim"), argv)
        elif name == "realtime":
            argv = ["--out", str(args.out / "real_time.json")]
            if args.system is not None:
                argv += ["--system", str(args.system)]
            _run_script(_script("real_time"), argv)
        else:
            _run_script(_script("campaign"), ["--out", str(args.out / "campaign.json")])
    return 0
