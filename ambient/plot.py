"""Plots of simulation results, drawn only from what the system contract gives: a trajectory's
metrics and state layout, a batch's statuses, distances and errors.

With ``ambient.experiments``'s plots, the only modules of ambient that import matplotlib.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from ._files import writing


def plot_trajectory(
    traj,
    metrics: Sequence[str] | None = None,
    *,
    labels: Mapping[str, str] | None = None,
    log: bool = True,
    title: str | None = None,
    axes=None,
):
    """One panel per metric against time.

    **Arguments:** ``traj``, a [``Trajectory``][ambient.Trajectory]; ``metrics``, names to plot
    (default all); ``labels``, axis labels by metric name (default the names themselves);
    ``log``, log-scale error axes; ``title``; ``axes``, a sequence of
    matplotlib axes to draw into (one per metric), else a new figure is made.

    **Returns:** the matplotlib ``Figure``.
    """
    names = list(traj.metrics) if metrics is None else list(metrics)
    labels = {} if labels is None else dict(labels)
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
        ax.set_ylabel(labels.get(name, name))
        ax.grid(True, which="both", alpha=0.3)
    axes[-1].set_xlabel("time $t$")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_states(traj, components: Sequence[str] | None = None, *, title: str | None = None):
    """One panel per component of the state layout, every entry against time, labelled with
    the layout's column names (``R_11``, ..., ``Omega_3``).

    **Arguments:** ``traj``, a [``Trajectory``][ambient.Trajectory]; ``components``, names from
    ``traj.layout`` (default all); ``title``. **Returns:** the ``Figure``.
    """
    names = list(traj.layout.names) if components is None else list(components)
    fig, axes = plt.subplots(
        len(names), 1, sharex=True, figsize=(6.4, 1.9 * len(names) + 0.8), squeeze=False
    )
    for ax, name in zip(axes[:, 0], names, strict=True):
        comp = traj.layout.component(name)
        values = traj.state(name).reshape(len(traj.ts), -1)
        for label, column in zip(comp.columns(), values.T, strict=True):
            ax.plot(traj.ts, column, label=label, lw=1.0)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
        if comp.size <= 9:
            ax.legend(fontsize="x-small", ncol=3, loc="upper right")
    axes[-1, 0].set_xlabel("time $t$")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_final_error(result, *, ax=None):
    """Final error against initial distance, one point per trajectory of a
    [``BatchResult``][ambient.BatchResult], coloured by status, with the convergence threshold.

    The x axis is the initial distance of the state layout's primary component (for a
    rotation, the angle of ``R_ref(t0)^T R(0)``), or the system's distance when the layout has
    none. Failed trajectories (diverged, non_finite, max_steps, left_manifold) are drawn
    on the top edge, one marker per status. **Returns:** the ``Figure``.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6))
    if result.primary is not None:
        name, unit = result.primary
        x = np.asarray(result.initial_distances[name])
        ax.set_xlabel(
            f"initial distance of {name} to the reference" + (f" ({unit})" if unit else "")
        )
    else:
        x = np.asarray(result.initial_distance)
        ax.set_xlabel("initial distance to the reference")
    err = np.asarray(result.final_error, dtype=float)
    finite = np.isfinite(err) & ~result.failed
    top = max(float(np.max(err[finite])) if finite.any() else 1.0, result.threshold) * 10
    for mask, label, style in (
        (result.converged, "converged", dict(marker=".", color="tab:green")),
        (result.not_converged, "not_converged", dict(marker=".", color="tab:orange")),
    ):
        if mask.any():
            ax.semilogy(
                x[mask], np.maximum(err[mask], np.finfo(float).tiny), ls="", label=label, **style
            )
    failures = (
        (result.diverged, "diverged", "x", "tab:red"),
        (result.non_finite, "non_finite", "X", "tab:purple"),
        (result.max_steps, "max_steps", "+", "tab:brown"),
        (result.left_manifold, "left_manifold", "^", "tab:pink"),
    )
    for mask, label, marker, color in failures:  # failed runs on the top edge
        if mask.any():
            ax.semilogy(
                x[mask],
                np.full(int(mask.sum()), top),
                ls="",
                marker=marker,
                color=color,
                label=label,
            )
    ax.axhline(result.threshold, color="k", lw=0.8, ls="--", label="threshold")
    ax.set_ylabel("final error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return ax.figure


def plot_convergence_times(result, *, bins: int = 30, ax=None):
    """Histogram of the convergence times of the converged trajectories of a
    [``BatchResult``][ambient.BatchResult]. **Returns:** the ``Figure``."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6))
    t = np.asarray(result.t_converged)[result.converged]
    ts = np.asarray(result.ts)
    ax.hist(t, bins=bins, range=(float(ts[0]), float(ts[-1])), color="tab:blue")
    ax.set_xlabel("convergence time $t$")
    ax.set_ylabel("trajectories")
    ax.grid(True, alpha=0.3)
    return ax.figure


def plot_verification(report, *, bins: int = 30, title: str | None = None):
    """The two plots of a [``VerificationReport``][ambient.VerificationReport] side by side: final
    error against initial angle, and the convergence-time histogram. **Returns:** the
    ``Figure``."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
    plot_final_error(report.result, ax=ax1)
    plot_convergence_times(report.result, bins=bins, ax=ax2)
    lo, hi = report.interval
    ax2.set_title(
        f"{report.n_converged}/{report.n} converged, {100 * report.confidence:g}% CI "
        f"[{lo:.3f}, {hi:.3f}]",
        fontsize="medium",
    )
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig, path) -> None:
    """Save and close a figure (closed also when it cannot be saved).

    **Raises:** [``OutputPathError``][ambient.OutputPathError] when ``path`` cannot be written
    (its directory missing, a directory in its place, read-only)."""
    try:
        with writing(path, "figure"):
            fig.savefig(path, dpi=150)
    finally:
        plt.close(fig)


def plot_tuning(results, *, ax=None, title: str | None = None):
    """The Monte-Carlo cost against the optimizer step of [``ambient.tune``][].

    **Arguments:** ``results``, a [``TuneResult``][ambient.TuneResult] or a mapping from a label to
    one (several runs in one panel); ``ax``, an axes to draw into; ``title``. Each run's best
    step is marked. Steps whose closed loop failed (``nan``) leave gaps. **Returns:** the
    ``Figure``.
    """
    runs = results if isinstance(results, dict) else {"cost": results}
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6))
    for label, res in runs.items():
        losses = np.asarray(res.losses, dtype=float)
        (line,) = ax.plot(np.arange(losses.size), losses, label=label)
        ax.plot([res.best_step], [losses[res.best_step]], "o", color=line.get_color(), ms=4)
    ax.set_xlabel("optimizer step")
    ax.set_ylabel("mean cost on the training sample")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    if title:
        ax.set_title(title)
    ax.figure.tight_layout()
    return ax.figure
