"""The paper's simulations (Fig. 1 and Fig. 2) and the drift comparison, as plain functions.

Each ``*_setup`` returns ``(system, controller, x0, ts)`` so tests and users can rerun or vary
the exact experiment; :func:`reproduce` writes the figures and CSV files.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ._simulate import simulate
from ._solvers import RK4
from ._trajectory import Trajectory
from .manifolds import so3
from .models.rigid_body import RigidBody, pack_state
from .models.rigid_body_control import PDStabilizer, TorqueFree, TrackingPDCrossTerm
from .models.rigid_body_reference import paper_reference

#: Save grid of both paper figures: t = 0, 0.01, ..., 10.
PAPER_TS = np.linspace(0.0, 10.0, 1001)
CSV_COLUMNS = ("err_R", "err_Omega", "drift")
EXPERIMENTS = ("stabilization", "tracking", "drift")

_E2 = np.array([0.0, 1.0, 0.0])


def stabilization_setup(k_e: float = 1.0):
    """Section "Stabilization via Linearization": ``K_P = 4I``, ``K_D = 2I``,
    ``R0 = diag(-1, -1, 1)``, ``R(0) = exp(2 pi/3 hat e2)``, ``Omega(0) = (0, 1, 1)``."""
    system = RigidBody(k_e=k_e)
    controller = PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), 4.0, 2.0)
    x0 = pack_state(so3.exp(2 * np.pi / 3 * _E2), jnp.array([0.0, 1.0, 1.0]))
    return system, controller, x0, PAPER_TS


def tracking_setup(k_e: float = 1.0):
    """Section "Tracking via Linearization": law ``(delta:u:kpd:Omega0)`` with ``k_P = 4``,
    ``K_D = 2I``, ``eps = 1``, the paper's reference, ``R(0) = exp(0.99 pi hat e2)``,
    ``Omega(0) = (1, 1, 1)``."""
    system = RigidBody(k_e=k_e)
    controller = TrackingPDCrossTerm(paper_reference(), 4.0, 2.0, 1.0)
    x0 = pack_state(so3.exp(0.99 * np.pi * _E2), jnp.array([1.0, 1.0, 1.0]))
    return system, controller, x0, PAPER_TS


#: The drift comparison: a torque-free asymmetric body tumbling about its intermediate axis
#: (the Dzhanibekov effect, so Omega keeps changing), RK4 with dt = 0.05, t in [0, 200].
DRIFT_INERTIA = np.diag([1.0, 2.0, 3.0])
DRIFT_OMEGA0 = (0.05, 2.0, 0.05)
DRIFT_DT = 0.05
DRIFT_TS = np.linspace(0.0, 200.0, 401)


def drift_setup(k_e: float):
    system = RigidBody(inertia=DRIFT_INERTIA, k_e=k_e)
    controller = TorqueFree(DRIFT_INERTIA)
    x0 = pack_state(so3.exp(jnp.array([0.3, -0.2, 0.5])), jnp.array(DRIFT_OMEGA0))
    return system, controller, x0, DRIFT_TS


def run_drift() -> dict[float, Trajectory]:
    """The drift run for ``k_e = 1`` and ``k_e = 0``, keyed by ``k_e``."""
    out = {}
    for k_e in (1.0, 0.0):
        system, controller, x0, ts = drift_setup(k_e)
        out[k_e] = simulate(system, controller, x0, ts, solver=RK4(), dt=DRIFT_DT)
    return out


def _run(setup) -> Trajectory:
    system, controller, x0, ts = setup()
    return simulate(system, controller, x0, ts)


def reproduce(which: str, out: str | Path) -> list[Path]:
    """Run one experiment (``"stabilization"``, ``"tracking"`` or ``"drift"``) and write
    ``out/<which>.png`` and ``out/<which>.csv``. Returns the paths written."""
    from . import plot

    if which not in EXPERIMENTS:
        raise ValueError(f"Unknown experiment {which!r}; choose from {', '.join(EXPERIMENTS)}.")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    png, csv = out / f"{which}.png", out / f"{which}.csv"
    if which == "drift":
        runs = run_drift()
        fig = plot.plot_drift_comparison(runs, dt=DRIFT_DT)
        data = np.column_stack([DRIFT_TS, runs[1.0].metrics["drift"], runs[0.0].metrics["drift"]])
        np.savetxt(
            csv, data, delimiter=",", header="t,drift_ke1,drift_ke0", comments="", fmt="%.17g"
        )
    else:
        setup = stabilization_setup if which == "stabilization" else tracking_setup
        traj = _run(setup)
        traj.to_csv(csv, CSV_COLUMNS)
        title = (
            "Fig. 1: PD stabilization of $R_0 = \\mathrm{diag}(-1,-1,1)$\n"
            "$K_P = 4I$, $K_D = 2I$, $k_e = 1$"
            if which == "stabilization"
            else "Fig. 2: tracking the paper's reference, law (delta:u:kpd:Omega0)\n"
            "$k_P = 4$, $K_D = 2I$, $\\epsilon = 1$, $k_e = 1$"
        )
        fig = plot.plot_trajectory(traj, ("err_R", "err_Omega"), title=title)
    plot.save(fig, png)
    return [png, csv]
