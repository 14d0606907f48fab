"""``pipcosim run --plot``: the recorded signals of one run over time, as a PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

MAX_PANELS = 16
"""More recorded signals than this: the first ones are drawn and the title says how many."""


def plot_run(result: Any, path: Path | str) -> Path:
    """Draw a run: first each tracking metric (actual over reference, from its start time),
    then one panel per recorded signal, all over the same time axis.

    Parameters
    ----------
    result : cosim.master.RunResult
        ``time_s`` shape (n_rows,), ``values`` shape (n_rows, n_signals).
    path : Path or str
        The PNG to write.

    Returns
    -------
    Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    t = result.time_s
    tracking = [(name, m) for name, m in result.metrics.get("metrics", {}).items()
                if m.get("kind") == "tracking"]
    signals = list(result.signals)
    shown = signals[:max(0, MAX_PANELS - len(tracking))]
    n = len(tracking) + len(shown)
    fig, axes = plt.subplots(max(n, 1), 1, figsize=(10, 1.6 + 1.5 * max(n, 1)), sharex=True,
                             squeeze=False)
    axes = axes[:, 0]
    for ax, (name, m) in zip(axes, tracking, strict=False):
        ax.plot(t, result[m["reference"]], color="0.3", lw=1.0, label=m["reference"])
        ax.plot(t, result[m["actual"]], color="C0", lw=1.0, label=m["actual"])
        rmse = m.get("rmse")
        title = f"{name}: RMSE {rmse:.3g}" if isinstance(rmse, (int, float)) else name
        ax.set_title(title, fontsize=9, loc="left")
        ax.legend(fontsize=7, loc="upper right")
    for ax, s in zip(axes[len(tracking):], shown, strict=False):
        y = result[s]
        ax.plot(t, y, lw=0.9, drawstyle="steps-post" if _is_discrete(y) else "default")
        ax.set_ylabel(s, fontsize=7, rotation=0, ha="right", va="center")
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time (s)")
    system = result.metrics.get("system") or "system"
    more = f"; {len(signals) - len(shown)} more signals in results.csv" if len(shown) < len(
        signals) else ""
    fig.suptitle(f"{Path(system).name}: {t[-1]:g} s{more}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _is_discrete(y: np.ndarray) -> bool:
    """Integer-valued signals (counters, status words, Booleans) are drawn as steps."""
    finite = y[np.isfinite(y)]
    return finite.size > 0 and bool(np.all(finite == np.round(finite)))
