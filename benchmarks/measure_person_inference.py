"""How well recordings are grouped into persons when nobody names them (pip_model.persons).

22 walkers (``draw_subjects(22, 11)``, a population no other benchmark uses) walk 9 constant
speeds, 0.5-1.3 m/s, 30 s each at 100 Hz, every recording with its own sensor seed. One
``fit`` on all of them, with the metadata removed, records the features that
:func:`pip_model.persons.infer_persons` sees (each recording's mean observed basis weights and
mean cycle duration). Then, for recording protocols (which speeds each person walked) and
population sizes (4, 6, 10, 22 persons; 20 random draws below 22), the grouping is scored:

- ``gave_up``: draws in which no groups formed (every file then counts as a person, which
  leaks when persons walked several files);
- ``split_per_person``: fraction of persons whose recordings landed in more than one group
  (the error that leaks), over the draws that formed groups;
- ``groups``: mean number of groups formed (the persons' number is the ideal; fewer is
  harmless);
- ``nearest_is_own``: fraction of recordings whose nearest neighbour is the same person's,
  for all 22 persons (what any distance-based grouping works with).

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_person_inference.py \\
        --out out/bench/person_inference.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import pip_model.primitive as primitive  # noqa: E402
from pip_model.config import PIPConfig  # noqa: E402
from pip_model.persons import infer_persons, speed_adjusted_features  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subjects  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPEEDS_MPS = tuple(round(0.5 + 0.1 * k, 1) for k in range(9))
PROTOCOLS = {
    "2 speeds (0.6, 1.0)": (0.6, 1.0),
    "3 wide (0.5, 0.9, 1.3)": (0.5, 0.9, 1.3),
    "3 mid (0.8, 1.0, 1.2)": (0.8, 1.0, 1.2),
    "3 close (1.0, 1.1, 1.2)": (1.0, 1.1, 1.2),
    "5 speeds (0.5-1.3)": (0.5, 0.7, 0.9, 1.1, 1.3),
    "9 speeds (0.5-1.3)": SPEEDS_MPS,
}
POPULATION_SIZES = (4, 6, 10, 22)


def recording_features(seed: int, duration_s: float) -> dict[str, np.ndarray]:
    """Simulate the population and return what ``infer_persons`` sees during ``fit``."""
    cfg = PIPConfig.from_toml(ROOT / "configs" / "pip.toml")
    recs, person, speed = [], [], []
    for s in draw_subjects(22, seed):
        for i, v in enumerate(SPEEDS_MPS):
            r = simulate_walk(s, SpeedProfile.constant(v), duration_s, 100.0,
                              seed=seed * 1000 + 100 * s.subject_id + i)
            recs.append(dataclasses.replace(r, metadata={}))
            person.append(s.subject_id)
            speed.append(v)
    seen: dict[str, np.ndarray] = {}

    def spy(features, durations):
        seen["features"], seen["durations_s"] = features.copy(), durations.copy()
        return infer_persons(features, durations)

    original = primitive.infer_persons
    primitive.infer_persons = spy  # the features exactly as fit computes them
    try:
        primitive.PeriodicInteractionPrimitive(cfg).fit(recs)
    finally:
        primitive.infer_persons = original
    return {**seen, "person": np.array(person), "speed_mps": np.array(speed)}


def score(data: dict[str, np.ndarray], draws: int = 20) -> dict:
    """Grouping quality per protocol and population size."""
    features, durations = data["features"], data["durations_s"]
    person, speed = data["person"], data["speed_mps"]
    everyone = np.unique(person)
    out = {}
    for name, speeds in PROTOCOLS.items():
        at_speeds = np.isin(np.round(speed, 1), speeds)
        z = speed_adjusted_features(features[at_speeds], durations[at_speeds])
        dist = np.linalg.norm(z[:, None] - z[None], axis=-1)
        np.fill_diagonal(dist, np.inf)
        own = person[at_speeds]
        rows = {"nearest_is_own": float(np.mean(own[dist.argmin(axis=1)] == own))}
        for n in POPULATION_SIZES:
            rng = np.random.default_rng(0)
            trials = draws if n < everyone.size else 1
            gave_up, split, groups = 0, [], []
            for _ in range(trials):
                ids = rng.choice(everyone, n, replace=False)
                sel = np.isin(person, ids) & at_speeds
                labels = infer_persons(features[sel], durations[sel])
                if len(set(labels)) == sel.sum():
                    gave_up += 1
                    continue
                groups.append(len(set(labels)))
                split.append(np.mean([len(set(labels[person[sel] == q])) > 1 for q in ids]))
            rows[f"{n} persons"] = {
                "draws": trials,
                "gave_up": gave_up,
                "split_per_person": float(np.mean(split)) if split else None,
                "groups": float(np.mean(groups)) if groups else None,
            }
        out[name] = rows
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench" /
                        "person_inference.json")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--duration-s", type=float, default=30.0)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    data = recording_features(args.seed, args.duration_s)
    doc = {
        "question": "grouping of recordings into persons when nobody names them",
        "protocol": {"persons": 22, "population_seed": args.seed, "speeds_mps": SPEEDS_MPS,
                     "duration_s": args.duration_s, "sample_rate_hz": 100.0,
                     "draws_per_size": 20},
        "results": score(data),
        "seconds": time.perf_counter() - t0,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    for name, rows in doc["results"].items():
        print(name, json.dumps(rows))
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
