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

    **Arguments:** ``traj``, a [``Trajectory``][ambient.Trajectory]; ``metrics``, names to plot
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


def plot_drift_comparison(runs, *, dt: float | None = None):
    """Drift ``||R^T R - I||`` against time for several constraint gains.

    **Arguments:** ``runs``, a mapping from ``k_e`` to a [``Trajectory``][ambient.Trajectory] with
    a ``"drift"`` metric; ``dt``, the fixed step, for the title. **Returns:** the ``Figure``.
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


def plot_final_error(result, *, ax=None):
    """Final error against initial distance, one point per trajectory of a
    [``BatchResult``][ambient.BatchResult], coloured by status, with the convergence threshold.

    The x axis is the initial distance of the state layout's primary component (for the
    rigid body the angle of ``R_ref(t0)^T R(0)``), or the system's distance when the layout
    has none. Failed trajectories (diverged, non_finite, max_steps, left_manifold) are drawn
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
        (result.not_converged, "not converged", dict(marker=".", color="tab:orange")),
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
    """Save and close a figure."""
    fig.savefig(path, dpi=150)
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


# -- quadrotor (ambient.quadrotor) ------------------------------------------------------------
_QUAD_COLORS = {"Lee": "tab:blue", "ambient": "tab:red"}


def _positive_or_nan(y):
    y = np.asarray(y, dtype=float)
    return np.where(y > 0, y, np.nan)


def plot_quadrotor_case(comparison, *, title: str | None = None):
    """One of Lee 2010's cases, Lee against the ambient design: the 3-D path (desired and
    both controllers), ``|x - x_d|``, ``|e_R|``, the total thrust and each controller's rotor
    thrusts against time.

    **Arguments:** ``comparison``, an [``ambient.experiments.CaseComparison``][]. With rotor
    limits, the rotor panels show the thrust applied (solid) and commanded (dotted), with the
    limits as dashed lines. **Returns:** the ``Figure``.
    """
    c = comparison
    runs = [("Lee", c.lee), ("ambient", c.ambient)]
    fig = plt.figure(figsize=(12, 10.5))
    grid = fig.add_gridspec(3, 2)
    ax3d = fig.add_subplot(grid[0, 0], projection="3d")
    # Lee's e3 points down: plot altitude -z so "up" is up.
    ax3d.plot(c.x_d[:, 0], c.x_d[:, 1], -c.x_d[:, 2], "k--", lw=1.0, label="desired")
    for key, run in runs:
        p = run.trajectory.state("x")
        ok = np.all(np.isfinite(p), axis=1)
        ax3d.plot(p[ok, 0], p[ok, 1], -p[ok, 2], color=_QUAD_COLORS[key], lw=1.0, label=run.label)
    ax3d.set_xlabel("$x_1$ (m)")
    ax3d.set_ylabel("$x_2$ (m)")
    ax3d.set_zlabel("$-x_3$ (m, up)")
    ax3d.legend(fontsize="x-small", loc="upper left")
    panels = [
        (fig.add_subplot(grid[0, 1]), "err_x", r"$|x - x_d|$ (m)", True),
        (fig.add_subplot(grid[1, 0]), "err_R", r"$|e_R|$", True),
        (fig.add_subplot(grid[1, 1]), "thrust", "total thrust $f$ (N)", False),
    ]
    for ax, name, label, log in panels:
        for key, run in runs:
            y = getattr(run, name)
            if log:
                ax.semilogy(c.ts, _positive_or_nan(y), color=_QUAD_COLORS[key], label=run.label)
            else:
                ax.plot(c.ts, y, color=_QUAD_COLORS[key], label=run.label)
        ax.set_ylabel(label)
        ax.set_xlabel("time $t$ (s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="x-small")
    for col, (_, run) in enumerate(runs):
        ax = fig.add_subplot(grid[2, col])
        for i in range(4):
            (line,) = ax.plot(c.ts, run.rotors[:, i], lw=0.9, label=f"$f_{i + 1}$")
            if c.f_max is not None:
                ax.plot(c.ts, run.rotors_commanded[:, i], ls=":", lw=0.8, color=line.get_color())
        if c.f_max is not None:
            for lim in (0.0, c.f_max):
                ax.axhline(lim, color="k", ls="--", lw=0.8)
            finite = run.rotors[np.isfinite(run.rotors)]
            if finite.size:
                pad = 0.1 * c.f_max
                ax.set_ylim(-pad, c.f_max + pad)
        ax.set_title(f"{run.label}: rotor thrusts", fontsize="medium")
        ax.set_ylabel("rotor thrust (N)")
        ax.set_xlabel("time $t$ (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=4)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_quadrotor_monte_carlo(mc, *, labels=None, title: str | None = None):
    """The quadrotor Monte-Carlo comparison, one column per scenario: the fraction recovered
    per initial-angle bin (with 95% Wilson intervals), the time to ``|e_x| < 0.02`` (recovered
    runs) and the peak commanded rotor thrust (runs that did not diverge) against the initial
    angle.

    **Arguments:** ``mc``, an [``ambient.experiments.MonteCarloComparison``][]; ``labels``,
    display names of the controllers. **Returns:** the ``Figure``.
    """
    scenarios = list(dict.fromkeys(s for s, _ in mc.results))
    controllers = list(dict.fromkeys(c for _, c in mc.results))
    labels = labels or {}
    palette = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange"]
    colors = {name: palette[i % len(palette)] for i, name in enumerate(controllers)}
    # Distinct markers, so controllers whose points coincide stay visible.
    markers = {name: "o.x+s"[i % 5] for i, name in enumerate(controllers)}
    fig, axes = plt.subplots(
        3, len(scenarios), figsize=(3.6 * len(scenarios), 9.0), squeeze=False, sharex=True
    )
    width = 30.0 / (len(controllers) + 1)
    for col, scenario in enumerate(scenarios):
        for j, name in enumerate(controllers):
            res = mc.results[(scenario, name)]
            table = mc.by_angle(scenario, name)
            mids = (
                15.0 + 30.0 * np.arange(table.shape[0]) + (j - (len(controllers) - 1) / 2) * width
            )
            err = np.abs(table[:, 2:].T - table[:, 1])
            axes[0, col].bar(
                mids, table[:, 1], width=width, yerr=err, color=colors[name], capsize=2,
                label=labels.get(name, name),
            )  # fmt: skip
            angle = np.degrees(np.asarray(res.initial_distances["R"]))
            ok = res.converged
            style = dict(ls="", marker=markers[name], ms=2.5, mfc="none", color=colors[name])
            axes[1, col].plot(angle[ok], res.t_converged[ok], **style)
            peak = np.asarray(res.peak_input_metrics["rotor_max"])
            # Diverged runs are left out: their peak is wherever the blow-up was caught.
            fin = np.isfinite(peak) & (peak > 0) & ~res.diverged
            axes[2, col].semilogy(angle[fin], peak[fin], **style)
        axes[0, col].set_title(scenario, fontsize="medium")
        axes[0, col].set_ylim(0, 1.05)
        for ax in axes[:, col]:
            ax.grid(True, which="both", alpha=0.3)
        axes[2, col].set_xlabel("initial attitude angle (deg)")
    axes[0, 0].set_ylabel("fraction recovered")
    axes[1, 0].set_ylabel(r"time to $|e_x| < 0.02$ (s)")
    axes[2, 0].set_ylabel("peak rotor thrust (N)")
    axes[0, 0].legend(fontsize="x-small")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
