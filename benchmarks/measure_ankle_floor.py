"""Lowest ankle-angle error any estimator can reach on unseen walkers, and the PIP against it.

The synthetic walker (:mod:`plant_models.gait`) builds the natural ankle angle as

``ankle = mean_A + w_ff * (-(shank - shank_mean) + 2 f_offset)
+ (1 - w_ff) * sd_A * (sum_k L_k f_k + sqrt(1 - sum_k L_k**2) r_A)``

(``_Walker.evaluate``), where ``w_ff`` is the foot-flat weight, ``f`` the shared person factors
(plus smooth per-stride perturbations, ``_Walker._stride_knot`` / ``_Walker._params``) and
``r_A`` the ankle's independent smooth residual (person-level ``_Walker.resid`` plus per-stride
perturbation). This script measures, on subjects that no estimator was trained on:

a. **Oracle floors**, by instrumenting the walker (no copy of its formulas): the walker of each
   recording is re-evaluated (``_Walker.evaluate`` on the recording's own stride counts) with
   chosen terms zeroed, and the ankle difference is the contribution of those terms.

   - ``residual``: the ankle residual ``r_A`` (person and stride level). It enters no sensor.
   - ``strict`` (the floor for ANY estimator that sees only the 8 sensors): ``r_A`` plus the
     ``ankle_offset`` factor (person and stride level), which also enters no sensor. The script
     checks that zeroing both leaves every sensor-generating channel bit-identical, so the term
     is independent of everything observable: ``E[(ankle - est)^2] >= E[term^2]`` for any
     estimator, and, the term being zero-mean Gaussian at each phase, the MAE is bounded the
     same way (Anderson's inequality).
   - ``known_factors`` (the brief's definition): what stays unknown even knowing every
     person-level shared factor exactly: ``r_A`` plus every per-stride perturbation.
   - ``per_stride``: contribution of all per-stride perturbations (factors and residuals).

b. **Oracle-linear** estimators: per true-phase bin (50 bins of 2 %), a ridge regression of
   the ankle angle on the measured sensor channels (Gaussian conditioning of the latent on the
   observed, with the true phase given), fitted on a large training population and evaluated
   on the unseen subjects. Feature sets: ``instant`` (the 8 channels now), ``history`` (now and
   0.05/0.1/0.2/0.4 s ago: causal, like the PIP's filter), ``window`` (-0.4..+0.4 s:
   non-causal, sees the whole neighbourhood). ``history_pip_phase`` is ``history`` with the bin
   chosen by the PIP's own phase estimate (isolates the cost of phase estimation).

c. **PIP**: ``configs/pip.toml`` trained as in ``pipcosim experiment paper`` (subjects 0-2 of
   ``draw_subjects(5, seed)``, 5 speeds x 120 s, recording seeds ``seed * 100003 + k``) and,
   to separate data size from model structure, the same configuration trained on the
   oracle-linear training population. Each unseen recording is streamed sample by sample
   through ``model.start_estimator`` (``pip_model.evaluation.stream_recording``); the score is
   the current-phase ankle estimate ``StepResult.mean``.

d. **Playback**: the population-mean ankle curve (the pool PIP's prior) at the true phase, what
   a time-based controller with perfect timing plays; the ratio of its RMSE to the strict floor
   bounds how much better than such a controller any sensor-based estimator can be here.

Unseen subjects are drawn as the demo's GaitSource draws its walker,
``draw_subject(1000 + seed + i)`` (``i = 0`` is the demo's unseen subject), a random stream
distinct from ``draw_subjects``. Each walks 0.5, 0.7, 0.9, 1.1, 1.3 m/s (constant) and a
0.6 -> 1.3 m/s ramp, with the default (noisy) sensors at 100 Hz. All methods are scored on the
same samples: from 5 s (estimator warm-up) to 0.4 s before the end (the window features).
Errors in deg; RMSE and MAE over all samples, by 10 true-phase bins, per subject and per
condition.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/measure_ankle_floor.py --out out/ankle_floor.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pip_model.config import PIPConfig  # noqa: E402
from pip_model.evaluation import stream_recording  # noqa: E402
from pip_model.io import Recording  # noqa: E402
from pip_model.phase import phase_difference  # noqa: E402
from pip_model.primitive import PeriodicInteractionPrimitive  # noqa: E402
from plant_models import gait  # noqa: E402
from plant_models.channels import OBSERVED_CHANNELS  # noqa: E402
from plant_models.gait import CHANNEL_NAMES, SpeedProfile, simulate_walk  # noqa: E402
from plant_models.population import FACTOR_NAMES, draw_subject, draw_subjects  # noqa: E402
from plant_models.sensors import SensorConfig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "pip.toml"
RATE_HZ = 100.0
SPEEDS_MPS = (0.5, 0.7, 0.9, 1.1, 1.3)
RAMP_MPS = (0.6, 1.3)
WARMUP_S = 5.0
N_FIT_BINS = 50
N_REPORT_BINS = 10
LAGS = {  # samples at 100 Hz; positive = past
    "instant": (0,),
    "history": (0, 5, 10, 20, 40),
    "window": (-40, -20, -10, -5, 0, 5, 10, 20, 40),
}
MAX_PAST, MAX_FUTURE = 40, 40
PLAYBACK_POINTS = 1000
A_VAR = gait._VARS.index("AnkleAngles")
F_OFFSET = FACTOR_NAMES.index("ankle_offset")
SENSOR_TRUTH_KEYS = ("shank_angle_deg", "thigh_angle_deg", "heel_pressure_mbar",
                     "meta1_pressure_mbar", "meta4_pressure_mbar", "toe_pressure_mbar")
FLOOR_TERMS = ("residual", "strict", "known_factors", "per_stride")


# -- the walker, instrumented ---------------------------------------------------------------
def simulate(subject, profile: SpeedProfile, duration_s: float, seed: int):
    """``simulate_walk`` (same loop, same arguments), keeping the walker and stride counts.

    Returns
    -------
    rec : Recording
    walker : plant_models.gait._Walker
    Phi, t : ndarray, shape (n,)
        Continuous stride count and time of every sample.
    """
    walker = gait._Walker(subject, profile, 1.0 / RATE_HZ, SensorConfig(), seed)
    table, events = gait._run_walker(walker, int(np.ceil(duration_s * RATE_HZ - 1e-9)))
    nc = len(CHANNEL_NAMES)
    rec = Recording(table[:, nc], table[:, :nc], CHANNEL_NAMES, events,
                    table[:, nc + 1], f"subject {subject.subject_id} {profile.describe()}")
    return rec, walker, table[:, nc + 2], table[:, nc]


@contextmanager
def zeroed(walker, resid_ankle=False, offset=False, stride=False):
    """Temporarily zero walker terms (on the instance only; gait.py is untouched).

    resid_ankle: the ankle's person residual and its per-stride perturbation;
    offset: the ``ankle_offset`` factor and its per-stride perturbation;
    stride: every per-stride perturbation (factors and residuals).
    """
    resid0, f0, knot0 = walker.resid, walker.f, walker._stride_knot
    resid, f = resid0.copy(), f0.copy()
    if resid_ankle:
        resid[A_VAR] = 0.0
    if offset:
        f[F_OFFSET] = 0.0

    def knot(i):
        df, dr = knot0(i)
        df, dr = df.copy(), dr.copy()
        if stride:
            df[:], dr[:] = 0.0, 0.0
        if resid_ankle:
            dr[A_VAR] = 0.0
        if offset:
            df[F_OFFSET] = 0.0
        return df, dr

    walker.resid, walker.f, walker._stride_knot = resid, f, knot
    try:
        yield
    finally:
        walker.resid, walker.f = resid0, f0
        del walker._stride_knot


def floor_terms(walker, Phi, t) -> tuple[dict, float, float]:
    """Ankle contributions (deg, each shape (n,)) of the zeroed terms; check values.

    Returns the terms, the max |ankle(full) - recorded ankle| and the max change of any
    sensor-generating channel when the strict-floor terms are zeroed (both should be 0).
    """
    full = walker.evaluate(Phi, t)
    out = {}
    specs = {"residual": dict(resid_ankle=True), "strict": dict(resid_ankle=True, offset=True),
             "known_factors": dict(resid_ankle=True, stride=True),
             "per_stride": dict(stride=True)}
    sensor_change = 0.0
    for name, kw in specs.items():
        with zeroed(walker, **kw):
            z = walker.evaluate(Phi, t)
        out[name] = full["ankle_angle_deg"] - z["ankle_angle_deg"]
        if name == "strict":
            sensor_change = max(float(np.max(np.abs(full[k] - z[k]))) for k in SENSOR_TRUTH_KEYS)
    return out, full["ankle_angle_deg"], sensor_change


# -- scoring -------------------------------------------------------------------------------
def stats(err: np.ndarray, phase: np.ndarray) -> dict:
    """RMSE, MAE (deg) overall and by 10 true-phase bins."""
    b = np.minimum((phase / (100.0 / N_REPORT_BINS)).astype(int), N_REPORT_BINS - 1)
    by = []
    for k in range(N_REPORT_BINS):
        e = err[b == k]
        by.append({"phase_pct": [k * 10, k * 10 + 10], "rmse": float(np.sqrt(np.mean(e**2))),
                   "mae": float(np.mean(np.abs(e)))})
    return {"rmse": float(np.sqrt(np.mean(err**2))), "mae": float(np.mean(np.abs(err))),
            "n": int(err.size), "by_phase": by}


def short(err: np.ndarray) -> dict:
    return {"rmse": round(float(np.sqrt(np.mean(err**2))), 3),
            "mae": round(float(np.mean(np.abs(err))), 3)}


def scored_mask(n: int, warm: bool) -> np.ndarray:
    m = np.zeros(n, dtype=bool)
    m[int(WARMUP_S * RATE_HZ) if warm else MAX_PAST: n - MAX_FUTURE] = True
    return m


# -- oracle-linear -------------------------------------------------------------------------
def lagged(x: np.ndarray, lags) -> np.ndarray:
    """Features ``x[i - lag]`` for each lag, shape (n, n_channels * len(lags)); edges wrap
    (never scored: see :func:`scored_mask`)."""
    return np.hstack([np.roll(x, lag, axis=0) for lag in lags])


RIDGES = (1e-4, 1e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0)


def fit_bins(X, y, phase, groups, n_folds=5):
    """Per-phase-bin ridge regression with intercept on standardised features.

    The ridge factor (relative to the bin's sample count) is chosen from :data:`RIDGES` by
    ``n_folds``-fold cross-validation grouped by subject (every fold leaves whole subjects
    out), computed from per-fold Gram matrices; then refitted on everything.

    Parameters
    ----------
    X : ndarray, shape (n, n_features)
    y, phase : ndarray, shape (n,)
    groups : ndarray of int, shape (n,)
        Subject of each sample.
    """
    mu, sd = X.mean(0), X.std(0) + 1e-9
    Z = (X - mu) / sd
    b = np.minimum((phase / (100.0 / N_FIT_BINS)).astype(int), N_FIT_BINS - 1)
    ug = np.unique(groups)
    fold_of = {g: i % n_folds for i, g in enumerate(ug)}
    fold = np.array([fold_of[g] for g in groups])
    p = Z.shape[1] + 1
    G = np.zeros((N_FIT_BINS, n_folds, p, p))
    h = np.zeros((N_FIT_BINS, n_folds, p))
    yy = np.zeros((N_FIT_BINS, n_folds))
    cnt = np.zeros((N_FIT_BINS, n_folds))
    for k in range(N_FIT_BINS):
        for f in range(n_folds):
            s = (b == k) & (fold == f)
            A = np.hstack([np.ones((s.sum(), 1)), Z[s]])
            G[k, f], h[k, f], yy[k, f], cnt[k, f] = A.T @ A, A.T @ y[s], y[s] @ y[s], s.sum()
    cv = []
    for lam in RIDGES:
        sse = 0.0
        for k in range(N_FIT_BINS):
            for f in range(n_folds):
                Gt, ht = G[k].sum(0) - G[k, f], h[k].sum(0) - h[k, f]
                reg = lam * (cnt[k].sum() - cnt[k, f]) * np.eye(p)
                reg[0, 0] = 0.0
                beta = np.linalg.solve(Gt + reg, ht)
                sse += yy[k, f] - 2 * beta @ h[k, f] + beta @ G[k, f] @ beta
        cv.append(float(np.sqrt(sse / cnt.sum())))
    lam = RIDGES[int(np.argmin(cv))]
    coefs = []
    for k in range(N_FIT_BINS):
        reg = lam * cnt[k].sum() * np.eye(p)
        reg[0, 0] = 0.0
        coefs.append(np.linalg.solve(G[k].sum(0) + reg, h[k].sum(0)))
    return mu, sd, np.array(coefs), {"ridge": lam, "cv_rmse_by_ridge": dict(zip(
        [str(r) for r in RIDGES], cv, strict=True))}


def predict_bins(model, X, phase):
    mu, sd, coefs, _ = model
    Z = (X - mu) / sd
    b = np.minimum((np.mod(phase, 100.0) / (100.0 / N_FIT_BINS)).astype(int), N_FIT_BINS - 1)
    c = coefs[b]
    return c[:, 0] + np.einsum("nf,nf->n", Z, c[:, 1:])


# -- the measurement -------------------------------------------------------------------------
def run(out: Path, n_subjects: int = 16, seed: int = 0, n_pool: int = 60,
        pool_duration_s: float = 20.0, test_duration_s: float = 30.0,
        ramp_duration_s: float = 60.0, progress: bool = True) -> dict:
    t_all = time.perf_counter()
    timing = {}

    def say(msg):
        if progress:
            print(f"[{time.perf_counter() - t_all:6.1f} s] {msg}", flush=True)

    obs_idx = [CHANNEL_NAMES.index(c) for c in OBSERVED_CHANNELS]
    ia = CHANNEL_NAMES.index("ankle_angle_deg")
    check = {"max_ankle_reconstruction_error_deg": 0.0, "max_sensor_change_strict_floor": 0.0}
    # The walker keys its "per-person" residual on the recording seed too (gait._Walker:
    # key = [seed, signature_seed, subject_id]): the same person gets a new r per recording.
    s0 = draw_subject(1000 + seed)
    w1, w2 = (gait._Walker(s0, SpeedProfile.constant(1.0), 0.01, SensorConfig(), k)
              for k in (1, 2))
    check["person_residual_redrawn_per_recording_seed"] = bool(
        not np.array_equal(w1.resid, w2.resid))

    # 1. training population (oracle-linear, PIP-pool) ------------------------------------
    t0 = time.perf_counter()
    pool = draw_subjects(n_pool, seed)
    pool_recs, pool_sid, pool_floor = [], [], {k: [] for k in FLOOR_TERMS}
    for i, s in enumerate(pool):
        for j, v in enumerate(SPEEDS_MPS):
            rec, w, Phi, t = simulate(s, SpeedProfile.constant(v), pool_duration_s,
                                      seed=5_000_000 + seed * 10_007 + 10 * i + j)
            terms, _, _ = floor_terms(w, Phi, t)
            for k in FLOOR_TERMS:
                pool_floor[k].append(terms[k][MAX_PAST:])
            pool_recs.append(rec)
            pool_sid.append(s.subject_id)
    timing["pool_simulate_s"] = time.perf_counter() - t0
    say(f"training population: {n_pool} subjects x {len(SPEEDS_MPS)} speeds x "
        f"{pool_duration_s:g} s")

    # 2. oracle-linear fits ------------------------------------------------------------------
    t0 = time.perf_counter()
    lin = {}
    for name, lags in LAGS.items():
        Xs, ys, ps, gs = [], [], [], []
        for rec, g in zip(pool_recs, pool_sid, strict=True):
            m = scored_mask(rec.n_samples, warm=False)
            Xs.append(lagged(rec.data[:, obs_idx], lags)[m])
            ys.append(rec.data[m, ia])
            ps.append(rec.phase_pct[m])
            gs.append(np.full(m.sum(), g))
        lin[name] = fit_bins(np.vstack(Xs), np.concatenate(ys), np.concatenate(ps),
                             np.concatenate(gs))
    timing["linear_fit_s"] = time.perf_counter() - t0
    say("oracle-linear fitted")

    # 3. PIPs ----------------------------------------------------------------------------------
    t0 = time.perf_counter()
    pip_cfg = PIPConfig.from_toml(CONFIG)
    exp_subjects = draw_subjects(5, seed)
    exp_recs = []
    for k, (s, v) in enumerate([(s, v) for s in exp_subjects for v in SPEEDS_MPS]):
        if s.subject_id < 3:
            exp_recs.append(simulate_walk(s, SpeedProfile.constant(v), 120.0, RATE_HZ,
                                          seed=seed * 100003 + k))
    pips = {"pip_paper_training": PeriodicInteractionPrimitive(pip_cfg).fit(exp_recs),
            "pip_pool_training": PeriodicInteractionPrimitive(pip_cfg).fit(pool_recs)}
    timing["pip_fit_s"] = time.perf_counter() - t0
    say("PIPs fitted (paper training: 3 subjects x 5 speeds x 120 s; pool training)")

    # 4. unseen subjects ------------------------------------------------------------------------
    t0 = time.perf_counter()
    methods = ["floor_" + k for k in FLOOR_TERMS] + [f"linear_{k}" for k in LAGS]
    methods += [f"linear_history_phase_of_{p}" for p in pips] + list(pips)
    # The time-based playback a commercial controller does, with perfect timing: the pool
    # PIP's population-mean ankle curve at the true phase (no sensor beyond the phase).
    methods.append("playback_true_phase")
    prior_mean, _ = pips["pip_pool_training"].predict_prior(PLAYBACK_POINTS)
    playback_curve = prior_mean[:, pips["pip_pool_training"].channel_names.index("ankle_angle_deg")]
    errs = {m: [] for m in methods}
    phases, truths, subj_of, cond_of = [], [], [], []
    pip_phase_err = {p: [] for p in pips}
    check_recs = 0
    subjects_info = []
    for i in range(n_subjects):
        subj = draw_subject(1000 + seed + i)
        subjects_info.append(subj.to_dict())
        conds = [(f"{v:g} m/s", SpeedProfile.constant(v), test_duration_s) for v in SPEEDS_MPS]
        conds.append((f"ramp {RAMP_MPS[0]:g}->{RAMP_MPS[1]:g} m/s",
                      SpeedProfile.ramp(*RAMP_MPS, 0.0, ramp_duration_s), ramp_duration_s))
        for j, (_cname, prof, dur) in enumerate(conds):
            rseed = 9_000_000 + seed * 10_007 + 10 * i + j
            rec, w, Phi, t = simulate(subj, prof, dur, seed=rseed)
            if check_recs < 2:  # the instrumented loop reproduces simulate_walk exactly
                ref = simulate_walk(subj, prof, dur, RATE_HZ, seed=rseed)
                if not np.array_equal(ref.data, rec.data):
                    raise RuntimeError("instrumented walker differs from simulate_walk")
                check_recs += 1
            terms, ankle_eval, sensor_change = floor_terms(w, Phi, t)
            truth = rec.data[:, ia]
            check["max_ankle_reconstruction_error_deg"] = max(
                check["max_ankle_reconstruction_error_deg"],
                float(np.max(np.abs(ankle_eval - truth))))
            check["max_sensor_change_strict_floor"] = max(
                check["max_sensor_change_strict_floor"], sensor_change)
            m = scored_mask(rec.n_samples, warm=True)
            for k in FLOOR_TERMS:
                errs["floor_" + k].append(terms[k][m])
            x = rec.data[:, obs_idx]
            for name, lags in LAGS.items():
                pred = predict_bins(lin[name], lagged(x, lags), rec.phase_pct)
                errs[f"linear_{name}"].append((pred - truth)[m])
            for pname, model in pips.items():
                r = stream_recording(model, rec, "pip")
                ja = model.channel_names.index("ankle_angle_deg")
                errs[pname].append((r.mean[:, ja] - truth)[m])
                pip_phase_err[pname].append(phase_difference(r.phase_pct, rec.phase_pct)[m])
                pred = predict_bins(lin["history"], lagged(x, LAGS["history"]), r.phase_pct)
                errs[f"linear_history_phase_of_{pname}"].append((pred - truth)[m])
            cell = (rec.phase_pct * (PLAYBACK_POINTS / 100.0)).astype(int) % PLAYBACK_POINTS
            errs["playback_true_phase"].append((playback_curve[cell] - truth)[m])
            phases.append(rec.phase_pct[m])
            truths.append(truth[m])
            subj_of.append(np.full(m.sum(), subj.subject_id))
            cond_of.append(np.full(m.sum(), j))
        say(f"unseen subject {i + 1}/{n_subjects} (seed {1000 + seed + i})")
    timing["unseen_s"] = time.perf_counter() - t0
    cond_names = [c[0] for c in conds]
    phase = np.concatenate(phases)
    sid = np.concatenate(subj_of)
    cid = np.concatenate(cond_of)
    E = {k: np.concatenate(v) for k, v in errs.items()}

    truth_all = np.concatenate(truths)
    results = {k: stats(E[k], phase) for k in methods}
    for k in methods:  # share of the ankle's sample variance (over time and people)
        results[k]["r2" if not k.startswith("floor_") else "variance_share"] = (
            float(1.0 - np.mean(E[k] ** 2) / np.var(truth_all)) if not k.startswith("floor_")
            else float(np.mean(E[k] ** 2) / np.var(truth_all)))
    for k in methods:  # error against the knowable part (ankle minus the strict-floor term)
        if not k.startswith("floor_"):
            results[k]["excess_over_strict_floor"] = stats(E[k] + E["floor_strict"], phase)
    for name in LAGS:
        results[f"linear_{name}"]["fit"] = lin[name][3]
    for p in pips:
        d = np.concatenate(pip_phase_err[p])
        results[p]["phase_rmse_pct"] = float(np.sqrt(np.mean(d**2)))
    per_subject = {str(s): {k: short(E[k][sid == s]) for k in methods} for s in np.unique(sid)}
    per_condition = {c: {k: short(E[k][cid == j]) for k in methods}
                     for j, c in enumerate(cond_names)}
    pool_pop = {k: short(np.concatenate(v)) for k, v in pool_floor.items()}
    rs = np.array([per_subject[s]["floor_strict"]["rmse"] for s in per_subject])
    # No estimator beats the strict floor, and a playback with perfect timing is what the
    # phase alone gives: their ratio bounds how much better than a time-based controller any
    # sensor-based one can be on this walker.
    results["playback_ratio_bound"] = {
        "rmse_playback_over_floor_strict": results["playback_true_phase"]["rmse"]
        / results["floor_strict"]["rmse"],
        "per_subject": {
            sub: per_subject[sub]["playback_true_phase"]["rmse"]
            / per_subject[sub]["floor_strict"]["rmse"] for sub in per_subject
        },
    }
    doc = {
        "question": "lowest ankle-angle error any estimator can reach on unseen walkers; PIP gap",
        "units": "deg",
        "methods": {
            "playback_true_phase": "population-mean ankle curve (pool PIP prior) at the true "
                                   "phase: a time-based playback with perfect timing",
            "playback_ratio_bound": "playback_true_phase RMSE / floor_strict RMSE: the most a "
                                    "sensor-based estimator can beat perfect-timing playback by",
            "floor_residual": "ankle's independent residual r_A (person + stride); no sensor "
                              "depends on it",
            "floor_strict": "r_A + ankle_offset factor (person + stride): independent of all 8 "
                            "sensors (checked), a floor for ANY sensor-based estimator",
            "floor_known_factors": "r_A + every per-stride perturbation: unknown even knowing "
                                   "every person-level shared factor (the brief's definition; "
                                   "partly observable, so not a strict floor)",
            "floor_per_stride": "contribution of all per-stride perturbations",
            "linear_instant": "per true-phase-bin linear regression on the 8 sensors now",
            "linear_history": "same on the 8 sensors now and 0.05/0.1/0.2/0.4 s ago (causal)",
            "linear_window": "same on -0.4..+0.4 s around now (non-causal)",
            "linear_history_phase_of_<pip>": "linear_history with the bin chosen by that "
                                             "PIP's own phase estimate",
            "excess_over_strict_floor": "per estimator: error against ankle minus the "
                                        "strict-floor term (the removable part)",
            "pip_paper_training": "configs/pip.toml trained as pipcosim experiment paper "
                                  "(draw_subjects(5, seed)[:3], 5 speeds x 120 s)",
            "pip_pool_training": "configs/pip.toml trained on the oracle-linear population",
        },
        "ankle_sd_deg_scored_samples": float(np.std(truth_all)),
        "results": results,
        "floor_strict_per_subject_rmse": {"min": float(rs.min()), "median": float(np.median(rs)),
                                          "max": float(rs.max())},
        "floor_population_estimate_training_pool": pool_pop,
        "per_subject": per_subject,
        "per_condition": per_condition,
        "checks": check,
        "protocol": {
            "seed": seed, "n_unseen_subjects": n_subjects,
            "unseen_subjects": "draw_subject(1000 + seed + i)",
            "unseen_conditions": cond_names, "test_duration_s": test_duration_s,
            "ramp_duration_s": ramp_duration_s, "sample_rate_hz": RATE_HZ,
            "scored": f"{WARMUP_S:g} s .. end - {MAX_FUTURE / RATE_HZ:g} s of each recording",
            "sensors": SensorConfig().to_dict(),
            "pool": {"subjects": f"draw_subjects({n_pool}, seed)", "speeds_mps": SPEEDS_MPS,
                     "duration_s": pool_duration_s},
            "linear_fit_bins": N_FIT_BINS, "lags_samples": {k: list(v) for k, v in LAGS.items()},
        },
        "unseen_subjects": subjects_info,
        "timing_s": {**timing, "total_s": time.perf_counter() - t_all},
        "platform": {"python": platform.python_version(), "numpy": np.__version__},
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2))
    if progress:
        print(f"{'method':44s} {'RMSE':>6s} {'MAE':>6s}  RMSE by 10 % phase bin")
        for k in methods:
            r = results[k]
            bins = " ".join(f"{b['rmse']:4.1f}" for b in r["by_phase"])
            print(f"{k:44s} {r['rmse']:6.2f} {r['mae']:6.2f}  {bins}")
        bound = results["playback_ratio_bound"]
        per = sorted(bound["per_subject"].values())
        ratio = bound["rmse_playback_over_floor_strict"]
        print(f"perfect-timing playback / strict floor: {ratio:.2f}"
              f" (per subject {per[0]:.2f}-{per[-1]:.2f}): no sensor-based estimator beats a "
              "time-based playback by more")
    return doc


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("out/ankle_floor.json"), help="JSON path")
    p.add_argument("--subjects", type=int, default=16, help="unseen subjects (default 16)")
    p.add_argument("--seed", type=int, default=0, help="population / recording seed")
    p.add_argument("--pool-subjects", type=int, default=60,
                   help="training population of the oracle-linear fits (default 60)")
    p.add_argument("--pool-duration-s", type=float, default=20.0)
    p.add_argument("--test-duration-s", type=float, default=30.0,
                   help="per constant-speed unseen recording (default 30)")
    p.add_argument("--ramp-duration-s", type=float, default=60.0)
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    if a.subjects < 1 or a.pool_subjects < 3 or a.seed < 0:
        p.error("--subjects >= 1, --pool-subjects >= 3, --seed >= 0")
    run(a.out, a.subjects, a.seed, a.pool_subjects, a.pool_duration_s, a.test_duration_s,
        a.ramp_duration_s, progress=not a.quiet)
    print(f"written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
