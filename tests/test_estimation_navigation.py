"""The ambient navigation EKF (issue 19, item 3): position, velocity and attitude from an IMU
(gyro, specific force), a position fix and a magnetometer, on a hover that turns in yaw, whose
truth is written in closed form with SciPy's rotations (not the filter's process model)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

import ambient
from ambient import estimation as est

DT, N = 0.01, 300
G = 9.81
YAW_RATE = 0.5
MAG = np.array([[0.5, 0.0, np.sqrt(0.75)]])  # a field 60 degrees below the horizon, e3 down
P0 = np.diag([0.05**2] * 3 + [0.1**2] * 3 + [np.deg2rad(5.0) ** 2] * 3)
RUNS = 50


def _sensors(gyro=0.01, mag=0.05, accel=0.05, position=0.01):
    dirs = est.SensorModel(jnp.asarray(MAG), jnp.asarray([mag]), gyro, DT)
    return est.NavigationSensors(dirs, accel, position)


def _truth():
    """Hover at p0 turning about e3 at YAW_RATE: R(t) = Rz(w t), v = 0, and the accelerometer
    reads the specific force -g e3 (thrust balancing gravity in Lee's e3-down frame)."""
    t = np.arange(N + 1) * DT
    Rs = Rotation.from_rotvec(np.outer(YAW_RATE * t, [0.0, 0.0, 1.0])).as_matrix()
    p0 = np.array([1.0, -2.0, -3.0])
    imu = np.tile([0.0, 0.0, YAW_RATE, 0.0, 0.0, -G], (N + 1, 1))
    mags = np.einsum("kji,j->ki", Rs, MAG[0])
    outputs = np.concatenate([np.tile(p0, (N + 1, 1)), mags], axis=1)
    xs = np.concatenate([np.tile(p0, (N + 1, 1)), np.zeros((N + 1, 3)), Rs.reshape(N + 1, 9)], 1)
    return imu, outputs, xs


@pytest.fixture(scope="module")
def ekf():
    return est.NavigationEKF(_sensors(), np.array([0.0, 0.0, G]))


def test_zero_noise_perfect_start_stays_on_the_truth(ekf):
    imu, outputs, xs = _truth()
    run = ekf.run(est.NavigationData(jnp.asarray(imu), jnp.asarray(outputs), DT), xs[0], P0)
    # one RK4 step per sample of a rotation at 0.5 rad/s: truncation ~1e-12 per step
    assert np.max(np.abs(np.asarray(run.xs) - xs)) < 1e-9
    assert float(np.max(run.drift)) < 1e-9


@pytest.fixture(scope="module")
def noisy_runs(ekf):
    imu, outputs, xs = _truth()
    s = ekf.sensors
    imu_std = jnp.asarray([s.directions.gyro_std] * 3 + [s.accel_std] * 3)
    out_std = jnp.asarray([s.position_std] * 3 + [0.05] * 3)
    L0 = np.linalg.cholesky(P0)

    def one(key):
        k1, k2, k3 = jax.random.split(key, 3)
        e0 = L0 @ jax.random.normal(k3, (9,))  # the initial error, drawn from P0
        R0_hat = xs[0, 6:15].reshape(3, 3) @ ambient.so3.exp(-e0[6:9])
        x0 = jnp.concatenate([xs[0, :3] - e0[:3], -e0[3:6], R0_hat.reshape(9)])
        data = est.NavigationData(
            imu + imu_std * jax.random.normal(k1, imu.shape),
            outputs + out_std * jax.random.normal(k2, outputs.shape),
            DT,
        )
        run = ekf.run(data, x0, jnp.asarray(P0))
        errs = jax.vmap(ekf.error)(run.xs, jnp.asarray(xs))
        return errs, run.P, run.drift

    keys = jax.random.split(jax.random.PRNGKey(0), RUNS)
    errs, P, drift = (np.asarray(a) for a in jax.jit(jax.vmap(one))(keys))

    def nees(sl):  # (RUNS, N+1), in NumPy
        e = errs[..., sl]
        return np.einsum("rki,rki->rk", e, np.linalg.solve(P[..., sl, sl], e[..., None])[..., 0])

    return errs, (nees(slice(0, 9)), nees(slice(6, 9))), drift


@pytest.mark.slow  # 50 noisy filter runs (13 s), as the attitude filters' consistency tests
def test_noisy_hover_errors_are_bounded_and_nees_is_consistent(noisy_runs):
    errs, nees, drift = noisy_runs
    late = np.abs(errs[:, N // 2 :])
    # 1 cm fixes at 100 Hz, 0.05 m/s^2 accelerometer, 0.05 magnetometer (unit field)
    assert late[..., :3].max() < 0.02
    assert late[..., 3:6].max() < 0.05
    assert np.degrees(late[..., 6:9].max()) < 2.0
    # R_hat stays near SO(3): only RK4's error in the correction flow leaves it
    assert drift.max() < 1e-6
    # mean NEES over RUNS runs: RUNS * mean ~ chi2(RUNS * d) if the filter is consistent;
    # the two-sided 99% interval at each of three times, for all 9 error coordinates
    # (measured 9.6, 9.0, 8.0) and for the attitude's 3 alone (3.0, 3.3, 2.6). The attitude
    # block catches a gyro noise counted as independent in the two periods each sample bounds:
    # half the random walk's variance, and its NEES grew to 4.3 at 2 s.
    full, att = nees
    for d, mean in ((9, full.mean(axis=0)), (3, att.mean(axis=0))):
        lo, hi = (chi2.ppf(q, RUNS * d) / RUNS for q in (0.005, 0.995))
        for k in (100, 200, 300):
            assert lo < mean[k] < hi, (d, k, mean[k], lo, hi)


def test_bad_input_is_named(ekf):
    imu, outputs, xs = _truth()
    good = est.NavigationData(jnp.asarray(imu), jnp.asarray(outputs), DT)
    with pytest.raises(ambient.ShapeError, match="IMU samples"):
        ekf.run(est.NavigationData(good.imu[:, :3], good.outputs, DT), xs[0], P0)
    with pytest.raises(ambient.ShapeError, match=r"\(N\+1, 6\)"):
        ekf.run(est.NavigationData(good.imu, good.outputs[:, :3], DT), xs[0], P0)
    with pytest.raises(ambient.SampleRateError, match="the IMU has"):
        ekf.run(est.NavigationData(good.imu[:-1], good.outputs, DT), xs[0], P0)
    with pytest.raises(ambient.SampleRateError, match="dt = 0.01"):
        ekf.run(est.NavigationData(good.imu, good.outputs, 0.02), xs[0], P0)
    bad = good.outputs.at[3, 0].set(jnp.nan)
    with pytest.raises(ambient.NonFiniteError, match="output samples"):
        ekf.run(est.NavigationData(good.imu, bad, DT), xs[0], P0)
    with pytest.raises(ambient.ShapeError, match=r"\(15,\)"):
        ekf.run(good, xs[0, :9], P0)
    off = xs[0].copy()
    off[6] = 1.1
    with pytest.raises(ambient.NotOnManifoldError):
        ekf.run(good, off, P0)
    with pytest.raises(ambient.CovarianceError):
        ekf.run(good, xs[0], -P0)
    with pytest.raises(ambient.ShapeError, match=r"\(9, 9\)"):
        ekf.run(good, xs[0], P0[:3, :3])
    with pytest.raises(ambient.ArgumentTypeError, match="NavigationSensors"):
        est.NavigationEKF(ekf.sensors.directions, [0.0, 0.0, G])
    with pytest.raises(ambient.ArgumentError, match="update_substeps"):
        est.NavigationEKF(ekf.sensors, [0.0, 0.0, G], update_substeps=0)
    with pytest.raises(ambient.ShapeError, match="gravity"):
        est.NavigationEKF(ekf.sensors, [0.0, G])
    with pytest.raises(ambient.ArgumentError, match="position_std"):
        est.NavigationSensors(ekf.sensors.directions, 0.05, -0.01)
