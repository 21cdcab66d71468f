"""The ambient observer: its design against SciPy's Riccati solver on hand-built matrices, its
basin from 179 degrees on a grid, and the constraint term keeping R_hat on SO(3)."""

from __future__ import annotations

import jax
import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

import ambient
from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios

SENSORS = scenarios.benchmark_sensors()
REFS = np.array([[0.0, 0.0, -9.81], [0.33, 0.0, -0.95]])


def _hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _closed_form(k_e):
    """A and C of the error E = I + D by hand: dD = -k_e (D + D^T), r_i = -D a_i."""
    T = np.zeros((9, 9))  # vec(D^T) = T vec(D), row-major
    for i in range(3):
        for j in range(3):
            T[3 * j + i, 3 * i + j] = 1.0
    A = -k_e * (np.eye(9) + T)
    C = np.vstack([-np.kron(np.eye(3), a[None, :]) for a in REFS])
    return A, C


@pytest.fixture(scope="module")
def observer():
    return est.AmbientObserver.from_design(SENSORS)


@pytest.mark.parametrize("k_e", [1.0, 2.5])
def test_design_is_the_kalman_gain_of_the_ambient_linearization(k_e):
    d = est.design_observer(SENSORS, k_e=k_e)
    A, C = _closed_form(k_e)
    np.testing.assert_allclose(d.linearization.A, A, atol=1e-12)
    np.testing.assert_allclose(d.linearization.B, np.eye(9), atol=1e-12)
    np.testing.assert_allclose(d.C, C, atol=1e-12)
    # The six normal modes at -2 k_e, the three tangent ones at 0.
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(A).real), [-2 * k_e] * 6 + [0] * 3, atol=1e-9
    )
    # Steady-state Kalman gain of the linear error, from SciPy on the hand-built matrices.
    G = np.stack([_hat(e).reshape(9) for e in np.eye(3)], axis=1)
    Q = SENSORS.gyro_std**2 * 0.01 * G @ G.T
    Rw = np.diag(np.repeat(np.array([0.4, 0.3]) ** 2 * 0.01, 3))
    P = scipy.linalg.solve_continuous_are(A.T, C.T, Q, Rw)
    np.testing.assert_allclose(d.gain, -P @ C.T @ np.linalg.inv(Rw), atol=1e-9)
    assert np.all(d.poles.real < 0)
    # The gain corrects along SO(3) only: every correction Gamma is skew.
    Gam = d.gain.T.reshape(6, 3, 3)
    assert np.abs(Gam + Gam.transpose(0, 2, 1)).max() < 1e-9 * np.abs(Gam).max()


def test_design_with_bias_and_with_poles():
    d = est.design_observer(SENSORS, estimate_bias=True)
    assert d.gain.shape == (12, 6) and np.all(d.poles.real < 0)
    # The residuals see 8 of the 9 error directions (n n^T, n = a1 x a2, is invisible and
    # decays at -2 k_e): place the observable ones.
    poles = -np.array([1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5])
    d = est.design_observer(SENSORS, poles=poles)
    np.testing.assert_allclose(np.sort(d.poles.real), np.sort(np.r_[poles, -2.0]), atol=1e-8)


def test_k_e_zero_makes_the_design_ill_posed():
    with pytest.raises(ambient.NotStabilizableError, match="k_e > 0"):
        est.design_observer(SENSORS, k_e=0.0)


def test_noiseless_run_from_the_truth_stays_on_it(observer):
    sc = scenarios.large_error_scenario(jax.random.PRNGKey(0), 0.0, noise=False, duration=20.0)
    got = observer.run(sc.data, sc.R[0])
    assert np.abs(np.asarray(got.R_hat - sc.R)).max() < 1e-10


def test_basin_from_179_degrees_on_a_grid(observer):
    # 14 axes (faces and corners of the cube), 179 degrees each, no noise, 150 s.
    axes = np.array(
        [v for v in np.eye(3)]
        + [-v for v in np.eye(3)]
        + [[i, j, k] for i in (1, -1) for j in (1, -1) for k in (1, -1)],
        dtype=float,
    )
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    sc = scenarios.large_error_scenario(jax.random.PRNGKey(0), 0.0, noise=False, duration=150.0)
    R0 = Rotation.from_rotvec(np.deg2rad(179.0) * axes).as_matrix()
    final = jax.jit(jax.vmap(lambda r: observer.run(sc.data, r).R_hat[-1]))(R0)
    err = Rotation.from_matrix(
        np.asarray(sc.R[-1]).T @ np.array([scipy.linalg.polar(f)[0] for f in np.asarray(final)])
    ).magnitude()
    assert np.rad2deg(err).max() < 0.1, np.rad2deg(err)


def test_constraint_term_keeps_R_hat_on_SO3(observer):
    sc = scenarios.benchmark(jax.random.PRNGKey(5))
    on = observer.run(sc.data, sc.R0_hat)
    off = observer.with_constraint_gain(0.0).run(sc.data, sc.R0_hat)
    # Over 100 s: within 1e-6 of SO(3) with k_e = 1; with k_e = 0 the drift accumulates.
    assert float(on.drift.max()) < 1e-6
    assert float(off.drift[-1]) > 10 * float(on.drift[-1])
    assert float(off.drift[-1]) > float(off.drift[len(off.drift) // 2])
    # And the estimate is the benchmark's: a few degrees after the transient.
    Rp = np.array([scipy.linalg.polar(r)[0] for r in np.asarray(on.R_hat[1000::50])])
    err = Rotation.from_matrix(np.asarray(sc.R[1000::50]).transpose(0, 2, 1) @ Rp).magnitude()
    assert np.rad2deg(np.sqrt(np.mean(err**2))) < 3.0
