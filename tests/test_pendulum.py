"""The spherical pendulum on TS^2 in R^6: the same toolkit, a different manifold. Upright
stabilization by ambient LQR with no chart, and drift with and without the -grad V term."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import ambient
from ambient import sphere


def closed_form_AB(g, l, m, S):
    """Linearization at (e3, 0), derived by hand: horizontal q'' = (g/l) q + (tau x e3)/(m l^2);
    the normal pair (dq3, dv3) feels only J_f^T S J_f, J_f = [[2 e3^T, 0], [0, e3^T]]."""
    A = np.zeros((6, 6))
    A[0, 3] = A[1, 4] = A[2, 5] = 1.0
    A[3, 0] = A[4, 1] = g / l
    A[2, 2] -= 4 * S[0, 0]
    A[2, 5] -= 2 * S[0, 1]
    A[5, 2] -= 2 * S[1, 0]
    A[5, 5] -= S[1, 1]
    B = np.zeros((6, 3))
    B[3, 1], B[4, 0] = 1 / (m * l**2), -1 / (m * l**2)
    return A, B


def tilted(angle_deg, scale=1.0, radial_speed=0.0):
    a = np.deg2rad(angle_deg)
    q = scale * np.array([np.sin(a), 0.0, np.cos(a)])
    return np.concatenate([q, radial_speed * q / np.linalg.norm(q)])


@pytest.fixture(scope="module")
def design():
    # The whole user-side design: model, linearize at upright, LQR. No chart anywhere.
    pend = ambient.spherical_pendulum.system(gain=1.0)
    lin = ambient.linearize(pend, ambient.spherical_pendulum.upright_state())
    K = ambient.lqr(lin, np.eye(6), np.eye(3))
    return pend, lin, ambient.StateFeedback(K, lin.x0, lin.u0)


def test_linearization_matches_hand_derivation():
    rng = np.random.default_rng(5)
    g, l, m = rng.uniform(1.0, 10.0), rng.uniform(0.2, 2.0), rng.uniform(0.5, 3.0)
    L = rng.normal(size=(2, 2))
    S = L @ L.T + 0.1 * np.eye(2)
    lin = ambient.linearize(
        ambient.spherical_pendulum.system(g, l, m, S), ambient.spherical_pendulum.upright_state()
    )
    A, B = closed_form_AB(g, l, m, S)
    assert np.max(np.abs(lin.A - A)) < 1e-12
    assert np.max(np.abs(lin.B - B)) < 1e-12
    # The normal pair (dq3, dv3) is uncontrollable: d/dt = [[-4 s11, 1 - 2 s12], [-2 s21, -s22]].
    block = np.array([[-4 * S[0, 0], 1 - 2 * S[0, 1]], [-2 * S[1, 0], -S[1, 1]]])
    want = np.linalg.eigvals(block)
    np.testing.assert_allclose(
        np.sort_complex(lin.uncontrollable_modes()), np.sort_complex(want), atol=1e-10
    )
    assert lin.controllability_rank() == 4


def test_manifold_diagnostics():
    pend = ambient.spherical_pendulum.system()
    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    qs = jax.vmap(sphere.random)(keys)
    vs = jax.vmap(sphere.tangent_projection)(qs, jax.random.normal(keys[0], (8, 3)))
    xs = jnp.concatenate([qs, vs], axis=1)
    us = jax.random.normal(keys[1], (8, 3))
    assert np.max(pend.invariance_residual(xs, us)) < 1e-13
    assert pend.constraint_rank(xs[0]) == 2 and pend.is_regular_at(xs[0])
    np.testing.assert_allclose(np.linalg.norm(qs, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(jnp.sum(qs * vs, axis=1), 0.0, atol=1e-14)


def test_without_the_constraint_term_lqr_is_refused():
    lin0 = ambient.linearize(
        ambient.spherical_pendulum.system(gain=0.0), ambient.spherical_pendulum.upright_state()
    )
    with pytest.raises(
        ambient.NotStabilizableError,
        match=r"2 uncontrollable eigenvalue\(s\).*\[0, 0\].*normal to the constraint manifold",
    ):
        ambient.lqr(lin0, np.eye(6), np.eye(3))


def test_ambient_lqr_stabilizes_upright(design):
    pend, lin, ctrl = design
    # Each horizontal axis is x'' = g x + u with Q = I, R = 1; solve that 2x2 LQR separately.
    a2, b2 = np.array([[0.0, 1.0], [9.81, 0.0]]), np.array([[0.0], [1.0]])
    P2 = scipy.linalg.solve_continuous_are(a2, b2, np.eye(2), np.eye(1))
    poles = np.linalg.eigvals(a2 - b2 @ b2.T @ P2)
    closed = np.linalg.eigvals(lin.A - lin.B @ np.asarray(ctrl.K))
    want = np.r_[poles, poles, -4.0, -1.0]
    np.testing.assert_allclose(np.sort_complex(closed), np.sort_complex(want), atol=1e-9)

    ts = np.linspace(0.0, 6.0, 61)
    traj = ambient.simulate(pend, ctrl, tilted(25.0), ts)
    err = traj.metrics["err"]
    assert err[-1] < 1e-4 * err[0]
    late = ts >= 3.0
    rate = -np.polyfit(ts[late], np.log(err[late]), 1)[0]
    slow = -np.max(poles.real)
    assert abs(rate - slow) < 0.03 * slow
    assert np.max(traj.metrics["drift"]) < 1e-8


def test_drift_with_and_without_the_constraint_term(design):
    pend, _, ctrl = design
    x_off = tilted(15.0, scale=1.02, radial_speed=0.05)  # off TS^2: |q| = 1.02, q.dq = 0.051
    ts = np.linspace(0.0, 8.0, 81)
    with_term = ambient.simulate(pend, ctrl, x_off, ts, manifold_tol=None)
    free = ambient.spherical_pendulum.system(gain=0.0)
    # The growing drift is flagged by default; drift_tol=None lets the run through.
    flagged = ambient.simulate(free, ctrl, x_off, ts, manifold_tol=None, throw=False)
    assert flagged.status == "left_manifold"
    without = ambient.simulate(free, ctrl, x_off, ts, manifold_tol=None, drift_tol=None)
    d1, d0 = with_term.metrics["drift"], without.metrics["drift"]
    assert d1[0] == d0[0] > 0.05
    # With -grad V the drift decays; the slow normal mode is e^{-k t} with k = 1.
    assert d1[-1] < 1e-3 * d1[0]
    late = ts >= 3.0
    rate = -np.polyfit(ts[late], np.log(d1[late]), 1)[0]
    assert abs(rate - 1.0) < 0.05
    # Without it, q . dq is conserved and |q|^2 grows by 2 (q . dq) t: the drift grows.
    qdq = np.sum(without.xs[:, :3] * without.xs[:, 3:], axis=1)
    np.testing.assert_allclose(qdq, qdq[0], atol=1e-8)
    q2 = np.sum(without.xs[:, :3] ** 2, axis=1)
    np.testing.assert_allclose(q2, q2[0] + 2 * qdq[0] * ts, atol=1e-8)
    assert d0[-1] > 5 * d0[0]


def test_sphere_helpers():
    q = sphere.project(np.array([3.0, 0.0, 4.0]))
    np.testing.assert_allclose(q, [0.6, 0.0, 0.8], rtol=1e-15)
    np.testing.assert_allclose(sphere.tangent_projection(q, q), 0.0, atol=1e-15)
    np.testing.assert_allclose(sphere.distance(q, -q), np.pi, rtol=1e-15)
    np.testing.assert_allclose(
        sphere.distance(np.array([1.0, 0, 0]), np.array([0, 1.0, 0])), np.pi / 2, rtol=1e-15
    )
    with pytest.raises(ambient.NotOnManifoldError, match=r"\| \|q\| - 1 \| = 0\.1"):
        sphere.check(np.array([0.0, 0.0, 1.1]))
    with pytest.raises(ambient.ShapeError, match=r"shape \(3,\), got shape \(2,\)"):
        sphere.project(np.ones(2))
    # Physical parameters are arguments, not gains (issue 15): ArgumentError, never
    # GainConditionError.
    with pytest.raises(
        ambient.ArgumentError, match=r"length must be a finite number > 0, got 0.0"
    ):
        ambient.spherical_pendulum.system(length=0.0)
    with pytest.raises(ambient.ArgumentError, match=r"gravity must be a finite number >= 0") as e:
        ambient.spherical_pendulum.system(gravity=-1.0)
    assert not isinstance(e.value, ambient.GainConditionError)
