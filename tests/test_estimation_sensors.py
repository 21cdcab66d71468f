"""Sensors and scenarios of the estimation study, against closed forms and SciPy rotations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ambient
from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios

DEG = np.pi / 180


@pytest.fixture(scope="module")
def bench():
    return jax.jit(lambda k: scenarios.benchmark(k, duration=20.0))(jax.random.PRNGKey(3))


def test_benchmark_truth_is_the_closed_form(bench):
    ts = np.asarray(bench.ts)
    assert ts.shape == (2001,) and abs(ts[1] - 0.01) < 1e-15
    # R(t) = exp(10 deg/s * (t - 2) e3) for t >= 2, identity before (first sample at k = 200).
    for k in (0, 150, 200, 201, 1234, 2000):
        angle = 10 * DEG * 0.01 * max(k - 200, 0)
        want = Rotation.from_rotvec([0, 0, angle]).as_matrix()
        np.testing.assert_allclose(np.asarray(bench.R[k]), want, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(bench.Omega[199]), 0.0)
    np.testing.assert_allclose(np.asarray(bench.Omega[200]), [0, 0, 10 * DEG], atol=1e-15)


def test_benchmark_noise_levels(bench):
    gyro_noise = np.asarray(bench.data.gyro - bench.Omega)
    y = np.asarray(bench.data.directions)
    clean = np.einsum("kji,j->ki", np.asarray(bench.R), [0.0, 0.0, -9.81])
    clean_m = np.einsum("kji,j->ki", np.asarray(bench.R), [0.33, 0.0, -0.95])
    # 6003 samples each: the sample std is within 4% of the truth with overwhelming odds.
    assert abs(gyro_noise.std() / (5 * DEG) - 1) < 0.04
    assert abs((y[:, 0] - clean).std() / 0.4 - 1) < 0.04
    assert abs((y[:, 1] - clean_m).std() / 0.3 - 1) < 0.04
    assert abs(gyro_noise.mean()) < 4 * 5 * DEG / np.sqrt(gyro_noise.size)
    np.testing.assert_array_equal(np.asarray(bench.bias), 0.0)
    # Initial estimate R(0) exp(10 deg N(0, I)), P0 = (10 deg)^2 I.
    np.testing.assert_allclose(np.asarray(bench.P0), (10 * DEG) ** 2 * np.eye(3), rtol=1e-15)
    assert 0 < float(ambient.so3.angle(bench.R0_hat)) < 60 * DEG


def test_scenarios_are_reproducible_from_the_key():
    # One compiled program for all of it: keys 7, 7, 8, then 2000 draws for the bias's spread.
    keys = jnp.concatenate(
        [
            jnp.stack([jax.random.PRNGKey(k) for k in (7, 7, 8)]),
            jax.random.split(jax.random.PRNGKey(0), 2000),
        ]
    )
    scs = jax.jit(jax.vmap(lambda k: scenarios.bias_scenario(k, duration=1.0)))(keys)
    a, b, c = (jax.tree_util.tree_map(lambda v, i=i: v[i], scs) for i in range(3))
    np.testing.assert_array_equal(np.asarray(a.data.gyro), np.asarray(b.data.gyro))
    assert np.abs(np.asarray(a.data.gyro - c.data.gyro)).max() > 1e-3
    # The bias is constant over a run, and drawn with 1 deg/s per axis.
    bias = np.asarray(a.bias)
    np.testing.assert_array_equal(bias, np.broadcast_to(bias[0], bias.shape))
    draws = np.asarray(scs.bias[3:, 0])
    assert abs(draws.std() / DEG - 1) < 0.05


def test_noiseless_sensors_are_exact():
    sc = scenarios.large_error_scenario(jax.random.PRNGKey(1), 90.0, noise=False, duration=3.0)
    np.testing.assert_array_equal(np.asarray(sc.data.gyro), np.asarray(sc.Omega))
    R = np.asarray(sc.R)
    want = np.stack(
        [R.transpose(0, 2, 1) @ [0, 0, -9.81], R.transpose(0, 2, 1) @ [0.33, 0, -0.95]], axis=1
    )
    np.testing.assert_allclose(np.asarray(sc.data.directions), want, atol=1e-14)
    # An initial error of exactly 90 degrees about a random axis.
    err = Rotation.from_matrix(R[0].T @ np.asarray(sc.R0_hat)).magnitude()
    assert abs(err - 90 * DEG) < 1e-12


@pytest.mark.parametrize("angle", [30.0, 179.0])
def test_large_initial_errors_have_their_angle(angle):
    R0 = jax.vmap(lambda k: scenarios.large_error_scenario(k, angle, duration=0.02).R0_hat)(
        jax.random.split(jax.random.PRNGKey(2), 8)
    )
    mags = Rotation.from_matrix(np.asarray(R0)).magnitude()
    np.testing.assert_allclose(mags, angle * DEG, atol=1e-10)


def test_random_walk_bias_walks():
    sensors = est.SensorModel(
        np.eye(3)[:2], np.array([0.1, 0.1]), 0.0, 0.01, "random_walk", 0.0, 0.1
    )
    keys = jax.random.split(jax.random.PRNGKey(0), 400)
    b = jax.vmap(lambda k: est.gyro_samples(k, jnp.zeros((101, 3)), sensors)[1])(keys)
    # A Wiener process: Var b(1 s) = 0.1^2 * 1 s, starting at 0.
    np.testing.assert_array_equal(np.asarray(b[:, 0]), 0.0)
    assert abs(np.asarray(b[:, -1]).std() / 0.1 - 1) < 0.08


def test_sensors_read_any_attitude_trajectory_through_its_layout():
    body = ambient.rigid_body.RigidBody()
    R = Rotation.from_rotvec([[0.1, 0.2, 0.3], [0.0, 0.5, 0.1]]).as_matrix()
    W = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    xs = jnp.concatenate([jnp.asarray(R).reshape(2, 9), jnp.asarray(W)], axis=1)
    Rs, Ws = est.attitude_of(body, xs)
    np.testing.assert_array_equal(np.asarray(Rs), R)
    np.testing.assert_array_equal(np.asarray(Ws), W)


def test_bad_inputs_get_named_errors(bench):
    sensors = scenarios.benchmark_sensors()
    data = bench.data
    est.check_sensor_data(data, sensors)
    short = est.SensorData(data.gyro, data.directions[::2], data.dt)
    with pytest.raises(ambient.SampleRateError, match="2001 samples but .* 1001"):
        est.check_sensor_data(short, sensors)
    with pytest.raises(ambient.SampleRateError, match="dt = 0.01"):
        est.check_sensor_data(est.SensorData(data.gyro, data.directions, 0.02), sensors)
    nan = est.SensorData(data.gyro, data.directions.at[5, 1, 2].set(jnp.nan), data.dt)
    with pytest.raises(ambient.NonFiniteError, match=r"index \(5, 1, 2\)"):
        est.check_sensor_data(nan, sensors)
    with pytest.raises(ambient.NotOnManifoldError, match="R0_hat is not a rotation"):
        est.check_initial_estimate(2 * np.eye(3))
    with pytest.raises(ambient.CovarianceError, match="eigenvalues"):
        est.check_initial_estimate(np.eye(3), np.diag([1.0, 1.0, -1e-3]))
    with pytest.raises(ambient.CovarianceError, match="symmetric"):
        est.check_initial_estimate(np.eye(3), np.array([[1, 0.5, 0], [0, 1, 0], [0, 0, 1.0]]))
    with pytest.raises(ambient.ShapeError, match=r"\(p, 3\)"):
        est.SensorModel(np.ones((2, 2)), np.ones(2), 0.1, 0.01)
