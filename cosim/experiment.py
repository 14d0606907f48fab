"""The paper's protocol on the synthetic human (``pipcosim experiment paper``).

Protocol (issue 3 section 3):

* 5 subjects are drawn with ``plant_models.population.draw_subjects(5, seed)``; subjects 0-2
  train, 3-4 are unseen test subjects. Every subject walks at every speed (default 0.5, 0.7,
  0.9, 1.1, 1.3 m/s, 2 min at 100 Hz); recording ``k`` (subject-major, speed-minor order) uses
  ``seed * 100003 + k``, exactly as ``pipcosim data --seed SEED`` does.
* From each training recording the last 10 complete strides (heel strike to heel strike) are
  held out. The model is fitted on everything before them. The held-out recording also holds
  3 strides of context before the held-out strides (estimator warm-up, not scored).
* PIP is streamed over the held-out strides ("PIP on training subjects") and over the test
  subjects' recordings (scored after a warm-up); the ProMP + DTW baseline over the first
  ``promp_eval_seconds_per_recording`` seconds of each test recording (it is ~10x slower).
* Phase: PIP phase lookup vs the baseline's DTW phase, on the same samples.
* Graceful degradation: sensors fail one after another (heel, meta1, meta4, toe pressures,
  thigh angle, thigh velocity); ankle-angle MAE and mean predicted SD after each failure.

Everything is written to ``out_dir``: ``results.json``, ``tables.md`` and PNG figures.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.errors import CosimValueError

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "pip.toml"
SPEEDS_MPS = (0.5, 0.7, 0.9, 1.1, 1.3)
QUICK_SPEEDS_MPS = (0.7, 1.1)
FAILURE_ORDER = (
    "heel_pressure_mbar",
    "meta1_pressure_mbar",
    "meta4_pressure_mbar",
    "toe_pressure_mbar",
    "thigh_angle_deg",
    "thigh_velocity_dps",
)
N_SUBJECTS = 5
N_TRAIN_SUBJECTS = 3


@dataclass
class ExperimentConfig:
    """Knobs of the protocol (the defaults are the paper's)."""

    speeds_mps: tuple[float, ...] = SPEEDS_MPS
    duration_s: float = 120.0
    sample_rate_hz: float = 100.0
    n_subjects: int = N_SUBJECTS
    n_train_subjects: int = N_TRAIN_SUBJECTS
    holdout_strides: int = 10
    context_strides: int = 3
    warmup_s: float = 5.0
    promp_eval_seconds_per_recording: float = 30.0
    degradation_eval_seconds_per_recording: float = 60.0
    pip_config: str = str(DEFAULT_CONFIG)

    def to_dict(self) -> dict:
        """JSON-ready copy."""
        d = dict(self.__dict__)
        d["speeds_mps"] = list(self.speeds_mps)
        d["failure_order"] = list(FAILURE_ORDER)
        d["subject_split"] = {
            "train": list(range(self.n_train_subjects)),
            "test": list(range(self.n_train_subjects, self.n_subjects)),
        }
        return d

    @classmethod
    def quick(cls) -> ExperimentConfig:
        """30 s recordings at 2 speeds (tests)."""
        return cls(speeds_mps=QUICK_SPEEDS_MPS, duration_s=30.0,
                   promp_eval_seconds_per_recording=10.0,
                   degradation_eval_seconds_per_recording=20.0)


# -- recordings ------------------------------------------------------------------------------
def slice_recording(rec, start: int, stop: int, source: str):
    """New Recording with samples ``start:stop`` of ``rec``."""
    from pip_model.io import Recording

    return Recording(
        rec.time_s[start:stop],
        rec.data[start:stop],
        rec.channel_names,
        None if rec.gait_event is None else rec.gait_event[start:stop],
        None if rec.phase_pct is None else rec.phase_pct[start:stop],
        source,
        dict(rec.metadata),
    )


def split_holdout(rec, holdout_strides: int, context_strides: int, source: str):
    """Cut a recording into (training part, held-out part, index of first scored sample).

    The held-out part is the last ``holdout_strides`` complete strides preceded by
    ``context_strides`` strides of context; the training part ends at (and includes) the heel
    strike that starts the held-out strides.
    """
    hs = np.flatnonzero(rec.gait_event == 1)
    need = holdout_strides + context_strides + 1
    if hs.size < need + 3:
        raise CosimValueError(
            f"{source}: {hs.size} heel strikes, need >= {need + 3} to hold out "
            f"{holdout_strides} strides (use longer recordings)"
        )
    first_held = hs[-holdout_strides - 1]
    ctx = hs[-holdout_strides - 1 - context_strides]
    train = slice_recording(rec, 0, first_held + 1, source + " [train part]")
    held = slice_recording(rec, ctx, hs[-1], source + f" [held-out {holdout_strides} strides]")
    return train, held, int(first_held - ctx)


# -- scoring ---------------------------------------------------------------------------------
def score_masked(items, channel_names) -> dict:
    """MAE / mean SD per channel, phase RMSE and step time over (StreamResult, mask) pairs.

    ``mask`` (bool, per sample) selects the scored samples; step times are over the same
    samples.
    """
    from pip_model.phase import phase_difference

    err = np.vstack([np.abs(r.mean - r.truth)[m] for r, m in items])
    sds = np.vstack([r.sd[m] for r, m in items])
    out = {
        "mae": {n: float(np.nanmean(err[:, j])) for j, n in enumerate(channel_names)
                if np.isfinite(err[:, j]).any()},
        "mean_sd": {n: float(np.mean(sds[:, j])) for j, n in enumerate(channel_names)},
        "n_samples": int(err.shape[0]),
    }
    ph = [(r, m) for r, m in items if r.true_phase_pct is not None]
    if ph:
        d = np.concatenate([phase_difference(r.phase_pct, r.true_phase_pct)[m] for r, m in ph])
        out["phase_rmse_pct"] = float(np.sqrt(np.mean(d**2)))
    us = np.concatenate([r.step_ns[m] for r, m in items]) / 1e3
    out["step_us"] = {"mean": float(us.mean()), "p50": float(np.percentile(us, 50)),
                      "p99": float(np.percentile(us, 99)), "n": int(us.size)}
    return out


def _mask_from(n: int, start: int, stop: int | None = None) -> np.ndarray:
    m = np.zeros(n, dtype=bool)
    m[start:stop] = True
    return m


def _truncate(stream, n: int):
    """StreamResult restricted to its first n samples."""
    from pip_model.evaluation import StreamResult

    tp = None if stream.true_phase_pct is None else stream.true_phase_pct[:n]
    status = None if stream.status is None else stream.status[:n]
    return StreamResult(stream.phase_pct[:n], stream.mean[:n], stream.sd[:n],
                        stream.step_ns[:n], stream.truth[:n], tp, status)


# -- the experiment --------------------------------------------------------------------------
def run_paper_experiment(out_dir, seed: int = 0, quick: bool = False, progress: bool = True,
                         config: ExperimentConfig | None = None,
                         duration_s: float | None = None) -> dict:
    """Run the protocol, write ``results.json``, ``tables.md`` and PNGs to ``out_dir``.

    Returns the results dict (the content of ``results.json``).
    """
    from tqdm import tqdm

    from cosim import experiment_plots as plots
    from pip_model.config import PIPConfig
    from pip_model.cycles import segment_recordings
    from pip_model.evaluation import stream_recording
    from pip_model.primitive import PeriodicInteractionPrimitive
    from plant_models.gait import SpeedProfile, simulate_walk
    from plant_models.population import draw_subjects

    cfg = config or (ExperimentConfig.quick() if quick else ExperimentConfig())
    if duration_s is not None:
        if not duration_s > 0:
            raise CosimValueError(f"duration_s: expected > 0, got {duration_s}")
        cfg.duration_s = float(duration_s)
    if int(seed) != seed or seed < 0:
        raise CosimValueError(f"seed: expected an integer >= 0, got {seed!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timing: dict[str, float] = {}
    t_all = time.perf_counter()
    rate = cfg.sample_rate_hz
    warm = int(round(cfg.warmup_s * rate))
    n_promp = int(round(cfg.promp_eval_seconds_per_recording * rate))
    n_degr = int(round(cfg.degradation_eval_seconds_per_recording * rate))
    if n_promp <= warm or n_degr <= warm:
        raise CosimValueError("evaluation windows must be longer than the warm-up")

    # 1. data ------------------------------------------------------------------------------
    t0 = time.perf_counter()
    subjects = draw_subjects(cfg.n_subjects, seed)
    jobs = [(s, v) for s in subjects for v in cfg.speeds_mps]
    recs = {}
    for k, (subj, v) in enumerate(tqdm(jobs, desc="experiment: simulate", disable=not progress)):
        rec = simulate_walk(subj, SpeedProfile.constant(v), cfg.duration_s, rate,
                            seed=seed * 100003 + k)
        recs[(subj.subject_id, v)] = rec
    timing["simulate_s"] = time.perf_counter() - t0
    train_ids = [s.subject_id for s in subjects[: cfg.n_train_subjects]]
    test_ids = [s.subject_id for s in subjects[cfg.n_train_subjects:]]

    # 2. hold-out split and fit ------------------------------------------------------------
    t0 = time.perf_counter()
    train_parts, held = [], {}
    for sid in train_ids:
        for v in cfg.speeds_mps:
            src = f"subject{sid}_speed{v:g}"
            tr, ho, first = split_holdout(recs[(sid, v)], cfg.holdout_strides,
                                          cfg.context_strides, src)
            train_parts.append(tr)
            held[(sid, v)] = (ho, first)
    pip_cfg = PIPConfig.from_toml(cfg.pip_config)
    model = PeriodicInteractionPrimitive(pip_cfg).fit(train_parts)
    timing["fit_s"] = time.perf_counter() - t0
    names = model.channel_names
    ia = names.index("ankle_angle_deg")

    # 3. PIP on held-out strides of the training subjects ----------------------------------
    t0 = time.perf_counter()
    pip_train = {}
    for key in tqdm(list(held), desc="experiment: PIP held-out", disable=not progress):
        ho, first = held[key]
        r = stream_recording(model, ho, "pip")
        pip_train[key] = (r, _mask_from(ho.n_samples, first))
    timing["pip_train_s"] = time.perf_counter() - t0

    # 4. PIP and ProMP+DTW on the test subjects --------------------------------------------
    t0 = time.perf_counter()
    pip_test = {}
    for key in tqdm([(s, v) for s in test_ids for v in cfg.speeds_mps],
                    desc="experiment: PIP test", disable=not progress):
        rec = recs[key]
        pip_test[key] = (stream_recording(model, rec, "pip"), _mask_from(rec.n_samples, warm))
    timing["pip_test_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    promp_test = {}
    for key in tqdm(list(pip_test), desc="experiment: ProMP+DTW test", disable=not progress):
        rec = recs[key]
        sub = slice_recording(rec, 0, min(n_promp, rec.n_samples), rec.source + " [promp]")
        promp_test[key] = (stream_recording(model, sub, "promp"),
                           _mask_from(sub.n_samples, warm))
    timing["promp_test_s"] = time.perf_counter() - t0
    # PIP on the very same samples as the baseline (fair comparison).
    pip_sub = {k: (_truncate(r, promp_test[k][0].phase_pct.size), promp_test[k][1])
               for k, (r, _) in pip_test.items()}

    # 5. tables -----------------------------------------------------------------------------
    table1 = {}
    for sid in train_ids:
        s = score_masked([pip_train[(sid, v)] for v in cfg.speeds_mps], names)
        table1[f"subject{sid}"] = s["mae"]
    for sid in test_ids:
        s = score_masked([pip_test[(sid, v)] for v in cfg.speeds_mps], names)
        table1[f"subject{sid}"] = s["mae"]
    sc_train = score_masked(list(pip_train.values()), names)
    sc_test = score_masked(list(pip_test.values()), names)
    sc_promp = score_masked(list(promp_test.values()), names)
    sc_pip_sub = score_masked(list(pip_sub.values()), names)
    table2 = {"pip_train": sc_train["mae"], "pip_test": sc_test["mae"],
              "promp_test": sc_promp["mae"], "pip_test_promp_window": sc_pip_sub["mae"]}
    mean_sd = {"pip_train": sc_train["mean_sd"], "pip_test": sc_test["mean_sd"],
               "promp_test": sc_promp["mean_sd"], "pip_test_promp_window": sc_pip_sub["mean_sd"]}

    def _phase(sc: dict) -> dict:
        return {"rmse_pct": sc["phase_rmse_pct"], "step_us": sc["step_us"]["mean"],
                "step_us_p50": sc["step_us"]["p50"], "step_us_p99": sc["step_us"]["p99"],
                "n_samples": sc["n_samples"]}

    phase = {"pip": _phase(sc_pip_sub), "dtw": _phase(sc_promp), "pip_full": _phase(sc_test)}
    phase_by_speed = {}
    for v in cfg.speeds_mps:
        keys = [(s, v) for s in test_ids]
        phase_by_speed[f"{v:g}"] = {
            "pip": _phase(score_masked([pip_sub[k] for k in keys], names)),
            "dtw": _phase(score_masked([promp_test[k] for k in keys], names)),
        }

    # 6. graceful degradation ----------------------------------------------------------------
    t0 = time.perf_counter()
    obs = model.observed_names
    degradation = []
    for k in tqdm(range(len(FAILURE_ORDER) + 1), desc="experiment: degradation",
                  disable=not progress):
        failed = list(FAILURE_ORDER[:k])
        mask = np.array([n not in failed for n in obs])
        items = []
        for key in pip_test:
            rec = recs[key]
            n = min(n_degr, rec.n_samples)
            if k == 0:
                r = _truncate(pip_test[key][0], n)
            else:
                sub = slice_recording(rec, 0, n, rec.source + " [degradation]")
                r = stream_recording(model, sub, "pip", observed_mask=mask)
            items.append((r, _mask_from(n, warm)))
        sc = score_masked(items, names)
        err = np.concatenate([np.abs(r.mean[:, ia] - r.truth[:, ia])[m] for r, m in items])
        degradation.append({
            "n_failed": k, "failed": failed,
            "ankle_mae_deg": float(np.nanmean(err)),
            "ankle_mean_sd_deg": sc["mean_sd"]["ankle_angle_deg"],
            "phase_rmse_pct": sc.get("phase_rmse_pct"),
        })
    timing["degradation_s"] = time.perf_counter() - t0

    # 7. figures -------------------------------------------------------------------------------
    t0 = time.perf_counter()
    cycle_set = segment_recordings(train_parts, names, pip_cfg.cycles)
    ja, jv = names.index(pip_cfg.phase[0]), names.index(pip_cfg.phase[1])
    man_a = np.concatenate([c.values[:, ja] for c in cycle_set.cycles])
    man_v = np.concatenate([c.values[:, jv] for c in cycle_set.cycles])
    man_p = np.concatenate(model.training_phases_)
    v_mid = cfg.speeds_mps[len(cfg.speeds_mps) // 2]
    key_fig = (test_ids[0], v_mid)
    figures = {
        "phase_manifold": plots.plot_phase_manifold(
            out / "phase_manifold.png", model.lookup_, man_a, man_v, man_p,
            pip_cfg.phase[0], pip_cfg.phase[1], seed=seed),
        "prediction_bands": plots.plot_prediction_bands(
            out / "prediction_bands.png", recs[key_fig], pip_test[key_fig][0], names,
            ("shank_angle_deg", "heel_pressure_mbar"), cfg.warmup_s, n_strides=4,
            title=f"test subject {key_fig[0]} at {v_mid:g} m/s"),
        "phase_over_time": plots.plot_phase_over_time(
            out / "phase_over_time.png", recs[key_fig], pip_test[key_fig][0],
            promp_test[key_fig][0], cfg.warmup_s, n_strides=4,
            title=f"test subject {key_fig[0]} at {v_mid:g} m/s"),
        "degradation": plots.plot_degradation(out / "degradation.png", degradation),
    }
    timing["figures_s"] = time.perf_counter() - t0
    timing["total_s"] = time.perf_counter() - t_all

    results = {
        "seed": int(seed),
        "quick": bool(quick),
        "config": cfg.to_dict(),
        "promp_eval_seconds_per_recording": cfg.promp_eval_seconds_per_recording,
        "degradation_eval_seconds_per_recording": cfg.degradation_eval_seconds_per_recording,
        "subjects": {"train": [s.to_dict() for s in subjects[: cfg.n_train_subjects]],
                     "test": [s.to_dict() for s in subjects[cfg.n_train_subjects:]]},
        "training_report": model.report_.to_dict(),
        "n_samples_scored": {"pip_train": sc_train["n_samples"], "pip_test": sc_test["n_samples"],
                             "promp_test": sc_promp["n_samples"]},
        "table1": table1,
        "table2": table2,
        "mean_sd": mean_sd,
        "phase": phase,
        "phase_by_speed": phase_by_speed,
        "degradation": degradation,
        "figures": {k: Path(p).name for k, p in figures.items()},
        "timing": timing,
        "platform": {"python": platform.python_version(), "machine": platform.machine()},
    }
    (out / "results.json").write_text(json.dumps(_jsonable(results), indent=2) + "\n")
    (out / "tables.md").write_text(format_tables(results, model.observed_names,
                                                 model.latent_names))
    return results


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def _fmt(v) -> str:
    if v is None or not np.isfinite(v):
        return "-"
    a = abs(v)
    return f"{v:.1f}" if a >= 100 else f"{v:.2f}" if a >= 1 else f"{v:.3f}"


def format_tables(results: dict, observed: tuple[str, ...], latent: tuple[str, ...]) -> str:
    """Markdown tables of a results dict."""
    cfg = results["config"]
    chans = [*observed, *latent]
    train = [f"subject{i}" for i in cfg["subject_split"]["train"]]
    lines = [
        "# PIP paper protocol on the synthetic human",
        "",
        f"seed {results['seed']}; subjects {', '.join(train)} train, "
        + ", ".join(f"subject{i}" for i in cfg["subject_split"]["test"]) + " unseen test; "
        f"speeds {', '.join(f'{v:g}' for v in cfg['speeds_mps'])} m/s; "
        f"{cfg['duration_s']:g} s per recording at {cfg['sample_rate_hz']:g} Hz. "
        f"Last {cfg['holdout_strides']} strides of each training recording held out "
        f"({cfg['context_strides']} strides of unscored context for warm-up); test recordings "
        f"scored after a {cfg['warmup_s']:g} s warm-up.",
        "",
        f"**ProMP + DTW is evaluated on the first {cfg['promp_eval_seconds_per_recording']:g} s "
        "of each test recording only** (it is ~10x slower per step); `pip_test_promp_window` is "
        "PIP on exactly those samples. Graceful degradation uses the first "
        f"{cfg['degradation_eval_seconds_per_recording']:g} s of each test recording.",
        "",
        "## Table I: PIP MAE per subject (training subjects: held-out strides)",
        "",
        "| channel | " + " | ".join(
            f"{s}{' (train)' if s in train else ' (test)'}" for s in results["table1"]) + " |",
        "|---|" + "---|" * len(results["table1"]),
    ]
    for c in chans:
        kind = "obs" if c in observed else "inferred"
        lines.append(f"| {c} ({kind}) | " + " | ".join(
            _fmt(results["table1"][s].get(c)) for s in results["table1"]) + " |")
    methods = list(results["table2"])
    lines += ["", "## Table II: MAE by method", "",
              "| channel | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for c in chans:
        lines.append(f"| {c} | " + " | ".join(
            _fmt(results["table2"][m].get(c)) for m in methods) + " |")
    lines += ["", "## Phase estimation (test subjects, ProMP window)", "",
              "PIP: phase lookup + tracker; DTW: the baseline's open-end DTW. Step time is the "
              "whole online step (phase + conditioning) of each method.", "",
              "| speed (m/s) | PIP RMSE (% cycle) | DTW RMSE (% cycle) | PIP step (us) "
              "| DTW step (us) |", "|---|---|---|---|---|"]
    rows = [("all", results["phase"])] + list(results["phase_by_speed"].items())
    for label, p in rows:
        lines.append(f"| {label} | {_fmt(p['pip']['rmse_pct'])} | {_fmt(p['dtw']['rmse_pct'])} "
                     f"| {_fmt(p['pip']['step_us'])} | {_fmt(p['dtw']['step_us'])} |")
    pf = results["phase"]["pip_full"]
    lines += ["", f"PIP over the full test recordings: phase RMSE {_fmt(pf['rmse_pct'])} % "
              f"cycle, {_fmt(pf['step_us'])} us per step.", "",
              "## Graceful degradation (PIP, test subjects)", "",
              "| failed sensors | last failed | ankle MAE (deg) | mean ankle SD (deg) "
              "| phase RMSE (%) |", "|---|---|---|---|---|"]
    for d in results["degradation"]:
        last = d["failed"][-1] if d["failed"] else "-"
        lines.append(f"| {d['n_failed']} | {last} | {_fmt(d['ankle_mae_deg'])} | "
                     f"{_fmt(d['ankle_mean_sd_deg'])} | {_fmt(d['phase_rmse_pct'])} |")
    t = results["timing"]
    lines += ["", "## Timing (s)", "", " ".join(f"{k}={v:.1f}" for k, v in t.items()), ""]
    return "\n".join(lines)
