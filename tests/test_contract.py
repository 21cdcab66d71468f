"""The system contract: a model written only against it runs through the whole data path.

The model is the attitude of a rigid body as a unit quaternion, in R^4 x R^3:
``dq/dt = 1/2 q (x) (0, w)``, ``dw/dt = u``, with ``f(q) = |q|^2 - 1``. Nothing in the library
knows it. Reference values are closed forms: with ``V = k/2 f^2``, ``grad V = 2 k f q``, whose
Jacobian at ``|q0| = 1`` is ``4 k q0 q0^T``, so the one mode normal to S^3 sits at ``-4 k``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
from conftest import FlatSystem
from scipy.spatial.transform import Rotation

import ambient

matplotlib.use("Agg")


def _quat_mul(a, b):
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return jnp.concatenate([(aw * bw - av @ bv)[None], aw * bv + bw * av + jnp.cross(av, bv)])


def _quat_angle(q1, q2):
    # The rotation angle between the attitudes of two unit quaternions (q and -q agree).
    c = jnp.abs(q1 @ q2) / (jnp.linalg.norm(q1) * jnp.linalg.norm(q2))
    return 2.0 * jnp.arccos(jnp.clip(c, 0.0, 1.0 - 1e-16))


def _unit_norm(x):
    return jnp.array([x[:4] @ x[:4] - 1.0])


class QuaternionAttitude(ambient.AbstractSystem):
    """Written against the contract only: dynamics, a composed manifold (its constraint and
    weight), layout and the standard metrics."""

    k: jax.Array
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, k):
        self.k, self.state_dim, self.input_dim = jnp.asarray(k), 7, 3

    @property
    def layout(self):
        return ambient.StateLayout(
            (
                ambient.Component("q", (4,), _quat_angle, "rad"),
                ambient.Component.euclidean("w", 3),
            )
        )

    def dynamics(self, x, u):
        q, w = x[:4], x[4:]
        dq = 0.5 * _quat_mul(q, jnp.concatenate([jnp.zeros(1), w]))
        return jnp.concatenate([dq, u])

    @property
    def manifold(self):
        return ambient.LevelSet(_unit_norm, self.k * jnp.eye(1), 1)

    def metrics(self, x, x_ref):
        return self.standard_metrics(x, x_ref)

    def input_metrics(self, x, u):
        return {}

    def state_margin(self, x, x_ref):
        return jnp.inf

    def prepare(self):
        return self

    def input_excess(self, x, u):
        return jnp.zeros(())


def state(q, w=(0.0, 0.0, 0.0)):
    return np.concatenate([np.asarray(q, dtype=float), np.asarray(w, dtype=float)])


def quat(rotvec):
    x, y, z, w = Rotation.from_rotvec(rotvec).as_quat()
    return np.array([w, x, y, z])


K = 0.75
SYS = QuaternionAttitude(jnp.asarray(K))
X0 = state([1.0, 0.0, 0.0, 0.0])
Q, R = np.eye(7), np.eye(3)


@pytest.fixture(scope="module")
def design():
    lin = ambient.linearize(SYS, X0)
    return lin, ambient.lqr(lin, Q, R)


def test_modified_field_is_dynamics_minus_grad_v():
    x = state([0.9, 0.3, -0.2, 0.1], [0.2, -0.1, 0.4])
    q = x[:4]
    grad = 2.0 * K * (q @ q - 1.0) * q  # closed form of J_f^T S f
    np.testing.assert_allclose(SYS.potential_gradient(x), np.r_[grad, np.zeros(3)], atol=1e-15)
    np.testing.assert_allclose(
        SYS.vector_field(x, np.zeros(3)), SYS.dynamics(x, np.zeros(3)) - np.r_[grad, np.zeros(3)]
    )
    assert SYS.constraint_dim == 1 and SYS.codimension() == 1
    assert SYS.is_regular_at(X0)


def test_linearization_has_the_normal_mode_at_minus_4k(design):
    lin, K_lqr = design
    A = np.zeros((7, 7))
    A[:4, :4] = -4 * K * np.outer(X0[:4], X0[:4])
    A[1:4, 4:] = 0.5 * np.eye(3)  # d/dt dq = 1/2 (0, dw) at q0 = 1
    np.testing.assert_allclose(lin.A, A, atol=1e-15)
    np.testing.assert_allclose(lin.uncontrollable_modes(), [-4 * K], atol=1e-12)
    assert lin.controllability_rank() == 6
    control = pytest.importorskip("control")
    K_ref, _, _ = control.lqr(lin.A, lin.B, Q, R)
    np.testing.assert_allclose(K_lqr, K_ref, atol=1e-9)


def test_without_the_constraint_term_lqr_refuses_naming_the_normal_mode():
    lin = ambient.linearize(QuaternionAttitude(jnp.asarray(0.0)), X0)
    with pytest.raises(
        ambient.NotStabilizableError, match=r"1 uncontrollable eigenvalue.*\[0\].*normal.*S > 0"
    ):
        ambient.lqr(lin, Q, R)


def test_simulate_converges_and_stays_on_the_sphere(design):
    lin, K_lqr = design
    x0 = state(quat([0.0, 2.0, 0.5]), [0.3, 0.0, -0.2])  # about 118 degrees off
    ts = np.linspace(0.0, 25.0, 126)  # closed-loop rate 1/sqrt(2)
    traj = ambient.simulate(SYS, ambient.StateFeedback(K_lqr, lin.x0), x0, ts)
    assert list(traj.metrics) == ["err", "drift"]
    assert traj.metrics["err"][0] == pytest.approx(
        np.hypot(np.linalg.norm([0, 2.0, 0.5]), np.linalg.norm([0.3, 0, -0.2]))
    )
    assert traj.metrics["err"][-1] < 1e-4
    assert np.max(traj.metrics["drift"]) < 1e-8
    parts = SYS.layout.unpack(traj.xs)
    assert parts["q"].shape == (126, 4) and parts["w"].shape == (126, 3)


def _rows(n, seed=3):
    rng = np.random.default_rng(seed)
    rotvecs = Rotation.random(n, rng=rng).as_rotvec() * 0.8
    return np.stack([state(quat(r), rng.uniform(-0.3, 0.3, 3)) for r in rotvecs])


def test_batch_local_and_dask_agree_with_single_runs(design):
    lin, K_lqr = design
    ctrl = ambient.StateFeedback(K_lqr, lin.x0)
    x0s = _rows(6)
    ts = np.linspace(0.0, 25.0, 11)
    kw = dict(solver=ambient.RK4(), dt=0.01, threshold=1e-3, chunk_size=4, progress=False)
    local = ambient.simulate_batch(SYS, ctrl, x0s, ts, **kw)
    for i in (0, 5):
        one = ambient.simulate(SYS, ctrl, x0s[i], ts, solver=ambient.RK4(), dt=0.01)
        np.testing.assert_allclose(local.x_final[i], one.xs[-1], atol=1e-13)
    assert np.all(local.converged)
    # The layout's primary component is q, measured by the quaternion angle.
    assert local.primary == ("q", "rad")
    angles = [2 * np.arccos(min(1.0, abs(q[0]))) for q in x0s[:, :4]]
    np.testing.assert_allclose(local.initial_distances["q"], angles, atol=1e-7)
    report = local.report()
    assert report.n == 6 and report.n_converged == 6
    fig = report.plot()
    assert "initial distance of q" in fig.axes[0].get_xlabel()
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = ambient.simulate_batch(SYS, ctrl, x0s, ts, client=client, **kw)
    np.testing.assert_array_equal(remote.x_final, local.x_final)


def test_batch_refuses_a_row_off_the_sphere():
    x0s = _rows(7)
    x0s[5, :4] *= 1.01
    with pytest.raises(
        ambient.NotOnManifoldError, match=r"x0s\[5\] .*1 of 7 rows.*\|\|f\(x\)\|\|"
    ):
        ambient.simulate_batch(
            SYS, ambient.StateFeedback(np.zeros((3, 7)), X0), x0s, [0.0, 1.0], progress=False
        )


def test_schedule_uses_the_models_distance():
    half_turn = state(quat([0.0, 0.0, np.pi]))
    sched = ambient.schedule_lqr(SYS, [X0, half_turn], Q, R)
    x = state(quat([0.0, 0.0, 0.4]), [0.1, 0.0, 0.0])
    np.testing.assert_allclose(
        sched.distances(x), [np.hypot(0.4, 0.1), np.hypot(np.pi - 0.4, 0.1)], atol=1e-7
    )
    np.testing.assert_array_equal(sched.weights(x), [1.0, 0.0])


def test_layout_pack_unpack_and_columns():
    layout = ambient.rigid_body.LAYOUT
    R = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    x = layout.pack(R=R, Omega=np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(x, np.r_[R.reshape(9), 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(layout.pack(R, np.array([1.0, 2.0, 3.0])), x)
    parts = layout.unpack(x)
    np.testing.assert_array_equal(parts["R"], R)
    assert layout.slice("Omega") == slice(9, 12)
    assert layout.columns()[:2] == ["R_11", "R_12"] and layout.columns()[-1] == "Omega_3"
    with pytest.raises(ambient.ShapeError, match=r"R must have shape \(3, 3\), got shape \(9,\)"):
        layout.pack(R.reshape(9), np.zeros(3))
    with pytest.raises(TypeError, match=r"missing \['Omega'\]"):
        layout.pack(R=R)
    with pytest.raises(ambient.ShapeError, match=r"x must have shape \(\.\.\., 12\).*R \(3, 3\)"):
        layout.unpack(np.zeros(11))
    with pytest.raises(KeyError, match="No component 'v'"):
        layout.slice("v")


def test_regular_value_is_checked_at_linearization_and_construction():
    # f = round(|q|^2) - 1 vanishes on S^3 but its Jacobian is zero: no -grad V at all.
    def dyn(x, u):
        return QuaternionAttitude(jnp.asarray(1.0)).dynamics(x, u)

    def rounded(x):
        return jnp.array([jnp.round(x[:4] @ x[:4]) - 1.0])

    bad = ambient.ConstrainedSystem(dyn, 7, 3, rounded, 1.0)
    with pytest.raises(ambient.NotRegularError, match=r"rank J_f = 0, but M has codimension 1"):
        ambient.linearize(bad, X0)
    with pytest.raises(ambient.NotRegularError, match="regular_point"):
        ambient.ConstrainedSystem(dyn, 7, 3, rounded, 1.0, regular_point=X0)
    good = ambient.ConstrainedSystem(dyn, 7, 3, SYS.constraint, 1.0, regular_point=X0)
    assert good.is_regular_at(X0)


def test_rigid_body_reflection_in_row_5_is_refused():
    x0s = ambient.rigid_body.sample_states(0, 8)
    R = x0s[5, :9].reshape(3, 3).copy()
    x0s[5, :9] = (np.diag([1.0, 1.0, -1.0]) @ R).reshape(9)  # R^T R = I, det R = -1
    body = ambient.rigid_body.RigidBody()
    pd = ambient.rigid_body.PDStabilizer(np.eye(3), 4.0, 2.0)
    with pytest.raises(
        ambient.NotOnManifoldError, match=r"x0s\[5\] is inf .*1 of 8 rows.*det R = -1"
    ):
        ambient.simulate_batch(body, pd, x0s, [0.0, 1.0], progress=False)
    x0s[5, :9] = R.reshape(9)
    assert np.isinf(
        body.manifold_error(np.r_[(np.diag([1.0, 1.0, -1.0]) @ R).reshape(9), 0, 0, 0])
    )
    assert body.manifold_error(x0s[5]) < 1e-12


def test_torque_body_names_k_e_when_not_stabilizable():
    lin = ambient.linearize(
        ambient.rigid_body.TorqueRigidBody(k_e=0.0), np.r_[np.eye(3).reshape(9), 0, 0, 0]
    )
    with pytest.raises(ambient.NotStabilizableError, match=r"6 uncontrollable.*\(k_e > 0\)"):
        ambient.lqr(lin, np.eye(12), np.eye(3))


class DoubleIntegrator(FlatSystem):
    """Unconstrained: R^2 with ``d/dt (p, v) = (v, u)``; its manifold is all of R^2."""

    state_dim: int = eqx.field(static=True, default=2)
    input_dim: int = eqx.field(static=True, default=1)

    def dynamics(self, x, u):
        return jnp.array([x[1], u[0]])


def test_an_unconstrained_system_has_no_constraint_term():
    sys = DoubleIntegrator()
    x = np.array([0.3, -1.2])
    assert sys.constraint_dim == 0 and sys.codimension() == 0
    np.testing.assert_array_equal(sys.potential_gradient(x), np.zeros(2))
    assert float(sys.manifold_error(x)) == 0.0 and float(sys.domain_margin(x)) == 1.0
    assert set(sys.metrics(x, np.zeros(2))) == {"err"}  # no drift without a constraint
    np.testing.assert_allclose(sys.metrics(x, np.zeros(2))["err"], np.hypot(0.3, 1.2))
    lin = ambient.linearize(sys, np.zeros(2), np.zeros(1))
    np.testing.assert_array_equal(lin.A, [[0.0, 1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(lin.B, [[0.0], [1.0]])


def test_the_so3_part_is_one_definition_in_both_models():
    # The rigid body (R at 0) and the quadrotor (R at 6) compose the same SO3Constraint; both
    # give R^T R - I (NumPy), S = k_e/2, codimension 6, det R and the same message.
    rng = np.random.default_rng(0)
    A = np.eye(3) + 0.1 * rng.standard_normal((3, 3))
    W = rng.standard_normal(3)
    body = ambient.rigid_body.RigidBody(k_e=0.7)
    quad = ambient.quadrotor.Quadrotor(k_e=0.7)
    xb = np.r_[A.reshape(9), W]
    xq = np.r_[np.ones(3), -np.ones(3), A.reshape(9), W]
    want = (A.T @ A - np.eye(3)).reshape(9)
    for system, x in ((body, xb), (quad, xq)):
        assert isinstance(system.manifold, ambient.SO3Constraint)
        np.testing.assert_allclose(system.constraint(x), want, atol=1e-15)
        assert float(system.constraint_weight()) == 0.35
        assert system.codimension() == 6 and system.constraint_gain_name == "k_e"
        np.testing.assert_allclose(system.domain_margin(x), np.linalg.det(A), rtol=1e-14)
        assert system.explain_manifold_error(x, 1e-6).startswith("R is not a rotation matrix")
