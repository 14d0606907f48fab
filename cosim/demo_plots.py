"""PNGs of ``pipcosim demo``: ankle tracking (cf. Fig. 6 of the paper), phase and commands."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

_COLORS = {"pip": "C0", "baseline": "C1"}


def _windows(t: np.ndarray, duration_s: float, width_s: float = 4.0
             ) -> list[tuple[str, float, float]]:
    """A few strides right after the warm-up and at the end of the run."""
    t_end = float(t[-1])
    width = min(width_s, max(1.0, (t_end - 2.0) / 2))
    a0 = min(3.0, max(0.0, t_end - 2 * width))
    return [("start", a0, a0 + width), ("end", t_end - width, t_end)]


def _speed_at(t: float, ramp: tuple[float, float], duration_s: float) -> float:
    return ramp[0] + (ramp[1] - ramp[0]) * min(max(t / duration_s, 0.0), 1.0)


def plot_all(out_dir: Path, results: Mapping[str, Any], ramp_mps: tuple[float, float],
             duration_s: float) -> dict[str, Path]:
    """Write ``ankle_tracking.png``, ``phase.png``, ``commands.png``; returns key -> path.

    ``results`` maps controller name -> :class:`cosim.master.RunResult`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    names = list(results)
    t = next(iter(results.values())).time_s
    wins = _windows(t, duration_s)
    paths: dict[str, Path] = {}

    # ankle angle vs natural, start and end of the ramp
    fig, axs = plt.subplots(len(names), 2, figsize=(13, 3.2 * len(names)), squeeze=False,
                            sharey=True)
    for i, name in enumerate(names):
        r = results[name]
        for j, (label, a, b) in enumerate(wins):
            ax = axs[i, j]
            m = (r.time_s >= a) & (r.time_s <= b)
            ax.plot(r.time_s[m], r["gait.ankle_angle_deg"][m], color="k", lw=1.6,
                    label="natural (subject)")
            ax.plot(r.time_s[m], r["plant.ankle_angle_deg"][m], color=_COLORS.get(name, "C2"),
                    lw=1.3, label=f"prosthesis ({name})")
            e = r["plant.ankle_angle_deg"][m] - r["gait.ankle_angle_deg"][m]
            rmse = float(np.sqrt(np.nanmean(e * e)))
            v0, v1 = _speed_at(a, ramp_mps, duration_s), _speed_at(b, ramp_mps, duration_s)
            ax.set_title(f"{name}, {label} of ramp ({v0:.2f}-{v1:.2f} m/s), "
                         f"RMSE {rmse:.2f} deg", fontsize=9)
            ax.set_xlabel("time (s)")
            if j == 0:
                ax.set_ylabel("ankle angle (deg)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    paths["ankle"] = out_dir / "ankle_tracking.png"
    fig.savefig(paths["ankle"], dpi=90)
    plt.close(fig)

    # phase: controller vs true
    fig, axs = plt.subplots(1, 2, figsize=(13, 3.5), squeeze=False)
    for j, (label, a, b) in enumerate(wins):
        ax = axs[0, j]
        r0 = results[names[0]]
        m = (r0.time_s >= a) & (r0.time_s <= b)
        ax.plot(r0.time_s[m], r0["gait.phase_pct"][m], color="k", lw=1.6, label="true")
        for name in names:
            r = results[name]
            ax.plot(r.time_s[m], r["controller.phase_pct"][m], color=_COLORS.get(name, "C2"),
                    lw=1.1, label=f"{name} controller")
        ax.set_title(f"gait phase, {label} of ramp", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("phase (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    paths["phase"] = out_dir / "phase.png"
    fig.savefig(paths["phase"], dpi=90)
    plt.close(fig)

    # commands
    fig, axs = plt.subplots(1, 2, figsize=(13, 3.5), squeeze=False, sharey=True)
    for j, (label, a, b) in enumerate(wins):
        ax = axs[0, j]
        r0 = results[names[0]]
        m = (r0.time_s >= a) & (r0.time_s <= b)
        ax.plot(r0.time_s[m], r0["gait.ankle_angle_deg"][m], color="k", lw=1.6,
                label="natural (subject)")
        for name in names:
            r = results[name]
            c = _COLORS.get(name, "C2")
            if "controller.ankle_angle_deg_est" in r.signals and \
                    "controller.ankle_angle_deg_sd" in r.signals:
                mu = r["controller.ankle_angle_deg_est"][m]
                sd = r["controller.ankle_angle_deg_sd"][m]
                ax.fill_between(r.time_s[m], mu - 2 * sd, mu + 2 * sd, color=c, alpha=0.15,
                                label=f"{name} posterior +-2 SD")
            ax.plot(r.time_s[m], r["controller.ankle_angle_cmd_deg"][m], color=c, lw=1.1,
                    label=f"{name} command")
        ax.set_title(f"ankle command, {label} of ramp", fontsize=9)
        ax.set_xlabel("time (s)")
        if j == 0:
            ax.set_ylabel("ankle angle (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    paths["commands"] = out_dir / "commands.png"
    fig.savefig(paths["commands"], dpi=90)
    plt.close(fig)
    return paths
