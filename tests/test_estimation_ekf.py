"""The ambient EKF: its autodiff Jacobians against NumPy central differences and closed
forms, its covariance's normal directions, consistency (NEES) and accuracy against the MEKF."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import chi2

import ambient
from ambient import estimation as est

SENSORS = est.benchmark_sensors()
RUNS, DURATION = 20, 30.0


def _fd(fun, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def test_jacobians_match_central_differences():
    f = est.AmbientEKF(SENSORS, estimate_bias=True)
    R = np.asarray(ambient.so3.exp(jnp.array([0.3, -0.2, 0.5])))
    x = np.concatenate(
        [(R + 0.01 * np.arange(9).reshape(3, 3) / 9).reshape(9), [0.01, 0.02, -0.01]]
    )
    H = np.asarray(jax.jacfwd(f.measurement)(jnp.asarray(x)))
    np.testing.assert_allclose(H, _fd(f.measurement, x), atol=1e-8)
    # h = R^T a: d(R^T a)_j / dR_ij = a_i, the closed form.
    a = np.asarray(SENSORS.references[0])
    np.testing.assert_allclose(H[:3, :9], np.kron(a[:, None], np.eye(3)).T, atol=1e-14)

    def flow(y):
        return f.process.vector_field(y, jnp.array([0.1, 0.0, 0.2]))

    J = np.asarray(jax.jacfwd(flow)(jnp.asarray(x)))
    np.testing.assert_allclose(J, _fd(flow, x), atol=1e-7)


@pytest.mark.parametrize("k_e", [1.0, 20.0])
def test_propagation_damps_the_normal_directions_at_2_k_e(k_e):
    # At R = I, omega_m = 0: F = RK4's e^{-2 k_e dt} on the six normal directions, 1 on the
    # three tangent ones.
    f = est.AmbientEKF(SENSORS, k_e=k_e)
    s = f.init(jnp.eye(3), 1e-2 * jnp.eye(3))
    z = -2 * k_e * 0.01
    rk4 = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    F = np.asarray(
        jax.jacfwd(lambda x: est.rk4_step(f.process.vector_field, x, jnp.zeros(3), 0.01))(
            jnp.eye(3).reshape(9)
        )
    )
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(F).real), [rk4] * 6 + [1.0] * 3, atol=1e-12
    )
    # P(0) is the body-frame P0 pushed forward: rank 3, nothing normal, and read back exactly.
    assert float(f.normal_variance(s)) < 1e-18
    np.testing.assert_allclose(np.asarray(f.attitude_covariance(s)), 1e-2 * np.eye(3), atol=1e-15)


@pytest.fixture(scope="module")
def runs():
    keys = jax.random.split(jax.random.PRNGKey(1), RUNS)
    scs = jax.vmap(lambda k: est.benchmark(k, duration=DURATION))(keys)

    def stats(f):
        def one(sc):
            e = f.run(sc.data, sc.R0_hat, sc.P0)

            def at(Rh, P, Rt):
                th = ambient.so3.log(ambient.so3.project(Rh).T @ Rt, tol=None)
                return th @ jnp.linalg.solve(P, th), jnp.linalg.norm(th)

            nees, err = jax.vmap(at)(e.R_hat, e.P, sc.R)
            return nees, err, e.drift

        return [np.asarray(v) for v in jax.jit(jax.vmap(one))(scs)]

    return {"mekf": stats(est.MEKF(SENSORS)), "ekf": stats(est.AmbientEKF(SENSORS))}


@pytest.mark.slow  # NEES over many filter runs
def test_filters_are_consistent(runs):
    # The run-averaged NEES at one time is chi2(3 RUNS) / RUNS for a consistent filter; the
    # time average after 10 s must lie in that (wider-than-needed) 95% band.
    lo, hi = chi2.ppf([0.025, 0.975], 3 * RUNS) / RUNS
    for name in ("mekf", "ekf"):
        nees = runs[name][0][:, 1000:].mean()
        assert lo < nees < hi, (name, nees, lo, hi)


def test_ambient_ekf_is_as_accurate_as_the_mekf(runs):
    rmse = {k: np.sqrt(np.mean(v[1][:, 1000:] ** 2)) for k, v in runs.items()}
    assert rmse["ekf"] < 1.05 * rmse["mekf"], rmse
    assert np.rad2deg(rmse["mekf"]) < 3.0


def test_ekf_estimate_is_pulled_back_to_SO3(runs):
    drift = runs["ekf"][2]
    # The additive update leaves SO(3) at second order; the constraint term pulls back.
    assert drift[:, 1000:].max() < 5e-3 and drift[:, -1].max() < 1e-3


@pytest.mark.parametrize("bias", [False, True])
def test_noiseless_run_from_the_truth_stays_on_it(bias):
    sc = est.large_error_scenario(jax.random.PRNGKey(0), 0.0, noise=False, duration=10.0)
    got = est.AmbientEKF(SENSORS, estimate_bias=bias).run(sc.data, sc.R[0], sc.P0)
    assert np.abs(np.asarray(got.R_hat - sc.R)).max() < 1e-10
