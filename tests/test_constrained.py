"""ConstrainedSystem: the -grad V term by autodiff, its agreement with the rigid body's
closed form (rigid:tilde:eq), the diagnostics, and its input errors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ambient
from ambient import so3


def rigid_X(x, u):
    # (rigid:eq) without any constraint term.
    R, Om = x[:9].reshape(3, 3), x[9:]
    return jnp.concatenate([(R @ so3.hat(Om)).reshape(9), u])


def rigid_f(x):
    R = x[:9].reshape(3, 3)
    return (R.T @ R - jnp.eye(3)).reshape(9)


def rigid_constrained(k_e):
    return ambient.ConstrainedSystem(rigid_X, 12, 3, rigid_f, k_e / 2.0, manifold_dim=6)


def test_rigid_body_matches_closed_form_off_manifold():
    rng = np.random.default_rng(0)
    for k_e in rng.uniform(0.05, 3.0, size=4):
        cs, body = rigid_constrained(k_e), ambient.rigid_body.RigidBody(k_e=k_e)
        xs = jnp.asarray(rng.normal(size=(20, 12)))  # far from SO(3) x R^3
        us = jnp.asarray(rng.normal(size=(20, 3)))
        got = jax.vmap(cs.vector_field)(xs, us)
        want = jax.vmap(body.vector_field)(xs, us)
        scale = np.max(np.abs(want), axis=1, keepdims=True)
        assert np.max(np.abs(got - want) / scale) < 1e-14
        # grad V = k_e R (R^T R - I): the corrected sign of the paper's typo.
        g = jax.vmap(cs.potential_gradient)(xs)
        g_ref = jax.vmap(body.potential_gradient)(xs)
        assert np.max(np.abs(g - g_ref) / np.max(np.abs(g_ref))) < 1e-14


def test_potential_gradient_matches_central_differences():
    S = np.array([[2.0, 0.3], [0.3, 1.0]])
    cs = ambient.ConstrainedSystem(
        lambda x, u: jnp.zeros(3), 3, 1, lambda x: jnp.array([x @ x - 1.0, x[0] * x[2]]), S
    )
    x = np.array([0.7, -1.1, 0.4])
    h = 1e-6
    fd = np.array(
        [(cs.potential(x + h * e) - cs.potential(x - h * e)) / (2 * h) for e in np.eye(3)]
    )
    np.testing.assert_allclose(cs.potential_gradient(x), fd, rtol=1e-8)
    # On M the term vanishes (nabla:V:0).
    xm = np.array([1.0, 0.0, 0.0])
    assert np.max(np.abs(cs.potential_gradient(xm))) == 0.0


def test_gain_zero_keeps_X_and_drift_metric():
    cs = rigid_constrained(0.0)
    x = jnp.asarray(np.random.default_rng(1).normal(size=12))
    u = jnp.ones(3)
    np.testing.assert_array_equal(cs.vector_field(x, u), rigid_X(x, u))
    R = np.asarray(x[:9]).reshape(3, 3)
    m = cs.metrics(x, jnp.zeros(12))
    np.testing.assert_allclose(m["drift"], np.linalg.norm(R.T @ R - np.eye(3)), rtol=1e-14)
    np.testing.assert_allclose(m["err"], np.linalg.norm(np.asarray(x)), rtol=1e-14)


def test_rank_on_manifold_and_at_a_singular_point():
    cs = rigid_constrained(1.0)
    R0 = Rotation.random(random_state=3).as_matrix()
    x0 = np.concatenate([R0.reshape(9), [0.1, 0.2, 0.3]])
    # R^T R - I has 9 entries but only 6 independent ones (it is symmetric).
    assert cs.constraint_rank(x0) == 6
    assert cs.is_regular_at(x0)
    assert cs.constraint_rank(np.zeros(12)) == 0  # J_f = 0 at R = 0
    assert not cs.is_regular_at(np.zeros(12))


def test_invariance_residual():
    rng = np.random.default_rng(4)
    Rs = Rotation.random(5, random_state=5).as_matrix()
    xs = np.concatenate([Rs.reshape(5, 9), rng.normal(size=(5, 3))], axis=1)
    us = rng.normal(size=(5, 3))
    cs = rigid_constrained(1.0)
    assert np.max(cs.invariance_residual(xs, us)) < 1e-14
    # dR/dt = R A with A symmetric leaves SO(3): d/dt (R^T R - I) = 2 A on SO(3).
    A = np.array([[1.0, 0.5, 0.0], [0.5, -2.0, 0.0], [0.0, 0.0, 0.3]])
    bad = ambient.ConstrainedSystem(
        lambda x, u: jnp.concatenate([(x[:9].reshape(3, 3) @ A).reshape(9), u]),
        12,
        3,
        rigid_f,
        1.0,
        manifold_dim=6,
    )
    np.testing.assert_allclose(bad.invariance_residual(xs, us), 2 * np.linalg.norm(A), rtol=1e-12)


def test_check_state():
    cs = rigid_constrained(1.0)
    x_on = np.concatenate([np.eye(3).reshape(9), np.zeros(3)])
    np.testing.assert_array_equal(cs.check_state(x_on), x_on)
    x_off = x_on.copy()
    x_off[0] = 1.1
    with pytest.raises(ambient.NotOnManifoldError, match=r"\|\|f\(x\)\|\| = 0\.21"):
        cs.check_state(x_off)
    cs.check_state(x_off, None)
    with pytest.raises(ambient.ShapeError, match=r"shape \(12,\), got shape \(11,\)"):
        cs.check_state(np.zeros(11))
    with pytest.raises(ambient.NonFiniteError):
        cs.check_state(np.full(12, np.nan), None)


def test_construction_errors():
    with pytest.raises(ambient.GainConditionError, match="positive definite; its eigenvalues"):
        ambient.ConstrainedSystem(rigid_X, 12, 3, rigid_f, -np.eye(9))
    with pytest.raises(ambient.GainConditionError, match=r">= 0 .* got -1\.0"):
        ambient.ConstrainedSystem(rigid_X, 12, 3, rigid_f, -1.0)
    with pytest.raises(
        ambient.ShapeError, match=r"S must have shape \(9, 9\), got shape \(3, 3\)"
    ):
        ambient.ConstrainedSystem(rigid_X, 12, 3, rigid_f, np.eye(3))
    with pytest.raises(ambient.ShapeError, match=r"must return shape \(12,\).*got shape \(9,\)"):
        ambient.ConstrainedSystem(lambda x, u: x[:9], 12, 3, rigid_f)
    with pytest.raises(ambient.ShapeError, match=r"constraint f\(x\) must return shape \(q,\)"):
        ambient.ConstrainedSystem(rigid_X, 12, 3, lambda x: x[:9].reshape(3, 3))
    with pytest.raises(ambient.ShapeError, match=r"dynamics X\(x, u\) failed on inputs"):
        ambient.ConstrainedSystem(rigid_X, 11, 3, rigid_f)
    with pytest.raises(ValueError, match="manifold_dim must satisfy"):
        ambient.ConstrainedSystem(rigid_X, 12, 3, rigid_f, manifold_dim=12)
    cs = rigid_constrained(1.0)
    with pytest.raises(ambient.ShapeError, match=r"u must have shape \(3,\)"):
        cs.vector_field(jnp.zeros(12), jnp.zeros(2))
