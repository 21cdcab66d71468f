"""The baselines against independent NumPy transcriptions on a recorded sensor sequence.

The transcriptions carry the attitude as a unit quaternion (scalar first, Hamilton product),
where the library carries a rotation matrix, and integrate with the quaternion exponential;
their matrices come from SciPy. Matching to 1e-12 over 400 steps checks every formula.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ambient
from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios

STEPS = 400


@pytest.fixture(scope="module")
def recording():
    sc = scenarios.bias_scenario(jax.random.PRNGKey(11), duration=STEPS * 0.01)
    sensors = scenarios.benchmark_sensors(bias_std=np.deg2rad(1.0))
    return sc, sensors


def qmul(p, q):
    w1, v1, w2, v2 = p[0], p[1:], q[0], q[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def qexp(theta):
    a = np.linalg.norm(theta)
    if a < 1e-12:
        return np.concatenate([[1.0], 0.5 * theta])
    return np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * theta / a])


def qmat(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


def q_of(R):
    x, y, z, w = Rotation.from_matrix(np.asarray(R)).as_quat()
    return np.array([w, x, y, z])


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def numpy_mahony(gyro, ys, refs, q0, dt, kP=1.0, kI=0.3):
    """Mahony 2008 eq. (32): omega_mes = sum v_i x v_hat_i on normalised directions, after
    the gyro prediction."""
    q, b, out = q0.copy(), np.zeros(3), [qmat(q0)]
    a = refs / np.linalg.norm(refs, axis=1, keepdims=True)
    for k in range(1, len(gyro)):
        q = qmul(q, qexp((gyro[k - 1] - b) * dt))
        R = qmat(q)
        w_mes = sum(
            np.cross(y / np.linalg.norm(y), R.T @ ai) for y, ai in zip(ys[k], a, strict=True)
        )
        q = qmul(q, qexp(kP * w_mes * dt))
        b = b - kI * w_mes * dt
        out.append(qmat(q))
    return np.array(out), b


def numpy_mekf(gyro, ys, refs, stds, gyro_std, q0, P0, dt, bias=False):
    """Markley 2003, with the error quaternion q = q_hat (x) dq(dtheta) and a 6-state option."""
    n = 6 if bias else 3
    q, b = q0.copy(), np.zeros(3)
    P = P0 if not bias else np.block([[P0, np.zeros((3, 3))], [np.zeros((3, 3)), np.eye(3) * 0]])
    if bias:
        P[3:, 3:] = np.deg2rad(1.0) ** 2 * np.eye(3)
    Rm = np.diag(np.repeat(np.asarray(stds) ** 2, 3))
    out, covs = [qmat(q)], [P[:3, :3].copy()]
    for k in range(1, len(gyro)):
        w = gyro[k - 1] - b
        dq = qexp(w * dt)
        q = qmul(q, dq)
        F = np.eye(n)
        F[:3, :3] = qmat(dq).T
        G = np.zeros((n, n))
        G[:3, :3] = (gyro_std * dt) ** 2 * np.eye(3)
        if bias:
            F[:3, 3:] = -dt * np.eye(3)
        P = F @ P @ F.T + G
        R = qmat(q)
        h = np.concatenate([R.T @ a for a in refs])
        H = np.zeros((3 * len(refs), n))
        for i, a in enumerate(refs):
            H[3 * i : 3 * i + 3, :3] = skew(R.T @ a)
        S = H @ P @ H.T + Rm
        K = P @ H.T @ np.linalg.inv(S)
        dx = K @ (ys[k].reshape(-1) - h)
        A = np.eye(n) - K @ H
        P = A @ P @ A.T + K @ Rm @ K.T
        q = qmul(q, qexp(dx[:3]))
        q = q / np.linalg.norm(q)
        if bias:
            b = b + dx[3:]
        out.append(qmat(q))
        covs.append(P[:3, :3].copy())
    return np.array(out), b, np.array(covs)


def _np(sc):
    return np.asarray(sc.data.gyro), np.asarray(sc.data.directions), np.asarray(sc.R0_hat)


def test_mahony_matches_a_numpy_transcription(recording):
    sc, sensors = recording
    gyro, ys, R0 = _np(sc)
    got = est.Mahony(sensors).run(sc.data, sc.R0_hat)
    want_R, want_b = numpy_mahony(gyro, ys, np.asarray(sensors.references), q_of(R0), 0.01)
    np.testing.assert_allclose(np.asarray(got.R_hat), want_R, atol=1e-12, rtol=0)
    np.testing.assert_allclose(np.asarray(got.b_hat[-1]), want_b, atol=1e-12, rtol=0)
    assert np.isnan(np.asarray(got.P)).all()  # an observer carries no covariance


@pytest.mark.parametrize("bias", [False, True])
def test_mekf_matches_a_numpy_transcription(recording, bias):
    sc, sensors = recording
    gyro, ys, R0 = _np(sc)
    got = est.MEKF(sensors, estimate_bias=bias).run(sc.data, sc.R0_hat, sc.P0)
    want_R, want_b, want_P = numpy_mekf(
        gyro,
        ys,
        np.asarray(sensors.references),
        np.asarray(sensors.direction_std),
        sensors.gyro_std,
        q_of(R0),
        np.asarray(sc.P0),
        0.01,
        bias,
    )
    np.testing.assert_allclose(np.asarray(got.R_hat), want_R, atol=1e-12, rtol=0)
    np.testing.assert_allclose(np.asarray(got.P), want_P, atol=1e-12 * want_P.max(), rtol=0)
    if bias:
        np.testing.assert_allclose(np.asarray(got.b_hat[-1]), want_b, atol=1e-12, rtol=0)


def test_baselines_stay_on_the_truth_without_noise_or_initial_error():
    sc = scenarios.large_error_scenario(jax.random.PRNGKey(0), 0.0, noise=False, duration=5.0)
    sensors = scenarios.benchmark_sensors().noiseless()
    for f in (est.Mahony(sensors), est.MEKF(scenarios.benchmark_sensors(), estimate_bias=True)):
        got = f.run(sc.data, sc.R[0])
        err = np.abs(np.asarray(got.R_hat) - np.asarray(sc.R)).max()
        assert err < 1e-12, (type(f).__name__, err)


def test_run_refuses_bad_input(recording):
    sc, sensors = recording
    f = est.Mahony(sensors)
    with pytest.raises(ambient.NotOnManifoldError):
        f.run(sc.data, 1.01 * np.asarray(sc.R0_hat))
    with pytest.raises(ambient.CovarianceError):
        est.MEKF(sensors).run(sc.data, sc.R0_hat, -np.eye(3))
    with pytest.raises(ambient.NonFiniteError, match="gyro"):
        f.run(
            est.SensorData(sc.data.gyro.at[3, 0].set(np.nan), sc.data.directions, 0.01), sc.R0_hat
        )
    with pytest.raises(ambient.SampleRateError):
        f.run(est.SensorData(sc.data.gyro[1:], sc.data.directions, 0.01), sc.R0_hat)
