"""``pipcosim data``: synthetic walking recordings (one per subject and speed) + manifest."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

NAME = "data"
HELP = "generate synthetic walking recordings (subjects x speeds) with a manifest.json"
DESCRIPTION = """\
Generate synthetic walking recordings with plant_models.gait: one CSV per subject and speed,
DIR/subject<ID>_speed<v>.csv (columns time_s, 8 sensors, 6 latent channels, load_torque_Nm,
phase_pct, gait_event), plus DIR/manifest.json (subjects and their parameters, speeds, seed,
files, sample rate). Default as in the paper: 5 subjects, 0.5 0.7 0.9 1.1 1.3 m/s, 2 min each.

examples:
  pipcosim data --out data/
  pipcosim data --out test/ --subjects 3 --seed 7          unseen subjects (other seed)
  pipcosim data --out ramp/ --speed-profile ramp:0.6:1.3   one ramp recording per subject
  pipcosim data --out data/ --plot                         also DIR/overview.png

A folder that already holds recordings (*.csv, *.mot, *.sto) or a manifest.json is refused:
the new manifest would not list the old files, so they would lose who walked them. With
--overwrite the old manifest.json and the recordings it lists are deleted first.
"""

RECORDING_SUFFIXES = (".csv", ".mot", ".sto")


def add_parser(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pipcosim data``."""
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--subjects", type=int, default=5, help="number of subjects (5)")
    parser.add_argument(
        "--speeds", type=float, nargs="+", default=[0.5, 0.7, 0.9, 1.1, 1.3],
        help="constant walking speeds in m/s (0.5 0.7 0.9 1.1 1.3)",
    )
    parser.add_argument(
        "--speed-profile", default=None,
        help="instead of --speeds: one profile per subject, 'ramp:V0:V1' or 'steps:V0,V1,...'",
    )
    parser.add_argument("--duration-s", type=float, default=120.0, help="seconds each (120)")
    parser.add_argument("--seed", type=int, default=0, help="population seed (0)")
    parser.add_argument("--sample-rate-hz", type=float, default=100.0, help="output rate (100)")
    parser.add_argument("--ideal-sensors", action="store_true", help="no sensor noise/lag/bias")
    parser.add_argument(
        "--plot", action="store_true",
        help="write DIR/overview.png: population curves vs normative band at one speed",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--overwrite", action="store_true",
        help="write into a folder that already has recordings or a manifest.json: the old "
             "manifest and the recordings it lists are deleted first",
    )


def _speed_tag(v: float) -> str:
    return f"{v:.2f}".rstrip("0").rstrip(".") if v != int(v) else f"{v:.1f}"


def speed_tags(speeds: list[float]) -> list[str]:
    """The file name tag of each speed; ValueError for a speed that is not a finite number
    > 0 m/s or two speeds with the same tag (one file, two manifest entries)."""
    tags: dict[str, float] = {}
    for v in speeds:
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"--speeds: expected finite speeds > 0 m/s, got {v!r}")
        tag = _speed_tag(v)
        if tag in tags:
            raise ValueError(f"--speeds: {tags[tag]!r} and {v!r} m/s give the same file name "
                             f"tag 'speed{tag}'; give each speed once (at most 2 decimals)")
        tags[tag] = v
    return list(tags)


def existing_recordings(out: Path) -> list[Path]:
    """The manifest.json and recordings already in ``out`` (empty if it does not exist)."""
    if not out.is_dir():
        return []
    return sorted(p for p in out.iterdir() if p.is_file() and (
        p.name == "manifest.json" or p.suffix.lower() in RECORDING_SUFFIXES))


def remove_old_set(out: Path) -> list[Path]:
    """Delete ``out/manifest.json`` and the recordings it lists; returns the recordings
    left (not listed in the old manifest), which the new manifest will not list either."""
    manifest = out / "manifest.json"
    if manifest.is_file():
        try:
            listed = [str(f["file"]) for f in json.loads(manifest.read_text())["files"]]
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"--overwrite: {manifest} is not a recordings manifest ({exc!r}); "
                             "remove it yourself") from None
        for name in listed:
            if Path(name).name == name:  # only files of this folder
                (out / name).unlink(missing_ok=True)
        manifest.unlink()
    return [p for p in existing_recordings(out) if p.name != "manifest.json"]


def run(args: argparse.Namespace) -> int:
    """Generate the recordings; returns 0."""
    from tqdm import tqdm

    from cosim.outpaths import check_output_dir
    from pip_model.io import write_recording
    from plant_models.errors import PlantValueError
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subjects
    from plant_models.sensors import SensorConfig

    if args.subjects < 1:
        raise PlantValueError(f"--subjects: expected >= 1, got {args.subjects}")
    if not (math.isfinite(args.duration_s) and args.duration_s > 0):
        raise PlantValueError(f"--duration-s: expected a finite duration > 0 s, got "
                              f"{args.duration_s}")
    if not (math.isfinite(args.sample_rate_hz) and args.sample_rate_hz > 0):
        raise PlantValueError(f"--sample-rate-hz: expected a finite rate > 0 Hz, got "
                              f"{args.sample_rate_hz}")
    if args.speed_profile:
        profiles = [(args.speed_profile.replace(":", "-").replace(",", "-"),
                     SpeedProfile.parse(args.speed_profile, args.duration_s))]
    else:
        profiles = [(tag, SpeedProfile.constant(v))
                    for tag, v in zip(speed_tags(args.speeds), args.speeds, strict=True)]
    out: Path = args.out
    check_output_dir(out)
    old = existing_recordings(out)
    if old and not args.overwrite:
        names = ", ".join(p.name for p in old[:3]) + (", ..." if len(old) > 3 else "")
        raise PlantValueError(f"--out {out}: the folder already has recordings or a manifest "
                              f"({names}); writing there would overwrite them and leave the "
                              "old files out of the new manifest: give another folder, or "
                              "--overwrite to replace the old set")
    subjects = draw_subjects(args.subjects, args.seed)
    sensors = SensorConfig.ideal() if args.ideal_sensors else SensorConfig()
    if old:
        new = {f"subject{s.subject_id}_speed{tag}.csv" for s in subjects for tag, _ in profiles}
        left = [p for p in remove_old_set(out) if p.name not in new]
        if left:
            print(f"warning: {out} keeps {len(left)} recordings the old manifest did not list "
                  f"({', '.join(p.name for p in left[:3])}{', ...' if len(left) > 3 else ''}); "
                  "the new manifest does not list them either", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    jobs = [(s, tag, p) for s in subjects for tag, p in profiles]
    for k, (subj, tag, prof) in enumerate(tqdm(jobs, desc="pipcosim data", disable=args.quiet)):
        rec = simulate_walk(subj, prof, args.duration_s, args.sample_rate_hz, sensors,
                            seed=args.seed * 100003 + k)
        name = f"subject{subj.subject_id}_speed{tag}.csv"
        write_recording(out / name, rec)
        files.append({"file": name, "subject_id": subj.subject_id,
                      "speed_profile": prof.describe(), "seed": args.seed * 100003 + k,
                      "n_samples": rec.n_samples, "n_strides": int(rec.gait_event.sum())})
    manifest = {
        "generator": "plant_models.gait.simulate_walk",
        "seed": args.seed,
        "sample_rate_hz": args.sample_rate_hz,
        "duration_s": args.duration_s,
        "speeds_mps": None if args.speed_profile else list(args.speeds),
        "speed_profile": args.speed_profile,
        "sensor_config": sensors.to_dict(),
        "subjects": [s.to_dict() for s in subjects],
        "files": files,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    if args.plot:
        speed = 1.1 if args.speed_profile else float(np.median(args.speeds))
        plot_overview(out / "overview.png", speed_mps=speed, seed=args.seed)
    print(json.dumps({"out": str(out), "n_files": len(files),
                      "manifest": str(out / "manifest.json")}))
    return 0


def plot_overview(path: Path, speed_mps: float = 1.1, n_subjects: int = 20, seed: int = 0,
                  duration_s: float = 15.0) -> Path:
    """Plot population mean cycles (ideal sensors) against the normative +-1 SD band.

    Each subject walks at ``speed_mps``; the normative class shown is the one whose band holds
    the population-mean dimensionless speed. Moments are shown at child scale (divided by
    ``leg_length / L_REF_M``) so that they compare with the normative data.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plant_models.gait import L_REF_M, SpeedProfile, simulate_walk
    from plant_models.normative import load_normative, speed_class_of, vstar
    from plant_models.population import draw_subjects
    from plant_models.sensors import SensorConfig

    subjects = draw_subjects(n_subjects, seed)
    norm = load_normative()
    vs = float(np.mean([vstar(speed_mps, s.leg_length_m) for s in subjects]))
    cls = speed_class_of(vs)
    ref = {"knee_angle_deg": "KneeAngles", "ankle_angle_deg": "AnkleAngles",
           "ankle_moment_Nmm_per_kg": "AnkleMoment", "knee_moment_Nmm_per_kg": "KneeMoment"}
    names = [*ref, "shank_angle_deg", "thigh_angle_deg", "ankle_force_N_per_kg",
             "knee_force_N_per_kg", "heel_pressure_mbar", "meta1_pressure_mbar",
             "meta4_pressure_mbar", "toe_pressure_mbar"]
    curves = {n: [] for n in names}
    for s in subjects:
        rec = simulate_walk(s, SpeedProfile.constant(speed_mps), duration_s, 100.0,
                            SensorConfig.ideal(), seed=1)
        b = np.minimum((rec.phase_pct / 2).astype(int), 49)
        cnt = np.bincount(b, minlength=50)
        for n in names:
            y = rec.channel(n) / (s.leg_length_m / L_REF_M if "moment" in n else 1.0)
            curves[n].append(np.bincount(b, y, 50) / np.maximum(cnt, 1))
    ph = np.arange(50) * 2.0
    fig, axs = plt.subplots(3, 4, figsize=(16, 10))
    for ax, n in zip(axs.ravel(), names, strict=True):
        y = np.array(curves[n])
        ax.plot(ph, y.T, color="0.75", lw=0.6)
        ax.plot(ph, y.mean(axis=0), color="C0", lw=2, label="synthetic mean")
        if n in ref:
            m, sd = norm.curve(ref[n], cls)
            ax.fill_between(ph, (m - sd)[:-1], (m + sd)[:-1], color="C3", alpha=0.2,
                            label=f"Schwartz 2008 {cls} +-1 SD")
            ax.plot(ph, m[:-1], color="C3")
            ax.legend(fontsize=7)
        ax.set_title(n, fontsize=9)
        ax.set_xlabel("gait cycle (%)", fontsize=8)
    fig.suptitle(f"{n_subjects} synthetic subjects at {speed_mps:g} m/s (mean v* = {vs:.2f}); "
                 "normative: Schwartz et al. 2008, J Biomech 41:1639 (CC-BY-SA)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return Path(path)
