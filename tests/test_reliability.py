"""What gets refused and what gets flagged (issue 8), for single runs and batches: bad
options, fixed steps that leave the manifold, unstable steps, non-regular constraints,
unchecked references, so3 on non-rotations, and wrong kinds of arguments.

Each test fails on the code before its fix: there the run went through quietly, or the
error was a raw ``TypeError``/``ValueError``/JAX error instead of an ``ambient`` one.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import so3, sphere
from ambient.rigid_body import (
    PDStabilizer,
    RigidBody,
    RigidBodyReference,
    TrackingPD,
    pack_state,
    paper_reference,
)

R0 = np.diag([-1.0, -1.0, 1.0])
TS = np.linspace(0.0, 1.0, 11)  # one save grid shape, so most runs share a compilation
PD = PDStabilizer(R0, 4.0, 2.0)
X0 = pack_state(so3.exp(jnp.array([0.0, 2.0, 0.0])), jnp.array([0.0, 1.0, 1.0]))
FIXED = dict(solver=ambient.RK4(), dt=0.05)


def _x0s(n):
    keys = jax.random.split(jax.random.PRNGKey(3), n)
    Rs = np.asarray(jax.vmap(so3.random)(keys)).reshape(n, 9)
    return np.concatenate([Rs, np.zeros((n, 3))], axis=1)


# -- class 2: options -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"atol": -1.0}, r"atol must be a positive number, got -1\.0"),
        ({"rtol": np.nan}, r"rtol must be a positive number, got nan"),
        ({"max_steps": 0}, r"max_steps must be a positive integer, got 0"),
        ({"manifold_tol": np.nan}, r"manifold_tol must be a number >= 0 or None, got nan"),
        ({"drift_tol": -1e-3}, r"drift_tol must be a number >= 0 or None"),
        ({"dt": 2.0, "solver": ambient.RK4()}, r"dt = 2\.0 is longer than the whole time span"),
        ({"dt": 0.01, "solver": ambient.RK4(), "max_steps": 50}, r"takes 100 steps, more than"),
        ({"converge_on": "err"}, r"converge_on must name metrics among \['err_R', 'err_Omega'"),
    ],
)
def test_bad_options_are_refused_by_both_entry_points(kw, match):
    if "converge_on" not in kw:
        with pytest.raises(ambient.ArgumentError, match=match):
            ambient.simulate(RigidBody(), PD, X0, TS, **kw)
    with pytest.raises(ambient.ArgumentError, match=match):
        ambient.simulate_batch(RigidBody(), PD, _x0s(2), TS, progress=False, **kw)


# -- class 3: fixed steps -------------------------------------------------------------------------


def _real_axis_limit(coefficients):
    """The first x > 0 with |P(-x)| = 1 for the stability polynomial P (NumPy roots of
    P(-x) - 1 and P(-x) + 1)."""
    p = np.polynomial.Polynomial(coefficients)(np.polynomial.Polynomial([0.0, -1.0]))
    roots = np.concatenate([(p - 1).roots(), (p + 1).roots()])
    real = roots[(np.abs(roots.imag) < 1e-12) & (roots.real > 1e-9)].real
    return float(real.min())


@pytest.mark.parametrize(
    "solver, coefficients",
    [
        (ambient.RK4(), [1, 1, 1 / 2, 1 / 6, 1 / 24]),  # classical RK4: limit 2.7853
        (diffrax.Euler(), [1, 1]),
        (diffrax.Heun(), [1, 1, 1 / 2]),
    ],
)
def test_stable_step_limit_matches_the_stability_polynomial(solver, coefficients):
    exact = _real_axis_limit(coefficients)
    got = ambient.stable_step_limit(solver)
    assert exact - 1e-4 <= got <= exact  # measured on a grid, never above the true limit


def test_normal_mode_rates_of_the_rigid_body_are_2_k_e():
    # (linear:rigid): the modes normal to SO(3) (R0 times a symmetric matrix) sit at -2 k_e,
    # the six tangent ones at 0.
    rates = np.asarray(RigidBody(k_e=3.0).normal_mode_rates(X0))
    np.testing.assert_allclose(rates[:6], 0.0, atol=1e-12)
    np.testing.assert_allclose(rates[6:], 6.0, rtol=1e-12)


def test_a_step_unstable_for_k_e_is_refused_before_the_run():
    # RK4 on the -2 k_e modes needs dt 2 k_e <= 2.7853: at dt = 0.01, k_e = 139 passes and
    # k_e = 140 (dt 2 k_e = 2.8) does not.
    kw = dict(solver=ambient.RK4(), dt=0.01, throw=False)
    near = ambient.simulate(RigidBody(k_e=139.0), PD, X0, TS, drift_tol=None, **kw)
    assert near.status == "success" and near.max_drift < 1e-2
    # So close to the limit the normal modes barely decay (|R(-2.78)| = 0.992 per step) and
    # the drift settles near 3e-3: drift_tol flags what the step check lets through.
    assert ambient.simulate(RigidBody(k_e=139.0), PD, X0, TS, **kw).status == "left_manifold"
    with pytest.raises(ambient.UnstableStepError, match=r"dt \* rate = 2\.8.*dt <= 0\.009947"):
        ambient.simulate(RigidBody(k_e=140.0), PD, X0, TS, **kw)
    with pytest.raises(ambient.UnstableStepError, match=r"at x0s\[0\]"):
        ambient.simulate_batch(
            RigidBody(k_e=140.0), PD, _x0s(2), TS, solver=ambient.RK4(), dt=0.01
        )


def test_the_step_check_is_generic():
    # A point on the circle with f = |x|^2 - 1 and weight s: J_f^T S J_f = 4 s x x^T, so the
    # normal mode decays at 4 s. RK4 at dt = 0.1 allows 4 s <= 27.85.
    def turn(x, u):
        return u[0] * jnp.array([-x[1], x[0]])

    def circle(x):
        return jnp.array([x @ x - 1.0])

    fb = ambient.StateFeedback(np.array([[0.0, 2.0]]), np.array([1.0, 0.0]))
    x0 = np.array([0.6, 0.8])
    for s, ok in ((6.9, True), (7.0, False)):
        system = ambient.ConstrainedSystem(turn, 2, 1, circle, s)
        np.testing.assert_allclose(system.normal_mode_rates(x0)[-1], 4 * s, rtol=1e-12)
        if ok:  # (near the limit the drift is large: see the rigid-body case above)
            ambient.simulate(system, fb, x0, TS, solver=ambient.RK4(), dt=0.1, drift_tol=None)
        else:
            with pytest.raises(ambient.UnstableStepError, match="rate 28"):
                ambient.simulate(system, fb, x0, TS, solver=ambient.RK4(), dt=0.1)


def test_a_run_that_leaves_the_manifold_is_flagged():
    # The case: RK4 with k_e = 200 and dt = 0.01 stays finite but ends with
    # ||R^T R - I|| = 1.6; it used to be called a success.
    system = RigidBody(k_e=200.0)
    ts = np.linspace(0.0, 10.0, 11)
    kw = dict(solver=ambient.RK4(), dt=0.01, check_step=False)
    traj = ambient.simulate(system, PD, X0, ts, throw=False, **kw)
    assert np.all(np.isfinite(traj.xs))
    assert traj.status == "left_manifold"
    assert traj.max_drift > 1.0 and traj.max_drift == pytest.approx(traj.metrics["drift"].max())
    assert traj.t_failure == ts[np.argmax(traj.manifold_errors > 1e-3)]
    with pytest.raises(ambient.SimulationError, match=r"left the manifold.*drift_tol = 0\.001"):
        ambient.simulate(system, PD, X0, ts, **kw)
    # drift_tol=None accepts it; a batch flags the same row and the report counts it.
    assert ambient.simulate(system, PD, X0, ts, drift_tol=None, **kw).status == "success"
    x0s = np.stack([np.asarray(X0), np.asarray(X0)])
    systems = [RigidBody(k_e=200.0), RigidBody(k_e=1.0)]
    result = ambient.simulate_batch(
        systems, PD, x0s, ts, converge_on="err_R", progress=False, **kw
    )  # converge_on: one metric by name (it used to be split into characters)
    assert result.converge_on == ("err_R",)
    np.testing.assert_array_equal(result.final_error, result.final_metrics["err_R"])
    assert list(result.status) == ["left_manifold", "converged"]  # (err_R <= 1e-3) at k_e = 1
    report = result.report()
    assert (report.n_left_manifold, report.n_converged) == (1, 1)
    assert "left_manifold 1" in report.summary()
    assert report.worst_index == 1  # the failed run is not the "worst final error"


# -- class 6: a constraint that is not differentiable -----------------------------------------


def test_a_constraint_without_a_jacobian_is_refused_by_simulate():
    # jnp.round makes J_f = 0: -grad V vanishes and M is not attracting; it used to run.
    def X(x, u):
        return jnp.array([-x[1], x[0]]) * u[0]

    def f(x):
        return jnp.array([jnp.round(x @ x) - 1.0])

    system = ambient.ConstrainedSystem(X, 2, 1, f)
    fb = ambient.StateFeedback(np.zeros((1, 2)), np.array([1.0, 0.0]))
    with pytest.raises(ambient.NotRegularError, match=r"at x0: rank J_f = 0, .*codimension 1"):
        ambient.simulate(system, fb, np.array([0.6, 0.8]), TS, **FIXED)
    x0s = np.array([[1.0, 0.0], [0.6, 0.8]])
    with pytest.raises(ambient.NotRegularError, match=r"at x0s\[0\]"):
        ambient.simulate_batch(system, fb, x0s, TS, progress=False, **FIXED)


# -- class 4: references of tracking laws ----------------------------------------------------------


REF = paper_reference()


def _zero(t):
    return jnp.zeros(3) + 0 * t


@pytest.mark.parametrize(
    "bad, residual",
    [
        (RigidBodyReference(REF.R, lambda t: 1.1 * REF.Omega(t), REF.u), "kinematics"),
        (RigidBodyReference(REF.R, REF.Omega, lambda t: REF.u(t) + 0.01), "dynamics"),
        (
            RigidBodyReference(lambda t: 1.1 * jnp.eye(3) + 0 * t, _zero, _zero),
            "orthogonality",
        ),
    ],
)
def test_tracking_laws_check_their_reference(bad, residual):
    with pytest.raises(ambient.ReferenceTrajectoryError, match=f"violates {residual} at t = "):
        TrackingPD(bad, 4.0, 2.0)
    TrackingPD(bad, 4.0, 2.0, check_ts=None)  # switched off


def test_the_reference_check_grid_is_the_users():
    def u(t):  # wrong only around t = 3
        return REF.u(t) + jnp.array([0.0, 0.0, 1e-3]) * jnp.exp(-100.0 * (t - 3.0) ** 2)

    bad = RigidBodyReference(REF.R, REF.Omega, u)
    TrackingPD(bad, 4.0, 2.0, check_ts=np.linspace(0.0, 1.0, 11))  # never near t = 3
    with pytest.raises(ambient.ReferenceTrajectoryError, match=r"dynamics at t = 3"):
        TrackingPD(bad, 4.0, 2.0, check_ts=[2.0, 3.0])
    TrackingPD(bad, 4.0, 2.0, check_ts=[2.0, 3.0], check_tol=2e-3)


def test_a_reference_of_arrays_is_refused():
    with pytest.raises(ambient.ArgumentTypeError, match=r"R must be a JAX function of the time"):
        RigidBodyReference(np.eye(3), REF.Omega, REF.u)
    with pytest.raises(ambient.ShapeError, match=r"Omega\(t\) must return shape \(3,\)"):
        RigidBodyReference(REF.R, lambda t: jnp.zeros(2), REF.u)
    with pytest.raises(ambient.ArgumentTypeError, match="reference must be a RigidBodyReference"):
        TrackingPD(None, 4.0, 2.0)


# -- class 5: so3 and sphere off their manifolds ----------------------------------------------------


@pytest.mark.parametrize("a, det", [(2.0 * np.eye(3), "8"), (np.diag([1.0, 1.0, -1.0]), "-1")])
def test_so3_functions_that_need_a_rotation_refuse_or_give_nan(a, det):
    # log(2 I) and log(diag(1, 1, -1)) used to return zeros.
    for f in (so3.log, so3.angle, so3.as_quaternion_wxyz):
        with pytest.raises(ambient.NotOnManifoldError, match=rf"needs a rotation.*det r = {det}"):
            f(a)
        assert np.all(np.isnan(np.asarray(jax.jit(f)(a))))  # traced: NaN, never a number
    with pytest.raises(ambient.NotOnManifoldError, match="r2 is not one"):
        so3.geodesic_distance(np.eye(3), a)
    assert np.isnan(float(jax.jit(so3.geodesic_distance)(np.eye(3), a)))
    # tol=None gives the formula's value (what the layout's distance uses off SO(3)).
    assert float(so3.angle(a, tol=None)) == 0.0 or det == "-1"
    # project projects: the nearest rotation (by SVD in NumPy).
    u, _, vt = np.linalg.svd(a)
    d = np.sign(np.linalg.det(u @ vt))
    np.testing.assert_allclose(so3.project(a), u @ np.diag([1, 1, d]) @ vt, atol=1e-15)


def test_quaternions_axes_and_sphere_vectors_that_name_no_direction_are_refused():
    # from_quaternion_wxyz(zeros) used to return NaN.
    with pytest.raises(ambient.ArgumentError, match="non-zero quaternion"):
        so3.from_quaternion_wxyz(np.zeros(4))
    with pytest.raises(ambient.NonFiniteError):
        so3.from_quaternion_wxyz(np.array([1.0, np.nan, 0.0, 0.0]))
    np.testing.assert_allclose(so3.from_quaternion_wxyz([2.0, 0, 0, 0]), np.eye(3))  # normalises
    with pytest.raises(ambient.ArgumentError, match="axis must be a finite non-zero vector"):
        so3.from_axis_angle(np.zeros(3), 1.0)
    for f in (sphere.project, lambda v: sphere.distance(v, np.array([0.0, 0.0, 1.0]))):
        with pytest.raises(ambient.ArgumentError, match="non-zero vector"):
            f(np.zeros(3))
    assert np.isnan(float(jax.jit(sphere.distance)(np.zeros(3), np.ones(3))))
    # Off the sphere, distance is the angle between the directions.
    assert float(sphere.distance(np.array([2.0, 0, 0]), np.array([0, 3.0, 0]))) == pytest.approx(
        np.pi / 2
    )


# -- poor messages: wrong kinds of arguments ----------------------------------------------------------


def test_wrong_kinds_of_arguments_get_named_ambient_errors():
    R, Om = so3.exp(jnp.array([0.1, 0.2, 0.3])), jnp.zeros(3)
    cases = [
        (lambda: ambient.simulate(RigidBody(), PD, (R, Om), TS), ambient.ArgumentTypeError, "x"),
        (lambda: ambient.simulate(RigidBody(), None, X0, TS), ambient.ArgumentTypeError, "controller"),
        (lambda: ambient.simulate(None, PD, X0, TS), ambient.ArgumentTypeError, "system"),
        (lambda: ambient.simulate(RigidBody(), PD, X0, TS, solver="rk4"), ambient.ArgumentTypeError, "solver"),
        (lambda: ambient.simulate(RigidBody(), PD, X0, "ts"), ambient.ArgumentTypeError, "ts"),
        (lambda: ambient.simulate_batch(RigidBody(), PD, None, TS), ambient.ArgumentTypeError, "x0s"),
        (lambda: TrackingPD(REF, np.eye(3), 2.0), ambient.ShapeError, "k_P must be"),
        (lambda: PDStabilizer(R0, 4.0 + 1j, 2.0), ambient.ArgumentTypeError, "K_P must be real"),
        (lambda: PDStabilizer(None, 4.0, 2.0), ambient.ArgumentTypeError, "R0"),
        (lambda: RigidBody(k_e="one"), ambient.ArgumentTypeError, "k_e"),
        (lambda: RigidBody(k_e=1j), ambient.ArgumentTypeError, "k_e"),
        (lambda: ambient.ConstrainedSystem(None, 2, 1, lambda x: x[:1]), ambient.ArgumentTypeError, "dynamics"),
        (lambda: ambient.ConstrainedSystem(lambda x, u: x, "two", 1, lambda x: x[:1]), ambient.ArgumentTypeError, "state_dim"),
    ]  # fmt: skip
    for call, error, name in cases:
        with pytest.raises(error, match=name):
            call()


def test_lqr_of_a_non_linear_system_and_a_nan_equilibrium_tol_are_named_errors():
    body = ambient.rigid_body.RigidBody()
    x0 = np.r_[np.eye(3).reshape(9), 0.0, 0.0, 0.0]
    lin = ambient.linearize(body, x0)
    for bad in ((lin.A, lin.B), None):
        with pytest.raises(
            ambient.ArgumentTypeError, match="linear_system must be an ambient.LinearSystem"
        ):
            ambient.lqr(bad, np.eye(12), np.eye(3))
    with pytest.raises(ambient.ArgumentError, match="equilibrium_tol"):
        ambient.linearize(body, x0, equilibrium_tol=float("nan"))
