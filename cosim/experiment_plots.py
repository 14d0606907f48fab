"""Figures of ``pipcosim experiment paper`` (PNG, matplotlib Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _stride_window(rec, warmup_s: float, n_strides: int) -> tuple[int, int]:
    """Sample range of ``n_strides`` strides starting at the first heel strike after warm-up."""
    hs = np.flatnonzero(rec.gait_event == 1)
    after = hs[rec.time_s[hs] >= rec.time_s[0] + warmup_s]
    if after.size >= n_strides + 1:
        return int(after[0]), int(after[n_strides])
    if after.size:
        return int(after[0]), rec.n_samples
    return 0, rec.n_samples


def plot_phase_manifold(path, lookup, angle, velocity, phase_pct, angle_name, velocity_name,
                        max_points: int = 6000, seed: int = 0) -> Path:
    """Lookup table as an image, training samples on top coloured by aligned phase."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 6))
    extent = [lookup.lower_[0], lookup.upper_[0], lookup.lower_[1], lookup.upper_[1]]
    im = ax.imshow(lookup.table_pct_.T, origin="lower", extent=extent, aspect="auto",
                   cmap="twilight", vmin=0, vmax=100, alpha=0.45, interpolation="nearest")
    m = np.isfinite(angle) & np.isfinite(velocity) & np.isfinite(phase_pct)
    idx = np.flatnonzero(m)
    if idx.size > max_points:
        idx = np.sort(np.random.default_rng(seed).choice(idx, max_points, replace=False))
    ax.scatter(angle[idx], velocity[idx], c=phase_pct[idx], s=3, cmap="twilight", vmin=0,
               vmax=100, linewidths=0)
    fig.colorbar(im, ax=ax, label="phase (% of cycle)")
    ax.set_xlabel(angle_name)
    ax.set_ylabel(velocity_name)
    ax.set_title(f"phase manifold: {idx.size} aligned training samples over the "
                 f"{lookup.n_angle}x{lookup.n_velocity} lookup table")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_prediction_bands(path, rec, stream, channel_names, channels, warmup_s: float,
                          n_strides: int = 4, title: str = "") -> Path:
    """Predicted mean +- 2 SD vs ground truth over a few strides."""
    plt = _plt()
    a, b = _stride_window(rec, warmup_s, n_strides)
    t = rec.time_s[a:b]
    fig, axs = plt.subplots(len(channels), 1, figsize=(10, 3 * len(channels)), sharex=True)
    for ax, c in zip(np.atleast_1d(axs), channels, strict=True):
        j = channel_names.index(c)
        mu, sd = stream.mean[a:b, j], stream.sd[a:b, j]
        ax.fill_between(t, mu - 2 * sd, mu + 2 * sd, color="C0", alpha=0.25,
                        label="PIP mean +- 2 SD")
        ax.plot(t, mu, color="C0", lw=1.2)
        ax.plot(t, stream.truth[a:b, j], color="k", lw=1.0, label="truth")
        ax.set_ylabel(c)
        ax.legend(fontsize=8, loc="upper right")
    np.atleast_1d(axs)[-1].set_xlabel("time (s)")
    fig.suptitle(f"prediction bands, {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def _break_wraps(phase: np.ndarray) -> np.ndarray:
    """NaN where the phase wraps 100 -> 0, so that plots draw no vertical jump."""
    y = np.asarray(phase, dtype=float).copy()
    if y.size > 1:
        y[1:][np.abs(np.diff(y)) > 50.0] = np.nan
    return y


def plot_phase_over_time(path, rec, pip_stream, dtw_stream, warmup_s: float,
                         n_strides: int = 4, title: str = "") -> Path:
    """PIP vs DTW vs true phase over a few strides (inside the baseline's window)."""
    plt = _plt()
    n_dtw = dtw_stream.phase_pct.size
    a, b = _stride_window(rec, warmup_s, n_strides)
    b = min(b, n_dtw)
    if b <= a:
        a, b = 0, n_dtw
    t = rec.time_s[a:b]
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(t, _break_wraps(rec.phase_pct[a:b]), color="k", lw=2, label="true")
    ax.plot(t, _break_wraps(pip_stream.phase_pct[a:b]), color="C0", lw=1.2, label="PIP lookup")
    ax.plot(t, _break_wraps(dtw_stream.phase_pct[a:b]), color="C3", lw=1.2, ls="--",
            label="DTW (baseline)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("phase (% of cycle)")
    ax.set_title(f"phase over time, {title}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_degradation(path, degradation: list[dict]) -> Path:
    """Ankle-angle MAE and mean predicted SD vs number of failed sensors."""
    plt = _plt()
    k = [d["n_failed"] for d in degradation]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(k, [d["ankle_mae_deg"] for d in degradation], "o-", label="ankle angle MAE")
    ax.plot(k, [d["ankle_mean_sd_deg"] for d in degradation], "s--", label="mean predicted SD")
    labels = ["none"] + [d["failed"][-1].rsplit("_", 1)[0] for d in degradation[1:]]
    ax.set_xticks(k)
    ax.set_xticklabels([f"{i}\n{lab}" for i, lab in zip(k, labels, strict=True)], fontsize=8)
    ax.set_xlabel("number of failed sensors (last one failed)")
    ax.set_ylabel("deg")
    ax.set_title("graceful degradation (test subjects)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
