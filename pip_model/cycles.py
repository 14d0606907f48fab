"""Recordings -> gait cycles: heel-strike events, segmentation, rejection of malformed cycles."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from pip_model.checks import check_name, check_number
from pip_model.errors import PIPValueError
from pip_model.io import Recording


@dataclass(frozen=True)
class CycleConfig:
    """How recordings are cut into gait cycles.

    Parameters
    ----------
    event_channel : str
        Channel used to detect heel strikes when a recording has no ``gait_event`` column
        (a rising crossing of ``event_threshold_fraction`` of its range); when observed, the
        phase tracker's heel strikes too. Set to anything but the default, it must be a
        channel of the config.
    event_threshold_fraction : float
        Threshold between the channel's 5th and 95th percentile, in (0, 1).
    min_duration_s, max_duration_s : float
        Cycles outside this duration are rejected.
    max_missing_fraction : float
        A cycle with more missing (NaN) samples than this, in any used channel, is rejected.
    max_gap_factor : float
        A cycle with a time gap larger than this times the median sample period is rejected.
    """

    event_channel: str = "heel_pressure_mbar"
    event_threshold_fraction: float = 0.3
    min_duration_s: float = 0.5
    max_duration_s: float = 3.0
    max_missing_fraction: float = 0.05
    max_gap_factor: float = 3.0

    def __post_init__(self) -> None:
        check_name("event_channel", self.event_channel)
        check_number("event_threshold_fraction", self.event_threshold_fraction, 0.0, 1.0,
                     low_open=True, high_open=True)
        check_number("min_duration_s", self.min_duration_s, 0.0, low_open=True, unit="s")
        check_number("max_duration_s", self.max_duration_s, 0.0, low_open=True, unit="s")
        if not self.min_duration_s < self.max_duration_s:
            raise PIPValueError(
                f"min_duration_s/max_duration_s: expected 0 < min < max, got "
                f"{self.min_duration_s!r}, {self.max_duration_s!r}"
            )
        check_number("max_missing_fraction", self.max_missing_fraction, 0.0, 1.0,
                     high_open=True)
        check_number("max_gap_factor", self.max_gap_factor, 1.0, low_open=True)


@dataclass(frozen=True)
class Cycle:
    """One gait cycle, heel strike to the next heel strike (exclusive).

    Attributes
    ----------
    time_s : ndarray, shape (n_samples,)
        Times relative to the cycle's heel strike.
    values : ndarray, shape (n_samples, n_channels)
    true_phase_pct : ndarray, shape (n_samples,) or None
    duration_s : float
        Heel strike to next heel strike.
    source : str
    group : hashable or None
        The person the cycle's recording belongs to (for between-person statistics); None
        when unknown.
    """

    time_s: np.ndarray
    values: np.ndarray
    true_phase_pct: np.ndarray | None
    duration_s: float
    source: str = ""
    group: object = None


@dataclass
class CycleSet:
    """Cycles kept and a count of rejected ones by reason."""

    cycles: list[Cycle] = field(default_factory=list)
    rejected: Counter = field(default_factory=Counter)

    @property
    def n_rejected(self) -> int:
        """Total number of rejected cycles."""
        return int(sum(self.rejected.values()))


def detect_heel_strikes(signal: np.ndarray, threshold_fraction: float = 0.3) -> np.ndarray:
    """Indices of rising threshold crossings (heel strikes) of a loading signal.

    Parameters
    ----------
    signal : ndarray, shape (n_samples,)
        E.g. heel pressure; NaN samples never trigger.
    threshold_fraction : float
        Threshold between the 5th and 95th percentile of the finite samples.

    Returns
    -------
    ndarray of int, shape (n_events,)
    """
    x = np.asarray(signal, dtype=float)
    finite = np.isfinite(x)
    if finite.sum() < 3:
        return np.zeros(0, dtype=int)
    lo, hi = np.percentile(x[finite], [5, 95])
    thr = lo + threshold_fraction * (hi - lo)
    above = np.where(finite, x > thr, False)
    rising = np.flatnonzero(above[1:] & ~above[:-1]) + 1
    return rising


def segment_recording(
    recording: Recording, channels: tuple[str, ...], config: CycleConfig, out: CycleSet,
    group: object = None,
) -> CycleSet:
    """Cut one recording into cycles of the given channels, appending to ``out``.

    ``group`` labels the person the recording belongs to (kept on each cycle).
    """
    values = recording.select(channels)
    if recording.gait_event is not None and recording.gait_event.any():
        events = np.flatnonzero(recording.gait_event == 1)
    else:
        events = detect_heel_strikes(
            recording.channel(config.event_channel), config.event_threshold_fraction
        )
    if len(events) < 2:
        out.rejected["fewer than two heel strikes in recording"] += 1
        return out
    dt_median = float(np.median(np.diff(recording.time_s)))
    for start, stop in zip(events[:-1], events[1:], strict=True):
        t = recording.time_s[start:stop]
        duration = float(recording.time_s[stop] - recording.time_s[start])
        if duration < config.min_duration_s:
            out.rejected["too short"] += 1
            continue
        if duration > config.max_duration_s:
            out.rejected["too long"] += 1
            continue
        if len(t) > 1 and np.max(np.diff(t)) > config.max_gap_factor * dt_median:
            out.rejected["time gap"] += 1
            continue
        seg = values[start:stop]
        if np.any(np.mean(~np.isfinite(seg), axis=0) > config.max_missing_fraction):
            out.rejected["too many missing samples"] += 1
            continue
        phase = None if recording.phase_pct is None else recording.phase_pct[start:stop].copy()
        out.cycles.append(
            Cycle(
                time_s=t - t[0],
                values=seg,
                true_phase_pct=phase,
                duration_s=duration,
                source=recording.source,
                group=group,
            )
        )
    return out


def segment_recordings(
    recordings: list[Recording], channels: tuple[str, ...], config: CycleConfig,
    groups: list | None = None,
) -> CycleSet:
    """Cut every recording into cycles; malformed cycles are counted, never raised.

    ``groups`` (one label per recording, optional) says which person each recording is of.
    """
    out = CycleSet()
    if groups is None:
        groups = [None] * len(recordings)
    for rec, group in zip(recordings, groups, strict=True):
        segment_recording(rec, channels, config, out, group)
    return out
