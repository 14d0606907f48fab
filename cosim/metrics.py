"""Metrics of a run: FMU call timing, real-time factor, tracking error and end-to-end latency."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosim.errors import CosimValueError
from cosim.system import LatencyMetric, MetricConfig, TrackingMetric


def timing_stats_us(durations_ns: np.ndarray) -> dict[str, float | int]:
    """Mean, median, 99th percentile and maximum of call durations, in microseconds.

    Parameters
    ----------
    durations_ns : ndarray, shape (n_calls,)
        Durations in nanoseconds.
    """
    d = np.asarray(durations_ns, dtype=float) / 1e3
    if d.size == 0:
        return {"n_calls": 0, "mean_us": float("nan"), "p50_us": float("nan"),
                "p99_us": float("nan"), "max_us": float("nan")}
    return {
        "n_calls": int(d.size),
        "mean_us": float(d.mean()),
        "p50_us": float(np.percentile(d, 50)),
        "p99_us": float(np.percentile(d, 99)),
        "max_us": float(d.max()),
    }


def tracking_error(time_s: np.ndarray, actual: np.ndarray, reference: np.ndarray,
                   start_s: float = 0.0) -> dict[str, float | int]:
    """RMSE, MAE and maximum absolute error of ``actual`` against ``reference``.

    Rows before ``start_s`` (warm-up) and rows where either value is NaN are skipped.

    Parameters
    ----------
    time_s, actual, reference : ndarray, shape (n_rows,)
    start_s : float
        First time included.
    """
    t = np.asarray(time_s, dtype=float)
    e = np.asarray(actual, dtype=float) - np.asarray(reference, dtype=float)
    keep = (t >= start_s - 1e-12) & np.isfinite(e)
    e = e[keep]
    if e.size == 0:
        return {"rmse": float("nan"), "mae": float("nan"), "max": float("nan"), "n": 0}
    return {
        "rmse": float(np.sqrt(np.mean(e * e))),
        "mae": float(np.mean(np.abs(e))),
        "max": float(np.max(np.abs(e))),
        "n": int(e.size),
    }


def _first_change(x: np.ndarray, i0: int, threshold: float) -> int | None:
    base = x[i0]
    changed = np.flatnonzero(np.abs(x[i0:] - base) > threshold)
    return int(changed[0]) + i0 if changed.size else None


def step_latency(time_s: np.ndarray, input_: np.ndarray, output: np.ndarray,
                 threshold: float = 1e-9, start_s: float = 0.0) -> dict[str, Any]:
    """End-to-end latency: first change of ``input_`` to the first response of ``output``.

    A change is a departure by more than ``threshold`` from the value at ``start_s``; the
    response is searched from the input's change on.

    Parameters
    ----------
    time_s, input_, output : ndarray, shape (n_rows,)
    threshold : float
    start_s : float

    Returns
    -------
    dict
        ``latency_s`` (None if either signal never changes), ``input_change_s``,
        ``output_change_s``, ``latency_rows`` (difference in recorded rows).
    """
    t = np.asarray(time_s, dtype=float)
    u = np.asarray(input_, dtype=float)
    y = np.asarray(output, dtype=float)
    start = np.flatnonzero(t >= start_s - 1e-12)
    out: dict[str, Any] = {"latency_s": None, "input_change_s": None, "output_change_s": None,
                           "latency_rows": None}
    if start.size == 0:
        return out
    i0 = int(start[0])
    iu = _first_change(u, i0, threshold)
    if iu is None:
        return out
    out["input_change_s"] = float(t[iu])
    base_y = y[i0]
    later = np.flatnonzero(np.abs(y[iu:] - base_y) > threshold)
    if later.size == 0:
        return out
    iy = int(later[0]) + iu
    out["output_change_s"] = float(t[iy])
    out["latency_s"] = float(round(t[iy] - t[iu], 12))
    out["latency_rows"] = iy - iu
    return out


def configured_metrics(metrics: Sequence[MetricConfig], time_s: np.ndarray,
                       columns: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Evaluate the ``[metrics.*]`` of a system on recorded columns.

    Parameters
    ----------
    metrics : sequence of TrackingMetric | LatencyMetric
    time_s : ndarray, shape (n_rows,)
    columns : mapping of signal name to ndarray, shape (n_rows,)
    """
    result: dict[str, dict[str, Any]] = {}
    for m in metrics:
        missing = [s for s in m.signals if s not in columns]
        if missing:
            raise CosimValueError(f"metrics.{m.name}: signals {missing} were not recorded")
        if isinstance(m, TrackingMetric):
            result[m.name] = {"kind": "tracking", "actual": m.actual, "reference": m.reference,
                              **tracking_error(time_s, columns[m.actual], columns[m.reference],
                                               m.start_s)}
        elif isinstance(m, LatencyMetric):
            result[m.name] = {"kind": "latency", "input": m.input, "output": m.output,
                              **step_latency(time_s, columns[m.input], columns[m.output],
                                             m.threshold, m.start_s)}
        else:  # pragma: no cover - parse_system only makes the two kinds
            raise CosimValueError(f"metrics.{m.name}: unknown metric type {type(m).__name__}")
    return result
