"""The ambient EKF: its autodiff Jacobians against NumPy central differences and closed
forms, its covariance's normal directions, consistency (NEES) and accuracy against the MEKF."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

import ambient
from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios

SENSORS = scenarios.benchmark_sensors()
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
    scs = jax.vmap(lambda k: scenarios.benchmark(k, duration=DURATION))(keys)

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


@pytest.mark.slow  # RMSE over many filter runs (the module fixture, 11 s)
def test_ambient_ekf_is_as_accurate_as_the_mekf(runs):
    rmse = {k: np.sqrt(np.mean(v[1][:, 1000:] ** 2)) for k, v in runs.items()}
    assert rmse["ekf"] < 1.05 * rmse["mekf"], rmse
    assert np.rad2deg(rmse["mekf"]) < 3.0


@pytest.mark.slow  # reads the filter runs
def test_ekf_estimate_is_pulled_back_to_SO3(runs):
    drift = runs["ekf"][2]
    # The update is a flow tangent to SO(3): only RK4's error leaves it, from the first step.
    assert drift.max() < 1e-6 and drift[:, 1000:].max() < 1e-8


def _rk4_gain(z):
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


@pytest.mark.parametrize("angle_deg", [5.0, 35.0, 90.0])
def test_correction_flow_is_a_rotation_up_to_rk4s_error(angle_deg):
    # M = p(hat(theta)/n)^n with p RK4's polynomial: its singular values are |p(i x)|^n on the
    # plane turned (x = |theta|/n) and 1 on the axis, so ||M^T M - I|| = sqrt(2) |1 - |p|^2n|.
    f = est.AmbientEKF(SENSORS)
    n = f.update_substeps
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    theta = np.deg2rad(angle_deg) * axis
    M = np.asarray(f.correction_flow(jnp.asarray(theta)))
    x = np.deg2rad(angle_deg) / n
    expected = np.sqrt(2) * (1 - abs(_rk4_gain(1j * x)) ** (2 * n))
    np.testing.assert_allclose(
        np.linalg.norm(M.T @ M - np.eye(3)), expected, rtol=1e-6, atol=1e-14
    )
    # And it is exp(hat(theta)) to RK4's local error, n (|theta| / n)^5 / 120 or less.
    exact = Rotation.from_rotvec(theta).as_matrix()
    assert np.abs(M - exact).max() < n * x**5 / 120 * 2


def test_update_without_innovation_is_the_prediction():
    # Directions equal to the predicted measurement: theta = 0, M = I exactly, R_hat unmoved.
    f = est.AmbientEKF(SENSORS, estimate_bias=True)
    R0 = ambient.so3.exp(jnp.array([0.3, -0.2, 0.5]))
    s = f.init(R0, 1e-2 * jnp.eye(3))
    w = jnp.array([0.1, 0.0, 0.2])
    x_pred = est.rk4_step(f.process.vector_field, f.process.layout.pack(s.R, s.b), w, SENSORS.dt)
    y = f.measurement(x_pred).reshape(-1, 3)
    got = f.step(s, w, y)
    np.testing.assert_array_equal(np.asarray(got.R), np.asarray(x_pred[:9].reshape(3, 3)))
    np.testing.assert_array_equal(np.asarray(got.b), np.zeros(3))


def test_first_update_is_the_mekfs_to_rk4s_error():
    # From the same prior, P pushed forward, the ambient gain on the tangent space is the
    # MEKF's (H T = [hat(R^T a_i)]): the flow update lands where R exp(dtheta) does, to the
    # flow's RK4 error; the additive update R + R hat(dtheta) would be off by |dtheta|^2 / 2.
    sc = scenarios.benchmark(jax.random.PRNGKey(3), duration=0.05)
    ekf, mekf = est.AmbientEKF(SENSORS), est.MEKF(SENSORS)
    a = ekf.step(ekf.init(sc.R0_hat, sc.P0), sc.data.gyro[0], sc.data.directions[1])
    b = mekf.step(mekf.init(sc.R0_hat, sc.P0), sc.data.gyro[0], sc.data.directions[1])
    R0 = (
        np.asarray(sc.R0_hat)
        @ Rotation.from_rotvec(np.asarray(sc.data.gyro[0]) * 0.01).as_matrix()
    )
    step = Rotation.from_matrix(R0.T @ np.asarray(b.R)).magnitude()
    assert step > np.deg2rad(2.0)  # a real correction
    assert np.abs(np.asarray(a.R - b.R)).max() < 1e-8
    assert float(ambient.so3.orthogonality_error(a.R)) < 1e-9


@pytest.fixture(scope="module")
def hundred_seconds():
    keys = jax.random.split(jax.random.PRNGKey(7), 4)
    scs = jax.vmap(lambda k: scenarios.benchmark(k))(keys)

    @eqx.filter_jit
    def estimates(f):
        return jax.vmap(lambda sc: f.run(sc.data, sc.R0_hat, sc.P0).R_hat)(scs)

    return {k_e: np.asarray(estimates(est.AmbientEKF(SENSORS, k_e=k_e))) for k_e in (1.0, 0.0)}


@pytest.mark.slow  # 100-s filter runs (11 s); the flow and damping tests above stay in the everyday run
def test_R_hat_stays_within_1e_6_of_SO3_over_100_s(hundred_seconds):
    def drift(R):
        return np.linalg.norm(np.einsum("...ji,...jk->...ik", R, R) - np.eye(3), axis=(-2, -1))

    on, off = drift(hundred_seconds[1.0]), drift(hundred_seconds[0.0])
    assert on.shape == (4, 10001)
    assert on.max() < 1e-6
    # With k_e = 0 nothing pulls RK4's error back: the drift never decreases beyond rounding
    # (RK4 shrinks R on the plane it turns), and where the first corrections were large it
    # stays far above the level k_e = 1 settles at, from which it has decayed.
    assert np.diff(off, axis=1).min() > -1e-14
    i = int(np.argmax(off[:, 200]))
    assert off[i, -1] > 10 * on[i, -1]
    assert on[i, -1] < 0.1 * on[i, :200].max()


@pytest.mark.parametrize("bias", [False, True])
def test_noiseless_run_from_the_truth_stays_on_it(bias):
    sc = scenarios.large_error_scenario(jax.random.PRNGKey(0), 0.0, noise=False, duration=10.0)
    got = est.AmbientEKF(SENSORS, estimate_bias=bias).run(sc.data, sc.R[0], sc.P0)
    assert np.abs(np.asarray(got.R_hat - sc.R)).max() < 1e-10
