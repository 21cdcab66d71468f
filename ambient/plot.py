"""Plots of simulation results. The only module of ambient that imports matplotlib."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

_LABELS = {
    "err_R": r"$\|R - R_0(t)\|$",
    "err_Omega": r"$\|\Omega - \Omega_0(t)\|$",
    "drift": r"$\|R^T R - I\|$",
}


def plot_trajectory(
    traj,
    metrics: Sequence[str] | None = None,
    *,
    log: bool = True,
    title: str | None = None,
    axes=None,
):
    """One panel per metric against time.

    **Arguments:** ``traj``, a :class:`~ambient.Trajectory`; ``metrics``, names to plot
    (default all); ``log``, log-scale error axes; ``title``; ``axes``, a sequence of
    matplotlib axes to draw into (one per metric), else a new figure is made.

    **Returns:** the matplotlib ``Figure``.
    """
    names = list(traj.metrics) if metrics is None else list(metrics)
    if axes is None:
        fig, axes = plt.subplots(
            len(names), 1, sharex=True, figsize=(6.4, 1.9 * len(names) + 0.8), squeeze=False
        )
        axes = axes[:, 0]
    else:
        fig = axes[0].figure
    for ax, name in zip(axes, names, strict=True):
        y = np.asarray(traj.metrics[name])
        if log:
            ax.semilogy(traj.ts, np.maximum(y, np.finfo(float).tiny))
        else:
            ax.plot(traj.ts, y)
        ax.set_ylabel(_LABELS.get(name, name))
        ax.grid(True, which="both", alpha=0.3)
    axes[-1].set_xlabel("time $t$")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig, path) -> None:
    """Save and close a figure."""
    fig.savefig(path, dpi=150)
    plt.close(fig)
