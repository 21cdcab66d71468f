"""Lee 2010's two simulation cases, flown by Lee's controller and by the ambient designs.

Each ``*_setup`` returns ``(system, controller, x0, ts)`` so tests and users can rerun or vary the
exact experiment; [``run_case``][ambient.experiments.run_case] flies both controllers and collects
what ``ambient reproduce quadrotor`` writes.

- Case 1: ``x(0) = v(0) = Omega(0) = 0``, ``R(0) = I``, ``x_d = (0.4 t, 0.4 sin(pi t),
  0.6 cos(pi t))``, ``b1_d = (cos(pi t), sin(pi t), 0)``. Ambient: TV-LQR along the flat
  reference.
- Case 2: recovery from nearly upside down, ``x_d = 0``, ``b1_d = e1``, ``Omega(0) = 0`` and
  ``R(0)`` the nearest rotation to Lee's printed matrix
  ([``CASE2_R0_PRINTED``][ambient.experiments.CASE2_R0_PRINTED], which is 1.4e-5 off SO(3) in
  ``det``). Ambient: LQR at hover.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentError
from .._manifolds import so3
from .._simulation.simulate import simulate
from .._simulation.trajectory import Trajectory
from ..quadrotor._design import default_weights, hover_lqr, tracking_tvlqr
from ..quadrotor._lee import LeeController
from ..quadrotor._model import Quadrotor, pack_state
from ..quadrotor._reference import FlatReference, hover_reference, lee_case1_reference

#: Save grid of both cases: ``t = 0, 0.01, ..., 10``.
LEE_TS = np.linspace(0.0, 10.0, 1001)
#: Case 2's initial attitude as Lee 2010 prints it (rounded to four digits, so not a rotation).
CASE2_R0_PRINTED = np.array([[1.0, 0.0, 0.0], [0.0, -0.9995, -0.0314], [0.0, 0.0314, -0.9995]])
#: The TV-LQR horizon: beyond the simulated 10 s, so the gain there is not the terminal one.
TVLQR_HORIZON = 12.0
#: Case 1's TV-LQR excursions (``default_weights`` arguments): tighter than the vehicle-scaled
#: defaults, and yaw torque priced at 40 N of rotor thrust instead of 10.6 N. Along case 1
#: ``b1_d`` turns at pi rad/s, and with yaw priced at the rotor thrust it takes the yaw mode
#: (-1.3 at hover) is the slowest one and holds the position error at 1e-4 at 10 s. Case 2 keeps
#: the defaults: from upside down these tighter weights leave the hover linearization's basin.
CASE1_WEIGHTS = {
    "position": 0.03,
    "velocity": 0.2,
    "attitude": 0.1,
    "rate": 1.0,
    "yaw_thrust": 40.0,
}
#: Adaptive tolerances of the two cases (``ambient reproduce quadrotor``).
RTOL, ATOL = 1e-9, 1e-10
CASES = (1, 2)


def case2_initial_attitude() -> tuple[np.ndarray, str]:
    """The nearest rotation to [``CASE2_R0_PRINTED``][ambient.experiments.CASE2_R0_PRINTED], and a
    sentence saying so."""
    printed = CASE2_R0_PRINTED
    R = np.asarray(so3.project(jnp.asarray(printed)))
    err, det = (float(v) for v in so3.distance_from_so3(jnp.asarray(printed)))
    note = (
        f"case 2: Lee's printed R(0) is off SO(3) (||R^T R - I|| = {err:.3g}, det R - 1 = "
        f"{det - 1:.3g}); using its nearest rotation (max entry change "
        f"{np.abs(R - printed).max():.2g}), a rotation by {np.degrees(float(so3.angle(R))):.2f} "
        "degrees about e1."
    )
    return R, note


def _check_case(case: int) -> int:
    if case not in CASES:
        raise ArgumentError(f"case must be 1 or 2 (Lee 2010's two cases), got {case!r}.")
    return case


def case_reference(case: int, quadrotor: Quadrotor) -> FlatReference:
    """The flat reference of case 1 or 2 for ``quadrotor``."""
    return lee_case1_reference(quadrotor) if _check_case(case) == 1 else hover_reference(quadrotor)


def case_initial_state(case: int) -> jax.Array:
    """The initial state of case 1 or 2, shape ``(18,)``."""
    R = np.eye(3) if _check_case(case) == 1 else case2_initial_attitude()[0]
    z = jnp.zeros(3)
    return pack_state(z, z, jnp.asarray(R), z)


def lee_setup(case: int, *, f_max: float | None = None, k_e: float = 1.0):
    """Lee's controller with Lee's gains on case 1 or 2: ``(system, controller, x0, ts)``.

    ``f_max``: per-rotor thrust limit of the plant (``None``: none, as in Lee 2010)."""
    plant = Quadrotor(k_e=k_e, f_max=f_max)
    controller = LeeController(case_reference(case, plant), Quadrotor(k_e=k_e))
    return plant, controller, case_initial_state(case), LEE_TS


def ambient_controller(case: int, *, k_e: float = 1.0):
    """The ambient design for case 1 (TV-LQR along the flat reference, horizon
    ``TVLQR_HORIZON``, weights [``default_weights``][ambient.quadrotor.default_weights] with
    [``CASE1_WEIGHTS``][ambient.experiments.CASE1_WEIGHTS]) or case 2 (LQR at hover, default
    weights), on a model without rotor limits."""
    model = Quadrotor(k_e=k_e)
    if _check_case(case) == 1:
        Q, R = default_weights(model, **CASE1_WEIGHTS)
        return tracking_tvlqr(model, case_reference(1, model), (0.0, TVLQR_HORIZON), Q, R)
    return hover_lqr(model)[0]


def ambient_setup(case: int, *, f_max: float | None = None, k_e: float = 1.0, controller=None):
    """[``ambient_controller``][ambient.experiments.ambient_controller] on case 1 or 2:
    ``(system, controller, x0, ts)``.

    ``f_max``: per-rotor thrust limit of the plant; ``controller``: a design to reuse instead
    of building [``ambient_controller``][ambient.experiments.ambient_controller] again."""
    plant = Quadrotor(k_e=k_e, f_max=f_max)
    if controller is None:
        controller = ambient_controller(case, k_e=k_e)
    return plant, controller, case_initial_state(case), LEE_TS


@dataclasses.dataclass(frozen=True)
class CaseRun:
    """One controller on one case: the trajectory and the columns of the case's CSV.

    ``err_x = |x - x_d|``; ``err_R = |e_R|`` against the controller's attitude (``R_c`` for
    Lee, the flat reference's ``R_d`` for the ambient designs); ``angle_R_deg``, the same
    quantity for both, the geodesic angle from ``R_d`` to ``R`` in degrees (``e_R`` behaves
    like ``sin(theta)``: it reads small near 180 degrees); ``thrust`` is the total thrust
    applied; ``rotors``, shape ``(T, 4)``, the rotor thrusts applied (clipped with limits) and
    ``rotors_commanded`` before clipping.
    """

    label: str
    trajectory: Trajectory
    err_x: np.ndarray
    err_R: np.ndarray
    thrust: np.ndarray
    rotors: np.ndarray
    rotors_commanded: np.ndarray
    angle_R_deg: np.ndarray


@dataclasses.dataclass(frozen=True)
class CaseComparison:
    """Lee against the ambient design on one case (what one figure and CSV show)."""

    case: int
    ts: np.ndarray
    x_d: np.ndarray  # (T, 3) desired position
    lee: CaseRun
    ambient: CaseRun
    f_max: float | None
    notes: tuple[str, ...]

    def csv_columns(self) -> tuple[list[str], np.ndarray]:
        """The header ``t,lee_err_x,lee_err_R,lee_thrust,ambient_err_x,ambient_err_R,
        ambient_thrust`` and the data, shape ``(T, 7)``."""
        header = ["t"]
        cols = [self.ts]
        for run in (self.lee, self.ambient):
            name = "lee" if run is self.lee else "ambient"
            header += [f"{name}_err_x", f"{name}_err_R", f"{name}_thrust"]
            cols += [run.err_x, run.err_R, run.thrust]
        return header, np.column_stack(cols)


@eqx.filter_jit
def _inputs(system, us):
    applied = jax.vmap(system.applied_input)(us)
    return (
        applied[:, 0],
        jax.vmap(system.applied_rotor_thrusts)(us),
        jax.vmap(system.rotor_thrusts)(us),
    )


@eqx.filter_jit
def _lee_attitude_errors(controller, ts, xs):
    return jax.vmap(lambda t, x: jnp.linalg.norm(controller.attitude_error(t, x)))(ts, xs)


def geodesic_angle_deg(R_d, R) -> np.ndarray:
    """The angle of ``R_d^T R`` in degrees, from ``||R - R_d||_F = 2 sqrt(2) sin(theta / 2)``
    (accurate near 0 and 180 degrees, unlike ``arccos`` of the trace); shapes ``(T, 3, 3)``
    each, returns ``(T,)``."""
    d = np.linalg.norm(np.asarray(R) - np.asarray(R_d), axis=(-2, -1))
    return np.degrees(2 * np.arcsin(np.clip(d / (2 * np.sqrt(2)), 0.0, 1.0)))


def _run(label, setup, lee: bool, R_d) -> CaseRun:
    system, controller, x0, ts = setup
    traj = simulate(system, controller, x0, ts, rtol=RTOL, atol=ATOL, throw=False)
    # err_x and (for the ambient designs) err_R are metrics against the controller's
    # reference (x_d, R_d); Lee's err_R is against its commanded attitude R_c instead.
    if lee:
        err_R = np.asarray(
            _lee_attitude_errors(controller, jnp.asarray(traj.ts), jnp.asarray(traj.xs))
        )
    else:
        err_R = traj.metrics["err_R"]
    thrust, rotors, commanded = (np.asarray(c) for c in _inputs(system, jnp.asarray(traj.us)))
    angle = geodesic_angle_deg(R_d, traj.state("R"))
    return CaseRun(label, traj, traj.metrics["err_x"], err_R, thrust, rotors, commanded, angle)


def run_case(
    case: int, *, f_max: float | None = None, k_e: float = 1.0, ambient=None
) -> CaseComparison:
    """Fly case 1 or 2 with Lee's controller and with the ambient design (adaptive Tsit5,
    ``rtol = 1e-9``, ``atol = 1e-10``, saved on [``LEE_TS``][ambient.experiments.LEE_TS]).

    ``f_max``: per-rotor thrust limit of the plant for both controllers (``None``: none);
    ``ambient``: the ambient design to fly (default
    [``ambient_controller``][ambient.experiments.ambient_controller]). A run that fails is returned
    with its trajectory's ``status`` set, not raised.
    """
    ref = case_reference(case, Quadrotor(k_e=k_e))
    x_d = np.asarray(jax.vmap(ref.position)(jnp.asarray(LEE_TS)))
    R_d = np.asarray(jax.vmap(ref.attitude)(jnp.asarray(LEE_TS)))
    lee = _run("Lee", lee_setup(case, f_max=f_max, k_e=k_e), True, R_d)
    label = "ambient TV-LQR" if case == 1 else "ambient LQR at hover"
    setup = ambient_setup(case, f_max=f_max, k_e=k_e, controller=ambient)
    amb = _run(label, setup, False, R_d)
    notes = (case2_initial_attitude()[1],) if case == 2 else ()
    return CaseComparison(case, LEE_TS, x_d, lee, amb, f_max, notes)
