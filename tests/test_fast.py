"""The fast batch path: the scalarizing transform keeps values and gradients of every built-in
closed loop, unsupported primitives fall back with one warning, and simulate_batch on the fast
path agrees with the standard one, fast math included, diverged rows still flagged.

References: the untransformed functions (the transform must not change them) and the standard
path of ``simulate_batch``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import rigid_body as rb
from ambient import spherical_pendulum as sp
from ambient._simulation import scalarize as fast
from ambient._simulation.solve import Integrator, closed_loop_field, solve

R0 = np.diag([-1.0, -1.0, 1.0])
REF = rb.paper_reference()
J = np.array([[1.0, 0.1, 0.0], [0.1, 2.0, 0.2], [0.0, 0.2, 3.0]])


def _pendulum_lqr():
    pend = sp.system()
    lin = ambient.linearize(pend, sp.upright_state())
    return pend, ambient.StateFeedback(ambient.lqr(lin, np.eye(6), np.eye(3)), lin.x0)


def _pendulum_constrained():
    # A ConstrainedSystem built from user functions: grad V comes from autodiff (vjp).
    def X(x, tau):
        q, v = x[:3], x[3:]
        g = jnp.array([0.0, 0.0, -9.81])
        a = g - (q @ g) / (q @ q) * q + jnp.cross(tau, q)
        return jnp.concatenate([v, -(v @ v) / (q @ q) * q + a])

    def f(x):
        return jnp.array([x[:3] @ x[:3] - 1.0, x[:3] @ x[3:]])

    pend = ambient.ConstrainedSystem(X, 6, 3, f, 1.0)
    lin = ambient.linearize(pend, sp.upright_state())
    return pend, ambient.StateFeedback(ambient.lqr(lin, np.eye(6), np.eye(3)), lin.x0)


SUPPORTED = {
    "PDStabilizer": lambda: (rb.RigidBody(k_e=1.0), rb.PDStabilizer(R0, 4.0, J)),
    "PIDStabilizer": lambda: (rb.RigidBody(k_e=0.5), rb.PIDStabilizer(R0, 4.0, 1.0, 3.0)),
    "TrackingCompensatedPD": lambda: (rb.RigidBody(), rb.TrackingCompensatedPD(REF, 4.0, 2.0)),
    "TrackingCompensatedPID": lambda: (
        rb.RigidBody(),
        rb.TrackingCompensatedPID(REF, 4.0, 1.0, 3.0),
    ),
    "TrackingPD": lambda: (rb.RigidBody(), rb.TrackingPD(REF, 4.0, J)),
    "TrackingPDCrossTerm": lambda: (rb.RigidBody(), rb.TrackingPDCrossTerm(REF, 4.0, 2.0, 1.0)),
    "spherical pendulum + LQR": _pendulum_lqr,
    "ConstrainedSystem + LQR": _pendulum_constrained,
    # These solve with the inertia by cofactors (_linalg.solve3, jnp.stack's primitive).
    "TorqueFree": lambda: (rb.RigidBody(), rb.TorqueFree(J)),
    "TorqueRigidBody + ComputedTorque": lambda: (
        rb.TorqueRigidBody(J),
        rb.ComputedTorque(rb.PDStabilizer(R0, 4.0, 2.0), J),
    ),
}


class _SolvingDamper(ambient.AbstractStaticController):
    """u = -J^-1 Omega by jnp.linalg.solve (lu, custom_linear_solve): no scalar rule."""

    def control(self, t, x):
        return -jnp.linalg.solve(jnp.asarray(J), rb.unpack_state(x)[1])

    def reference(self, t):
        return rb.pack_state(jnp.eye(3), jnp.zeros(3)), jnp.zeros(3)


UNSUPPORTED = {"a controller calling jnp.linalg.solve": lambda: (rb.RigidBody(), _SolvingDamper())}


def _states(system, controller, k=3):
    rng = np.random.default_rng(0)
    n = system.state_dim
    p = controller.init_state().shape[0]
    ys = []
    for _ in range(k):
        if n == 12:
            x = rb.sample_states(int(rng.integers(1 << 30)), 1, rate_radius=2.0)[0]
            x[:9] *= 1.0 + 0.05 * rng.normal(size=9)  # off SO(3): the constraint term acts
        else:
            x = rng.normal(size=n)
        ys.append(np.r_[x, rng.normal(size=p)])
    return ys


def _field_of(dynamic, static):
    system, controller = eqx.combine(dynamic, static)
    return closed_loop_field(system, controller)


@pytest.mark.parametrize("name", sorted(SUPPORTED))
def test_transform_preserves_values_and_gradients(name):
    system, controller = SUPPORTED[name]()
    dynamic, static = eqx.partition((system, controller), eqx.is_array)

    def f(dyn, t, y):
        return _field_of(dyn, static)(t, y)

    g = fast.scalarized(f)
    rng = np.random.default_rng(1)
    ys = jnp.asarray(np.stack(_states(system, controller)))
    ts = jnp.asarray(rng.uniform(0.0, 5.0, len(ys)))

    tangents = jax.tree_util.tree_map(lambda a: jnp.asarray(rng.normal(size=a.shape)), dynamic)

    def value_and_derivative(fn):
        # The derivative along random directions of every input: gains, time and state.
        def one(t, y, dt, dy):
            return jax.jvp(fn, (dynamic, t, y), (tangents, dt, dy))

        # Compiled and batched over the states: eager evaluation of every scalar is slow.
        return jax.jit(jax.vmap(one))(ts, ys, jnp.ones_like(ts), jnp.flip(ys, 1))

    exact, d_exact = value_and_derivative(f)
    ours, d_ours = value_and_derivative(g)
    scale = max(1.0, float(jnp.max(jnp.abs(exact))))
    assert float(jnp.max(jnp.abs(ours - exact))) <= 1e-14 * scale
    d_scale = max(1.0, float(jnp.max(jnp.abs(d_exact))))
    assert float(jnp.max(jnp.abs(d_ours - d_exact))) <= 1e-10 * d_scale


@pytest.mark.parametrize("name", sorted(UNSUPPORTED))
def test_unsupported_primitives_are_named(name):
    system, controller = UNSUPPORTED[name]()
    field = closed_loop_field(system, controller)
    y = jnp.zeros(system.state_dim + controller.init_state().shape[0]).at[0].set(1.0)
    with pytest.raises(fast.Unsupported, match="lu"):
        fast.scalarize(field, jnp.zeros(()), y)


def _rk4_numpy(field, x0, dt, steps):
    """Classical RK4 in NumPy: the independent reference for whole runs."""
    x = np.array(x0, dtype=np.float64)
    for _ in range(steps):
        k1 = field(x)
        k2 = field(x + 0.5 * dt * k1)
        k3 = field(x + 0.5 * dt * k2)
        k4 = field(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * (k2 + k3) + k4)
    return x


def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rigid(R, W, u, k_e=1.0):  # (rigid:tilde:eq)
    return np.r_[(R @ _hat(W) - k_e * R @ (R.T @ R - np.eye(3))).reshape(9), u]


def test_unsupported_closed_loop_falls_back_with_one_warning():
    system, controller = UNSUPPORTED["a controller calling jnp.linalg.solve"]()
    x0 = jnp.asarray(rb.sample_states(0, 1, rate_radius=1.0)[0])
    ts = jnp.linspace(0.0, 0.5, 3)
    integrator = Integrator(ambient.RK4(), diffrax.ConstantStepSize(), 0.05, 16)

    def trace(scalarized):
        return jax.make_jaxpr(
            lambda x: solve(system, controller, x, ts, integrator, scalarized=scalarized)
        )(x0)

    fast._warned.clear()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ours = trace(True)
        trace(True)
    msgs = [str(w.message) for w in caught if "fast batch path" in str(w.message)]
    assert len(msgs) == 1 and "'lu'" in msgs[0]
    # The fallback is the standard path itself (the same compiled call), not an approximation.

    def solve_calls(closed):
        return [str(e.params["jaxpr"]) for e in closed.jaxpr.eqns if "jaxpr" in e.params]

    standard = solve_calls(trace(False))
    assert len(standard) == 1 and solve_calls(ours) == standard


def test_fast_batch_flags_diverged_rows_and_agrees_with_numpy_rk4():
    system, controller = rb.RigidBody(k_e=1.0), rb.PDStabilizer(R0, 4.0, J)
    x0s = rb.sample_states(5, 5, rate_radius=2.0)
    x0s[2, 9:] = [1e300, 0.0, 0.0]  # overflows to inf within a step
    x0s[4, 9:] = [1e200, 1e200, 0.0]
    kw = dict(solver=ambient.RK4(), dt=0.01, progress=False, manifold_tol=None)
    ts = np.linspace(0.0, 2.0, 5)
    ours = ambient.simulate_batch(system, controller, x0s, ts, fast=True, **kw)
    # Overflow to inf is the non_finite status (the reliability statuses survive this path).
    assert ours.non_finite.tolist() == [False, False, True, False, True]
    assert ours.failed.tolist() == [False, False, True, False, True]
    assert np.isnan(ours.t_failure).tolist() == [True, True, False, True, False]

    def field(x):  # (linear:control:rigid)
        R, W = x[:9].reshape(3, 3), x[9:]
        E = R0.T @ R
        z = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        return _rigid(R, W, -4.0 * z - J @ W)

    for i in (0, 1, 3):
        ref = _rk4_numpy(field, x0s[i], 0.01, 200)
        np.testing.assert_allclose(ours.x_final[i], ref, atol=1e-12, rtol=0)


def test_multi_output_fusion_is_an_explicit_opt_in():
    jnp.zeros(1).block_until_ready()  # the backend of this process is running
    with pytest.warns(RuntimeWarning, match="too late"):
        assert ambient.enable_multi_output_fusion() is False
    code = (
        "import os, ambient, jax.numpy as jnp;"
        "assert 'multi_output' not in os.environ.get('XLA_FLAGS', '');"
        "assert ambient.enable_multi_output_fusion();"
        "print(os.environ['XLA_FLAGS'], float(jnp.sum(jnp.arange(4.0))))"
    )
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [
        "--xla_backend_extra_options=xla_cpu_use_multi_output_fusion",
        "6.0",
    ]


def test_large_arrays_are_left_to_the_standard_path():
    table = jnp.arange(2.0 * fast.MAX_SCALARIZED_SIZE)
    with pytest.raises(fast.Unsupported, match="elements"):
        fast.scalarize(lambda t, y: y * jnp.sum(table), jnp.zeros(()), jnp.ones(3))
    # A small product, against NumPy: structural zeros of the operand are skipped exactly.
    A = np.array([[1.0, 0.0, 2.0], [0.0, 3.0, 0.0]])
    x = np.array([0.5, -1.0, 4.0])
    np.testing.assert_array_equal(
        np.asarray(fast.scalarized(lambda x: jnp.asarray(A) @ x)(x)), A @ x
    )


def test_the_one_read_of_a_jax_internal_exists_in_the_installed_jax():
    # enable_multi_output_fusion must know whether JAX's backend has started; no public API
    # says so, and scalarize._backend_started is the one place that reads JAX internals
    # (jax._src.xla_bridge.backends_are_initialized, JAX 0.10.2). A JAX that moves it fails
    # here, not as a silently wrong answer there.
    from jax._src import xla_bridge

    assert jax.__version__ == fast.PROBED_JAX, "re-check _backend_started on this JAX"
    assert callable(xla_bridge.backends_are_initialized)
    jnp.zeros(1).block_until_ready()  # this process has run JAX computations
    assert fast._backend_started() is True
