"""Derived per-run quantities: ``AbstractSystem.prepare``.

The quadrotor keeps ``A^-1`` and ``J^-1`` as fields. A field replaced with ``eqx.tree_at``,
drawn per row of a batch or traced by ``jax.grad`` must reach the dynamics through them; the
references are a vehicle built anew from the same numbers, and NumPy's solve of Lee's
equations (with its central finite differences for the derivative).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import ambient
from ambient import quadrotor as qr

Q = qr.Quadrotor()
J2 = np.array([[0.05, 0.004, 0.0], [0.004, 0.11, -0.002], [0.0, -0.002, 0.2]])
TS = np.linspace(0.0, 2.0, 5)
X0 = np.asarray(
    qr.pack_state(np.zeros(3), np.zeros(3), np.asarray(ambient.so3.exp(np.array([0.3, -0.2, 0.5]))),
                  np.array([0.5, -1.0, 2.0]))
)  # fmt: skip
LIN = ambient.linearize(Q, qr.hover_state(), Q.hover_input())
LQR = ambient.StateFeedback(ambient.lqr(LIN, np.eye(18), np.eye(4)), LIN.x0, LIN.u0)
OPTS = {"solver": ambient.RK4(), "dt": 0.01}


def _dOmega_numpy(J, Omega, M):
    return np.linalg.solve(J, M - np.cross(Omega, J @ Omega))


def test_a_replaced_inertia_reaches_the_dynamics_of_a_run():
    replaced = eqx.tree_at(lambda q: q.inertia, Q, J2)
    ours = ambient.simulate(replaced, LQR, X0, TS, **OPTS)
    anew = ambient.simulate(qr.Quadrotor(inertia=J2), LQR, X0, TS, **OPTS)
    old = ambient.simulate(Q, LQR, X0, TS, **OPTS)
    np.testing.assert_array_equal(ours.xs, anew.xs)
    assert np.max(np.abs(ours.xs - old.xs)) > 1e-3  # the inertia matters to this run


def test_the_prepared_field_is_lee_s_with_the_new_numbers_and_its_derivative_too():
    Omega, M = np.array([0.5, -1.0, 2.0]), np.array([0.1, -0.2, 0.05])
    x = np.asarray(qr.pack_state(np.zeros(3), np.zeros(3), np.eye(3), Omega))
    u = np.r_[40.0, M]

    def dOmega(J):
        vehicle = eqx.tree_at(lambda q: q.inertia, Q, jnp.asarray(J)).prepare()
        return vehicle.vector_field(x, u)[15:]

    np.testing.assert_allclose(dOmega(J2), _dOmega_numpy(J2, Omega, M), rtol=1e-13)
    h = 1e-6
    for i, j in ((0, 0), (0, 1), (2, 1)):  # symmetric directions: an inertia stays one
        E = np.zeros((3, 3))
        E[i, j] = E[j, i] = 1.0
        _, ad = jax.jvp(dOmega, (jnp.asarray(J2),), (jnp.asarray(E),))
        fd = (_dOmega_numpy(J2 + h * E, Omega, M) - _dOmega_numpy(J2 - h * E, Omega, M)) / (2 * h)
        np.testing.assert_allclose(np.asarray(ad), fd, rtol=1e-6, atol=1e-9)


def test_vehicles_drawn_per_row_of_a_batch_are_each_integrated_with_their_own_inverse():
    masses = (3.0, 4.34, 6.0)
    drawn = [
        eqx.tree_at(lambda q: (q.mass, q.inertia), Q, (jnp.asarray(m), jnp.asarray(J2 * m / 4.34)))
        for m in masses
    ]
    x0s = np.stack([X0] * 3)
    batch = ambient.simulate_batch(drawn, LQR, x0s, TS, chunk_size=2, **OPTS)
    for i, m in enumerate(masses):
        single = ambient.simulate(qr.Quadrotor(mass=m, inertia=J2 * m / 4.34), LQR, X0, TS, **OPTS)
        np.testing.assert_allclose(batch.x_final[i], single.xs[-1], rtol=1e-12, atol=1e-12)
