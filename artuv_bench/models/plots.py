"""Loss curves of a training run folder (``log.csv`` and ``val.csv``), for both reference models."""
from __future__ import annotations

from pathlib import Path


def training_curves(run: Path, panels: list[tuple[str, str, bool]], shape: tuple[int, int],
                    figsize: tuple[float, float], title: str, legend_size: int = 8) -> Path:
    """``run/loss_curves.png``: one panel per ``(column, title, log_scale)``, the training column as a
    rolling mean (window: a fiftieth of the steps), the validation column as points, and a validation
    ``init_<column>`` (the initialisation's value) as a dashed line where ``val.csv`` has one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    log = pd.read_csv(run / "log.csv")
    val = pd.read_csv(run / "val.csv") if (run / "val.csv").stat().st_size > 0 else None
    fig, axes = plt.subplots(*shape, figsize=figsize)
    w = max(1, len(log) // 50)
    for ax, (t, name, log_scale) in zip(axes.flat, panels):
        ax.plot(log["step"], log[t].rolling(w, min_periods=1).mean(), label=f"train (mean of {w})", lw=1)
        if val is not None and len(val) and t in val:
            ax.plot(val["step"], val[t], "o-", ms=3, label="validation")
            if f"init_{t}" in val:
                ax.axhline(val[f"init_{t}"].iloc[-1], color="gray", ls="--", lw=1, label="validation, Q_i (init)")
        ax.set_title(name)
        ax.set_xlabel("step")
        if log_scale:
            ax.set_yscale("log")
    axes.flat[0].legend(fontsize=legend_size)
    fig.suptitle(title)
    fig.tight_layout()
    path = run / "loss_curves.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
