"""Stream recordings sample by sample through an online method and score it."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pip_model.baselines import ProMPDTWBaseline
from pip_model.errors import PIPValueError
from pip_model.io import Recording
from pip_model.online import Status
from pip_model.phase import phase_difference
from pip_model.primitive import PeriodicInteractionPrimitive

METHODS = ("pip", "promp")


@dataclass
class StreamResult:
    """Per-sample outputs of one method on one recording.

    Attributes
    ----------
    phase_pct : ndarray, shape (n_samples,)
    mean, sd : ndarray, shape (n_samples, n_channels)
    step_ns : ndarray of int, shape (n_samples,)
        Wall time of each step.
    truth : ndarray, shape (n_samples, n_channels)
        Recorded values of the model's channels (NaN where missing).
    true_phase_pct : ndarray, shape (n_samples,) or None
    status : ndarray of int, shape (n_samples,) or None
        The PIP estimator's :class:`pip_model.online.Status` bits of each step (None for
        the baseline, which has none).
    lookahead_mean, lookahead_sd : ndarray, shape (n_samples, n_channels), or None
        The PIP's prediction ``lookahead_s`` ahead (its ``estimator_options``; None for the
        baseline).
    """

    phase_pct: np.ndarray
    mean: np.ndarray
    sd: np.ndarray
    step_ns: np.ndarray
    truth: np.ndarray
    true_phase_pct: np.ndarray | None
    status: np.ndarray | None = None
    lookahead_mean: np.ndarray | None = None
    lookahead_sd: np.ndarray | None = None


def stream_recording(
    model: PeriodicInteractionPrimitive,
    recording: Recording,
    method: str = "pip",
    observed_mask: np.ndarray | None = None,
    estimator_options: dict | None = None,
) -> StreamResult:
    """Run one method over a recording, one sample at a time.

    Parameters
    ----------
    model : PeriodicInteractionPrimitive
    recording : Recording
        Must contain every observed channel; latent ones are scored where present.
    method : {"pip", "promp"}
    observed_mask : ndarray of bool, shape (n_observed,), optional
        False marks a failed sensor (fed as NaN throughout).
    estimator_options : dict, optional
        Extra keyword arguments of ``start_estimator``.
    """
    if method not in METHODS:
        raise PIPValueError(f"method: expected one of {METHODS}, got {method!r}")
    x = recording.select(model.observed_names)
    if observed_mask is not None:
        mask = np.asarray(observed_mask, dtype=bool)
        if mask.shape != (x.shape[1],):
            raise PIPValueError(f"observed_mask: expected shape ({x.shape[1]},), got {mask.shape}")
        x[:, ~mask] = np.nan
    truth = np.full((recording.n_samples, model.n_channels), np.nan)
    for j, name in enumerate(model.channel_names):
        if name in recording.channel_names:
            truth[:, j] = recording.channel(name)
    n = x.shape[0]
    phase = np.empty(n)
    mean = np.empty((n, model.n_channels))
    sd = np.empty((n, model.n_channels))
    step_ns = np.empty(n, dtype=np.int64)
    dt = 1.0 / recording.sample_rate_hz
    clock = time.perf_counter_ns
    status = ahead = ahead_sd = None
    if method == "pip":
        status = np.empty(n, dtype=np.int64)
        ahead, ahead_sd = np.empty_like(mean), np.empty_like(sd)
        est = model.start_estimator(sample_period_s=dt, **(estimator_options or {}))
        for i in range(n):
            t0 = clock()
            r = est.step(x[i])
            step_ns[i] = clock() - t0
            phase[i], mean[i], sd[i], status[i] = r.phase_pct, r.mean, r.sd, r.status
            ahead[i], ahead_sd[i] = r.lookahead_mean, r.lookahead_sd
    else:
        base = ProMPDTWBaseline(model)
        events = recording.gait_event
        for i in range(n):
            strike = None if events is None else bool(events[i])
            t0 = clock()
            r = base.step(x[i], heel_strike=strike)
            step_ns[i] = clock() - t0
            phase[i], mean[i], sd[i] = r.phase_pct, r.mean, r.sd
    return StreamResult(phase, mean, sd, step_ns, truth, recording.phase_pct, status, ahead,
                        ahead_sd)


def score(
    results: list[StreamResult],
    channel_names: tuple[str, ...],
    warmup_s: float = 0.0,
    sample_rate_hz: float | None = None,
) -> dict:
    """MAE per channel, phase RMSE, status shares and step timing over streamed recordings.

    ``status_share`` (when every result has status bits, i.e. the PIP's): the share of the
    scored samples on which each :class:`pip_model.online.Status` bit was set, by name.

    Parameters
    ----------
    results : list of StreamResult
    channel_names : tuple of str, length n_channels
    warmup_s : float
        Leading time of each recording left out of the errors (not of the timing).
    sample_rate_hz : float, optional
        Needed when ``warmup_s > 0``.
    """
    skip = int(round(warmup_s * sample_rate_hz)) if warmup_s and sample_rate_hz else 0
    err = np.vstack([np.abs(r.mean - r.truth)[skip:] for r in results])
    sds = np.vstack([r.sd[skip:] for r in results])
    mae = {
        n: float(np.nanmean(err[:, j]))
        for j, n in enumerate(channel_names)
        if np.isfinite(err[:, j]).any()
    }
    mean_sd = {n: float(np.mean(sds[:, j])) for j, n in enumerate(channel_names)}
    out = {"mae": mae, "mean_sd": mean_sd}
    with_phase = [r for r in results if r.true_phase_pct is not None]
    if with_phase:
        d = np.concatenate(
            [phase_difference(r.phase_pct, r.true_phase_pct)[skip:] for r in with_phase]
        )
        out["phase_rmse_pct"] = float(np.sqrt(np.mean(d**2)))
    if results and all(r.status is not None for r in results):
        bits = np.concatenate([r.status[skip:] for r in results])
        out["status_share"] = {
            flag.name: float(np.mean((bits & int(flag)) != 0)) for flag in Status if int(flag)
        }
    us = np.concatenate([r.step_ns for r in results]) / 1e3
    out["step_us"] = {
        "mean": float(us.mean()),
        "p50": float(np.percentile(us, 50)),
        "p99": float(np.percentile(us, 99)),
        "n": int(us.size),
    }
    return out
