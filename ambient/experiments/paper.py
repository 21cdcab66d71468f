"""The paper's simulations (Fig. 1 and Fig. 2) and the drift comparison, as plain functions.

Each ``*_setup`` returns ``(system, controller, x0, ts)`` so tests and users can rerun or vary
the exact experiment; ``ambient reproduce`` writes the figures and CSV files.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._manifolds import so3
from .._simulation.simulate import simulate
from .._simulation.solvers import RK4
from .._simulation.trajectory import Trajectory
from ..rigid_body._control import PDStabilizer, TorqueFree, TrackingPDCrossTerm
from ..rigid_body._model import RigidBody, pack_state
from ..rigid_body._reference import paper_reference

#: Save grid of both paper figures: t = 0, 0.01, ..., 10.
PAPER_TS = np.linspace(0.0, 10.0, 1001)
#: Axis labels of the rigid body's metrics in the paper's figures, for
#: [``ambient.plot.plot_trajectory``][]'s ``labels``.
METRIC_LABELS = {
    "err_R": r"$\|R - R_0(t)\|$",
    "err_Omega": r"$\|\Omega - \Omega_0(t)\|$",
    "drift": r"$\|R^T R - I\|$",
}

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
