"""Accuracy and cost of interpolated inputs (``input_interpolation = "linear"``,
:mod:`cosim.input_lines`).

Two C test FMUs of ``tests/cosim/c_fmus`` (built here with gcc):

- **Co-simulation:** ``cosimtest_integrator`` declares ``canInterpolateInputs`` and integrates
  the line it is given exactly. Component ``a`` outputs ``1 + 2 t + 3 t**2``, component ``b``
  integrates it; the exact integral at 1 s is 3. Gauss-Seidel with ``a`` stepped first (the
  input is ``a``'s output of the step's end), Gauss-Seidel with ``b`` first (a feedback
  connection: the output of the step's start) and Jacobi.
- **Model exchange:** the bouncing ball ``cosimtest_ball`` (CVode, relative tolerance 1e-10)
  accelerated by ``a``'s ``1 + 2 t``: exact height ``10 + (1 - g) t**2 / 2 + t**3 / 3``.

For each case and communication step (20, 10, 5 ms) it reports the error held and
interpolated, the observed order (log2 of the error ratio per halving) and, for the
co-simulation pair at 1 ms over 20 s, the master's wall time per base step held and
interpolated (3 alternated runs each; the difference is the cost of the line bookkeeping and
the ``fmi2SetRealInputDerivatives`` call).

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_input_interpolation.py \\
        --out out/input_interpolation.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "cosim"))

from c_fmu_build import build_c_fmu  # noqa: E402

from cosim.master import run_system  # noqa: E402
from cosim.system import parse_system  # noqa: E402

STEPS_S = (0.02, 0.01, 0.005)
G_MPS2 = 9.81
CS_CASES = (("gauss-seidel", False), ("gauss-seidel", True), ("jacobi", False))


def _cs_system(fmu: Path, algorithm: str, b_first: bool, interpolation: str, step_s: float,
               stop_s: float = 1.0, curvature: float = 3.0):
    a = {"fmu": str(fmu), "start": {"offset": 1.0, "slope_per_s": 2.0,
                                    "curvature_per_s2": curvature}}
    b = {"fmu": str(fmu), "input_interpolation": interpolation}
    connections = [{"from": "a.source", "to": "b.u"}]
    if b_first:  # b.y -> a.u closes a cycle the order breaks before a
        connections.append({"from": "b.y", "to": "a.u"})
    return parse_system({
        "simulation": {"step_size_s": step_s, "stop_time_s": stop_s, "algorithm": algorithm},
        "components": {"b": b, "a": a} if b_first else {"a": a, "b": b},
        "connections": connections, "record": {"signals": ["b.y"]}})


def _ball_system(integrator: Path, ball: Path, algorithm: str, interpolation: str,
                 step_s: float):
    return parse_system({
        "simulation": {"step_size_s": step_s, "stop_time_s": 1.0, "algorithm": algorithm},
        "components": {
            "a": {"fmu": str(integrator), "start": {"offset": 1.0, "slope_per_s": 2.0}},
            "b": {"fmu": str(ball), "relative_tolerance": 1e-10,
                  "input_interpolation": interpolation,
                  "start": {"h0_m": 10.0, "g_mps2": G_MPS2}}},
        "connections": [{"from": "a.source", "to": "b.accel_in_mps2"}],
        "record": {"signals": ["b.h_m"]}})


def _orders(errors: list[float]) -> list[float]:
    return [float(np.log2(errors[i] / errors[i + 1])) for i in range(len(errors) - 1)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/input_interpolation.json"),
                    help="JSON file to write (default: %(default)s)")
    ap.add_argument("--cost-stop-s", type=float, default=20.0,
                    help="simulated seconds of each cost run at 1 ms (default: %(default)s)")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        integrator = build_c_fmu("cosimtest_integrator", Path(tmp))
        ball = build_c_fmu("cosimtest_ball", Path(tmp))
        rows = []
        for algorithm, b_first in CS_CASES:
            for interpolation in ("hold", "linear"):
                errors = []
                for step_s in STEPS_S:
                    r = run_system(_cs_system(integrator, algorithm, b_first, interpolation,
                                              step_s), None, progress=False)
                    errors.append(abs(float(r["b.y"][-1]) - 3.0))
                rows.append({"fmus": "co-simulation integrator", "algorithm": algorithm,
                             "input": "feedback (b stepped first)" if b_first else
                             ("forward (a stepped first)" if algorithm == "gauss-seidel"
                              else "previous communication point"),
                             "interpolation": interpolation, "steps_s": list(STEPS_S),
                             "abs_error": errors, "observed_order": _orders(errors)})
        for algorithm in ("gauss-seidel", "jacobi"):
            for interpolation in ("hold", "linear"):
                errors = []
                for step_s in STEPS_S:
                    r = run_system(_ball_system(integrator, ball, algorithm, interpolation,
                                                step_s), None, progress=False)
                    t = r.time_s
                    exact = 10 + (1 - G_MPS2) * t**2 / 2 + t**3 / 3
                    errors.append(float(np.max(np.abs(r["b.h_m"] - exact))))
                rows.append({"fmus": "model-exchange ball (CVode 1e-10)", "algorithm": algorithm,
                             "input": "forward" if algorithm == "gauss-seidel"
                             else "previous communication point",
                             "interpolation": interpolation, "steps_s": list(STEPS_S),
                             "abs_error": errors, "observed_order": _orders(errors)})
        cost: dict[str, list[float]] = {"hold": [], "linear": []}
        for _ in range(3):
            for interpolation in ("hold", "linear"):
                r = run_system(_cs_system(integrator, "gauss-seidel", False, interpolation,
                                          0.001, stop_s=args.cost_stop_s), None, progress=False)
                m = r.metrics
                cost[interpolation].append(m["wall_time_s"] / m["n_steps"] * 1e6)

    for row in rows:
        errs = " ".join(f"{e:.3g}" for e in row["abs_error"])
        orders = " ".join(f"{o:.2f}" for o in row["observed_order"])
        print(f"{row['fmus']:34s} {row['algorithm']:12s} {row['input']:30s} "
              f"{row['interpolation']:6s} errors {errs}  order {orders}")
    for k, v in cost.items():
        print(f"wall time per base step, {k}: " + " / ".join(f"{x:.2f}" for x in v) + " us")
    out = {"benchmark": "input_interpolation", "host": platform.node(),
           "python": platform.python_version(), "rows": rows,
           "wall_time_per_step_us": cost, "cost_stop_s": args.cost_stop_s}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
