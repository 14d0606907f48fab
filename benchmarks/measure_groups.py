"""Accuracy and cost of strongly coupled groups (``[groups.NAME]``, :mod:`cosim.groups`).

Two masses on ground springs (1 kg / 100 N/m and 0.5 kg / 50 N/m) coupled by a spring, each
mass one model-exchange FMU (``tests/cosim/c_fmus/cosimtest_mass.c``, built here with gcc),
0.1 m initial displacement of the first, 1 s. The exact motion is ``expm(A t) x0``. For a soft
(2000 N/m) and a stiff (1e5 N/m) coupling spring and communication steps of 1, 2, 5 and 10 ms
it runs:

- ``loose``: each mass its own CVode, the positions exchanged at communication points
  (Gauss-Seidel; held over each step);
- ``loose_linear``: the same with ``input_interpolation = "linear"`` on both;
- ``group``: both in one group, one CVode over the four states.

All at relative tolerance 1e-10. Reported: the largest position error over all rows (m), the
wall time of the run (s) and the right-hand-side evaluations of the first mass's integrator
(the group's, for the group).

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_groups.py --out out/groups.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "cosim"))

from c_fmu_build import build_c_fmu  # noqa: E402

from cosim.master import run_system  # noqa: E402
from cosim.system import parse_system  # noqa: E402

K1, K2, M1, M2, X0 = 100.0, 50.0, 1.0, 0.5, 0.1
COUPLINGS = (2000.0, 1e5)
STEPS_S = (0.001, 0.002, 0.005, 0.01)
MODES = ("loose", "loose_linear", "group")


def _system(fmu: Path, mode: str, coupling: float, step_s: float):
    comps = {"a": {"fmu": str(fmu), "start": {"m_kg": M1, "k_ground_N_per_m": K1,
                                               "k_coupling_N_per_m": coupling, "x0_m": X0}},
             "b": {"fmu": str(fmu), "start": {"m_kg": M2, "k_ground_N_per_m": K2,
                                               "k_coupling_N_per_m": coupling}}}
    doc = {"simulation": {"step_size_s": step_s, "stop_time_s": 1.0},
           "components": comps,
           "connections": [{"from": "a.x_m", "to": "b.x_other_m"},
                           {"from": "b.x_m", "to": "a.x_other_m"}],
           "record": {"signals": ["a.x_m", "b.x_m"]}}
    if mode == "group":
        doc["groups"] = {"chain": {"components": ["a", "b"], "relative_tolerance": 1e-10}}
    else:
        for c in comps.values():
            c["relative_tolerance"] = 1e-10
            if mode == "loose_linear":
                c["input_interpolation"] = "linear"
    return parse_system(doc)


def _exact(t: np.ndarray, coupling: float) -> np.ndarray:
    a = np.array([[0, 1, 0, 0], [-(K1 + coupling) / M1, 0, coupling / M1, 0],
                  [0, 0, 0, 1], [coupling / M2, 0, -(K2 + coupling) / M2, 0]])
    return np.array([scipy.linalg.expm(a * ti) @ [X0, 0, 0, 0] for ti in t])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/groups.json"),
                    help="JSON file to write (default: %(default)s)")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_c_fmu("cosimtest_mass", Path(tmp))
        for coupling in COUPLINGS:
            for step_s in STEPS_S:
                for mode in MODES:
                    t0 = time.perf_counter()
                    r = run_system(_system(fmu, mode, coupling, step_s), None, progress=False)
                    wall_s = time.perf_counter() - t0
                    exact = _exact(r.time_s, coupling)
                    err = max(float(np.max(np.abs(r["a.x_m"] - exact[:, 0]))),
                              float(np.max(np.abs(r["b.x_m"] - exact[:, 2]))))
                    me = r.metrics["components"]["a"]["model_exchange"]
                    rows.append({"coupling_N_per_m": coupling, "step_s": step_s, "mode": mode,
                                 "max_abs_error_m": err, "wall_time_s": wall_s,
                                 "rhs_evaluations": me["rhs_evaluations"]})
                    print(f"coupling {coupling:8g} N/m  step {step_s * 1e3:4g} ms  {mode:13s}"
                          f" error {err:9.3g} m  wall {wall_s:6.3f} s  "
                          f"RHS {me['rhs_evaluations']}")
    out = {"benchmark": "groups", "host": platform.node(), "python": platform.python_version(),
           "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
