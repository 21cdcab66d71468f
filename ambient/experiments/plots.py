"""Plots of the experiments' results: the drift comparison, Lee's cases, the quadrotor
Monte-Carlo comparison and the ``rotorpy`` comparison. With [``ambient.plot``][], the only
modules that import matplotlib (here inside each function, so importing
``ambient.experiments`` stays light for the command line)."""

from __future__ import annotations

import numpy as np

from .montecarlo import PEAK_ROTOR, TILT_BINS, tilt_and_yaw
from .rotorpy import CONTROLLERS as ROTORPY_CONTROLLERS


def plot_drift_comparison(runs, *, dt: float | None = None):
    """Drift ``||R^T R - I||`` against time for several constraint gains.

    **Arguments:** ``runs``, a mapping from ``k_e`` to a [``Trajectory``][ambient.Trajectory] with
    a ``"drift"`` metric; ``dt``, the fixed step, for the title. **Returns:** the ``Figure``.
    """
    import matplotlib.pyplot as plt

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


_QUAD_COLORS = {"Lee": "tab:blue", "ambient": "tab:red"}


def _positive_or_nan(y):
    y = np.asarray(y, dtype=float)
    return np.where(y > 0, y, np.nan)


def plot_quadrotor_case(comparison, *, title: str | None = None):
    """One of Lee 2010's cases, Lee against the ambient design: the 3-D path (desired and
    both controllers), ``|x - x_d|``, the geodesic attitude error to the flat reference's
    ``R_d`` (the same quantity for both controllers, in degrees), the total thrust and each
    controller's rotor thrusts against time.

    **Arguments:** ``comparison``, an [``ambient.experiments.CaseComparison``][]. With rotor
    limits, the rotor panels show the thrust applied (solid) and commanded (dotted), with the
    limits as dashed lines. **Returns:** the ``Figure``.
    """
    import matplotlib.pyplot as plt

    c = comparison
    runs = [("Lee", c.lee), ("ambient", c.ambient)]
    fig = plt.figure(figsize=(12, 10.5))
    grid = fig.add_gridspec(3, 2)
    _path_panel(fig.add_subplot(grid[0, 0], projection="3d"), c, runs)
    panels = [
        (fig.add_subplot(grid[0, 1]), "err_x", r"position error $|x - x_d|$ (m)", True),
        (fig.add_subplot(grid[1, 0]), "angle_R_deg",
         r"attitude error to $R_d$, geodesic angle (deg)", True),
        (fig.add_subplot(grid[1, 1]), "thrust", "total thrust $f$ (N)", False),
    ]  # fmt: skip
    for ax, name, label, log in panels:
        for key, run in runs:
            y = getattr(run, name)
            if log:
                ax.semilogy(c.ts, _positive_or_nan(y), color=_QUAD_COLORS[key], label=run.label)
            else:
                ax.plot(c.ts, y, color=_QUAD_COLORS[key], label=run.label)
                ax.yaxis.set_major_formatter(_plain_formatter())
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
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97) if title else None)  # room for the title
    return fig


def _path_panel(ax3d, c, runs) -> None:
    # Lee's e3 points down: plot altitude -z so "up" is up.
    for key, run in runs:
        p = run.trajectory.state("x")
        ok = np.all(np.isfinite(p), axis=1)
        ax3d.plot(p[ok, 0], p[ok, 1], -p[ok, 2], color=_QUAD_COLORS[key], lw=1.0, label=run.label)
    # Drawn last and on top, so the flown paths do not hide it; its start marked, so a hover
    # (a single point) shows too.
    ax3d.plot(c.x_d[:, 0], c.x_d[:, 1], -c.x_d[:, 2], "k--", lw=1.6, label="desired",
              zorder=10)  # fmt: skip
    ax3d.scatter([c.x_d[0, 0]], [c.x_d[0, 1]], [-c.x_d[0, 2]], color="k", marker="x", s=30)
    ax3d.set_xlabel("$x_1$ (m)")
    ax3d.set_ylabel("$x_2$ (m)")
    ax3d.set_zlabel("$-x_3$ (m, up)")
    # An axis along which nothing moves gets a 0.5 m span, not a 1e-16 one with offset ticks.
    for get, set_ in ((ax3d.get_xlim, ax3d.set_xlim), (ax3d.get_ylim, ax3d.set_ylim),
                      (ax3d.get_zlim, ax3d.set_zlim)):  # fmt: skip
        lo, hi = get()
        if hi - lo < 0.5:
            mid = 0.5 * (lo + hi)
            set_(mid - 0.25, mid + 0.25)
    ax3d.legend(fontsize="x-small", loc="upper left")


def _plain_formatter():
    from matplotlib.ticker import ScalarFormatter

    f = ScalarFormatter(useOffset=False)
    f.set_scientific(False)
    return f


def plot_quadrotor_monte_carlo(mc, *, labels=None, title: str | None = None):
    """The quadrotor Monte-Carlo comparison, one column per scenario: the fraction recovered
    per initial-tilt bin (``TILT_BINS``, equal Haar probability, with 95% Wilson intervals), the
    recovery time (recovered runs) and the peak commanded rotor thrust (runs that did not
    diverge) against the initial tilt. Recovered and diverged are the outcomes after the
    adaptive re-run of RK4's failures.

    **Arguments:** ``mc``, an [``ambient.experiments.MonteCarloComparison``][]; ``labels``,
    display names of the controllers. **Returns:** the ``Figure``.
    """
    import matplotlib.pyplot as plt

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
    lo, hi = TILT_BINS[:-1], TILT_BINS[1:]
    width = (hi - lo) / (len(controllers) + 1)
    for col, scenario in enumerate(scenarios):
        for j, name in enumerate(controllers):
            res, out = mc.results[(scenario, name)], mc.outcomes[(scenario, name)]
            table = mc.by_tilt(scenario, name)
            mids = 0.5 * (lo + hi) + (j - (len(controllers) - 1) / 2) * width
            err = np.abs(table[:, 2:].T - table[:, 1])
            axes[0, col].bar(
                mids, table[:, 1], width=width, yerr=err, color=colors[name], capsize=2,
                label=labels.get(name, name),
            )  # fmt: skip
            tilt, _ = tilt_and_yaw(res.x0)
            ok = out.recovered
            style = dict(ls="", marker=markers[name], ms=2.5, mfc="none", color=colors[name])
            axes[1, col].plot(tilt[ok], out.t_recovered[ok], **style)
            peak = np.asarray(res.peak_input_metrics[PEAK_ROTOR])
            # Diverged runs are left out: their peak is wherever the blow-up was caught.
            fin = np.isfinite(peak) & (peak > 0) & (out.status != "diverged")
            axes[2, col].semilogy(tilt[fin], peak[fin], **style)
        axes[0, col].set_title(scenario, fontsize="medium")
        axes[0, col].set_ylim(0, 1.05)
        for ax in axes[:, col]:
            ax.grid(True, which="both", alpha=0.3)
        axes[2, col].set_xlabel("initial tilt (deg)")
    axes[0, 0].set_ylabel("fraction recovered")
    axes[1, 0].set_ylabel("time to recover (s)")
    axes[2, 0].set_ylabel("peak rotor thrust (N)")
    axes[0, 0].legend(fontsize="x-small")
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97) if title else None)
    return fig


def plot_rotorpy_comparison(rows):
    """``|x - x_d|`` against time, one panel per vehicle and trajectory, one colour per
    controller, solid without wind and dashed with it. **Returns:** the ``Figure``."""
    import matplotlib.pyplot as plt

    vehicles = list(dict.fromkeys(r.vehicle for r in rows))
    trajs = list(dict.fromkeys(r.trajectory for r in rows))
    colors = dict(
        zip(ROTORPY_CONTROLLERS, ("black", "tab:blue", "tab:orange", "tab:red"), strict=True)
    )
    fig, axes = plt.subplots(
        len(vehicles), len(trajs), figsize=(4.2 * len(trajs), 3.2 * len(vehicles)),
        squeeze=False, sharex=True,
    )  # fmt: skip
    for r in rows:
        ax = axes[vehicles.index(r.vehicle), trajs.index(r.trajectory)]
        style = "-" if r.wind == "none" else "--"
        label = r.controller if r.wind == "none" else None
        ax.semilogy(r.time, np.maximum(r.err_x, 1e-3), style, color=colors[r.controller], lw=1.0,
                    label=label)  # fmt: skip
    for i, v in enumerate(vehicles):
        for j, t in enumerate(trajs):
            ax = axes[i, j]
            ax.set_title(f"{v}, {t}", fontsize="medium")
            ax.set_ylim(1e-3, None)  # the first steps start at 0
            ax.grid(True, which="both", alpha=0.3)
            if j == 0:
                ax.set_ylabel(r"$|x - x_d|$ (m)")
            if i == len(vehicles) - 1:
                ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize="x-small", title="solid: no wind, dashed: wind",
                      title_fontsize="x-small")  # fmt: skip
    fig.suptitle("rotorpy's plant (motor lag, rotor drag, aerodynamics), 100 Hz")
    fig.tight_layout()
    return fig
