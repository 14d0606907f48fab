"""Choices the paper leaves open, decided by measurement (leave-one-subject-out).

For each variant (forgetting time constant, observation-noise scale, velocity channels' noise,
command cross-covariance shrinkage, alignment method, basis size, heel-strike re-anchoring),
the PIP is fitted on all training subjects but one and streamed over the held-out subject's
recordings; the mean over folds of ankle / knee angle MAE and phase
RMSE is written to JSON (default ``out/bench/filter_choices.json``). The population is drawn with
its own seed (7), so the subjects that the paper experiment and the demo test on are never used.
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

from pip_model.alignment import AlignmentConfig  # noqa: E402
from pip_model.config import PIPConfig  # noqa: E402
from pip_model.evaluation import score, stream_recording  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models.gait import SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import draw_subjects  # noqa: E402

VARIANTS: dict[str, dict] = {
    "default": {},
    "forgetting_off": {"est": {"forgetting_tau_s": 0.0}},
    "forgetting_0.3s": {"est": {"forgetting_tau_s": 0.3}},
    "forgetting_0.1s": {"est": {"forgetting_tau_s": 0.1}},
    "forgetting_0.2s": {"est": {"forgetting_tau_s": 0.2}},
    "forgetting_1s": {"est": {"forgetting_tau_s": 1.0}},
    "forgetting_3s": {"est": {"forgetting_tau_s": 3.0}},
    "forgetting_10s": {"est": {"forgetting_tau_s": 10.0}},
    "noise_x3": {"est": {"noise_scale": 3.0}},
    "noise_x10": {"est": {"noise_scale": 10.0}},
    "alignment_dtw": {"cfg": {"alignment": AlignmentConfig(method="dtw")}},
    "alignment_linear": {"cfg": {"alignment": AlignmentConfig(method="linear")}},
    "dtw_forgetting_0.3s": {
        "cfg": {"alignment": AlignmentConfig(method="dtw")},
        "est": {"forgetting_tau_s": 0.3},
    },
    "cadence_prior_off": {"cfg": {"cadence_prior": False, "cadence_covariance": "pooled"}},
    "cadence_covariance_pooled": {"cfg": {"cadence_covariance": "pooled"}},
    "cadence_covariance_residual": {"cfg": {"cadence_covariance": "residual"}},
    # The prior that knows the cadence from the start (before the unknown-cadence prior).
    "unknown_cadence_off": {"est": {"use_unknown_cadence": False}},
    # The delayed-input check off: what its false alarms on fault-free walks cost.
    "delayed_input_check_off": {"est": {"delayed_input_s": 0.0}},
    # The other latent channels' cross-covariance shrinkage: cross-validated, or none.
    "latent_cross_cv": {"cfg": {"latent_cross_shrinkage": "cv"}},
    "latent_cross_0": {"cfg": {"latent_cross_shrinkage": 0.0}},
    "control_cross_0": {"cfg": {"control_cross_shrinkage": 0.0}},
    "control_cross_0.6": {"cfg": {"control_cross_shrinkage": 0.6}},
    "control_cross_auto": {"cfg": {"control_cross_shrinkage": "auto"}},
    "control_cross_0.3": {"cfg": {"control_cross_shrinkage": 0.3}},
    "control_cross_cv1se": {"cfg": {"control_cross_shrinkage": "cv1se"}},
    # Persons not given: inferred from similar recordings (pip_model.persons), or, as before
    # that existed, every recording counted as a person.
    "control_cross_persons_inferred": {"persons": "inferred"},
    "control_cross_persons_per_file": {"persons": "per_file"},
    "velocity_noise_1": {"cfg_filter": {"channel_noise_scale": {}}},
    "velocity_noise_10": {
        "cfg_filter": {
            "channel_noise_scale": {"shank_velocity_dps": 10.0, "thigh_velocity_dps": 10.0}
        }
    },
    "basis_12": {"cfg": {"n_basis": 12}},
    "basis_20": {"cfg": {"n_basis": 20}},
    "no_heel_strike_anchor": {"cfg_tracker": {"heel_strike_gain": 0.0, "cadence_gain": 0.0}},
    "lookup_gain_while_anchored": {
        "cfg_tracker": {"anchored_phase_gain": None, "heel_strike_gain": 0.5}
    },
    "paper_raw_lookup": {
        "cfg_tracker": {
            "phase_gain": 1.0,
            "spread_scale_pct": 0.0,
            "heel_strike_gain": 0.0,
            "cadence_gain": 0.0,
        }
    },
}


def run(
    out: Path,
    n_subjects: int = 5,
    duration_s: float = 60.0,
    seed: int = 7,
    speeds=(0.5, 0.7, 0.9, 1.1, 1.3),
    variants: list[str] | None = None,
) -> dict:
    """Leave-one-subject-out over ``n_subjects`` training subjects."""
    base = PIPConfig.from_toml(Path(__file__).resolve().parents[1] / "configs" / "pip.toml")
    subjects = draw_subjects(n_subjects, seed)
    recs = {
        s.subject_id: [
            simulate_walk(s, SpeedProfile.constant(v), duration_s, 100.0, seed=seed * 1000 + i)
            for i, v in enumerate(speeds)
        ]
        for s in subjects
    }
    results = {}
    for name in variants or list(VARIANTS):
        spec = VARIANTS[name]
        cfg = dataclasses.replace(base, **spec.get("cfg", {}))
        if "cfg_tracker" in spec:
            cfg = dataclasses.replace(
                cfg, tracker=dataclasses.replace(cfg.tracker, **spec["cfg_tracker"])
            )
        if "cfg_filter" in spec:
            cfg = dataclasses.replace(
                cfg, filter=dataclasses.replace(cfg.filter, **spec["cfg_filter"])
            )
        folds, shrink, persons_seen = [], [], []
        t0 = time.perf_counter()
        for held in recs:
            train = [r for sid, rs in recs.items() if sid != held for r in rs]
            persons = spec.get("persons")
            if persons == "inferred":
                train = [dataclasses.replace(r, metadata={}) for r in train]
            groups = list(range(len(train))) if persons == "per_file" else None
            model = PeriodicInteractionPrimitive(cfg).fit(train, groups=groups)
            streamed = [
                stream_recording(model, r, "pip", estimator_options=spec.get("est"))
                for r in recs[held]
            ]
            folds.append(score(streamed, model.channel_names, 3.0, 100.0))
            shrink.append(model.report_.control_cross_shrinkage)
            persons_seen.append(model.report_.persons)
        results[name] = {
            "ankle_angle_mae_deg": float(np.mean([f["mae"]["ankle_angle_deg"] for f in folds])),
            "knee_angle_mae_deg": float(np.mean([f["mae"]["knee_angle_deg"] for f in folds])),
            "ankle_moment_mae_Nmm_per_kg": float(
                np.mean([f["mae"]["ankle_moment_Nmm_per_kg"] for f in folds])
            ),
            "phase_rmse_pct": float(np.mean([f["phase_rmse_pct"] for f in folds])),
            "latent_mae": {c: float(np.mean([f["mae"][c] for f in folds]))
                           for c in model.latent_names},
            "control_cross_shrinkage": [m["ankle_angle_deg"] for m in shrink],
            "persons_per_fold": persons_seen,
            "seconds": time.perf_counter() - t0,
        }
        print(name, {k: ({c: round(x, 3) for c, x in v.items()} if isinstance(v, dict)
                         else np.round(v, 3).tolist()) for k, v in results[name].items()},
              flush=True)
    doc = {
        "protocol": "leave-one-subject-out",
        "n_subjects": n_subjects,
        "duration_s": duration_s,
        "speeds_mps": list(speeds),
        "seed": seed,
        "variants": results,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2))
    return doc


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench/filter_choices.json"))
    parser.add_argument("--duration-s", type=float, default=60.0)
    parser.add_argument("--variants", nargs="*", default=None, choices=sorted(VARIANTS))
    args = parser.parse_args(argv)
    run(args.out, duration_s=args.duration_s, variants=args.variants)
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
