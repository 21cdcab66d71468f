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
            # Exact zeros (e.g. an initial error of 0) have no place on a log axis.
            ax.semilogy(traj.ts, np.where(y > 0, y, np.nan))
        else:
            ax.plot(traj.ts, y)
        ax.set_ylabel(_LABELS.get(name, name))
        ax.grid(True, which="both", alpha=0.3)
    axes[-1].set_xlabel("time $t$")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_drift_comparison(runs, *, dt: float | None = None):
    """Drift ``||R^T R - I||`` against time for several constraint gains.

    **Arguments:** ``runs``, a mapping from ``k_e`` to a :class:`~ambient.Trajectory` with a
    ``"drift"`` metric; ``dt``, the fixed step, for the title. **Returns:** the ``Figure``.
    """
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for k_e, traj in sorted(runs.items(), reverse=True):
        d = np.maximum(np.asarray(traj.metrics["drift"]), np.finfo(float).tiny)
        ax.semilogy(traj.ts, d, label=f"$k_e = {k_e:g}$")
    ax.set_xlabel("time $t$")
    ax.set_ylabel(r"$\|R^T R - I\|$")
    step = f", RK4 with $dt = {dt:g}$" if dt is not None else ""
    ax.set_title(f"Drift off SO(3): torque-free body{step}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def save(fig, path) -> None:
    """Save and close a figure."""
    fig.savefig(path, dpi=150)
    plt.close(fig)
