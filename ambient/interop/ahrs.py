"""The PyPI package ``ahrs`` (its ``Mahony`` and ``EKF``), run as shipped on ambient's sensor
data, for comparison with ambient's estimators.

``ahrs`` is optional (``pip install "ambient-control[ahrs]"``); it is imported only when a
function here is called. Its loops are Python, one sample at a time, so these adapters run one
run at a time on NumPy arrays.

**What the conversions needed** (read from ``ahrs`` 0.4's source):

- Both filters hold a unit quaternion ``q = (w, x, y, z)`` (scalar first) whose
  ``to_DCM()`` maps body to world, as ambient's ``R`` does: ``q`` is ``R`` through SciPy's
  ``Rotation.as_quat`` reordered to scalar first.
- ``ahrs.filters.Mahony.updateMARG`` expects the accelerometer to read the specific force
  (``R^T (0, 0, 1)`` at rest, "up") and builds its magnetic reference from each sample as
  ``(0, |h_xy|, h_z)``: magnetic north along its world ``+y`` (east-north-up). The benchmark's
  world has gravity along ``-z`` and north along ``+x``, so: the accelerometer sample is
  negated, and its world is ambient's turned by ``W = Rz(+90 deg)`` (north ``x -> y``), i.e.
  ``q <-> W R``. Gyro in rad/s, directions in any units (it normalises).
- ``ahrs.filters.EKF(frame="ENU")`` uses ``a_ref = (0, 0, -1)``: its accelerometer model is
  the direction of gravity, as the benchmark's ``R^T g`` is, so no sign flip. Its magnetic
  reference can be given as a vector: the benchmark's ``b / |b|`` in ambient's own world, so
  no frame turn either. Its ``noises`` are variances: the gyro's ``gyro_std^2`` (rad/s)^2 and,
  because it normalises the samples, ``(direction_std_i / |a_i|)^2``. Its covariance is
  the 4x4 covariance of the quaternion's entries: ``P0`` in the body-frame angle maps to it
  through ``J = dq/dtheta``, ``q (x) (0, theta/2)``, and back through ``theta = 4 J^T dq``
  (``ahrs_ekf(..., covariance=True)``), which gives its NEES.
- Both are run through their batch constructors (``gyr=, acc=, mag=, q0=``), which step
  ``Q[t]`` from ``Q[t-1]`` with ``gyr[t]`` and then correct with ``acc[t]``, ``mag[t]``;
  ambient passes the gyro stream shifted by one sample, so ``omega_m[t-1]`` meets ``y[t]`` as
  in its own estimators.
  ``Mahony.updateMARG`` skips the whole step (no correction) when the gyro sample is exactly
  zero, which only noiseless data hit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import GainConditionError, ShapeError
from .._estimation.sensors import (
    SensorData,
    SensorModel,
    check_initial_estimate,
    check_sensor_data,
)
from .._validate import check_bool, positive_number, require

#: ``Rz(+90 deg)``: ambient's benchmark world (north ``+x``) to ``ahrs.Mahony``'s (north ``+y``).
W_MAHONY = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _ahrs() -> Any:
    return require("ahrs", "ahrs", by="ambient.interop.ahrs", name="the ahrs package")


def _quat(R) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R)).as_quat()
    return np.array([w, x, y, z])


def _mats(Q) -> np.ndarray:
    """Rotation matrices of scalar-first quaternions ``Q``, shape ``(K, 4)`` -> ``(K, 3, 3)``."""
    from scipy.spatial.transform import Rotation

    Q = np.asarray(Q)
    return Rotation.from_quat(Q[:, [1, 2, 3, 0]]).as_matrix()


def _previous(gyro) -> np.ndarray:
    """The gyro stream shifted by one sample: ``ahrs`` steps ``Q[t]`` from ``Q[t-1]`` with
    ``gyr[t]``, and ambient's estimators with ``omega_m[t-1]``."""
    return np.concatenate([gyro[:1], gyro[:-1]])


def _inputs(data: SensorData, sensors: SensorModel, R0_hat, P0=None):
    check_sensor_data(data, sensors)
    if sensors.num_directions != 2:
        raise ShapeError(
            f"the ahrs filters fuse one accelerometer and one magnetometer; the sensors "
            f"have {sensors.num_directions} directions."
        )
    R0, P0 = check_initial_estimate(R0_hat, P0)
    return np.asarray(data.gyro), np.asarray(data.directions), np.asarray(R0), P0


def ahrs_mahony(
    data: SensorData,
    sensors: SensorModel,
    R0_hat,
    *,
    k_P: float = 1.0,
    k_I: float = 0.3,
    bias: bool = False,
):
    """``ahrs.filters.Mahony`` (MARG) on ``data``: the attitude estimates in ambient's frame,
    shape ``(N+1, 3, 3)`` (module docstring for the conversions).

    With ``bias=True`` the filter is stepped through its own ``updateMARG``, exactly as its
    batch constructor steps it, and its gyro-bias estimate ``b`` (body frame, rad/s, the
    ``b`` of ``omega_m = Omega + b + n``; it starts at zero) is read after each step.
    **Returns** then ``(R_hat, b_hat)``, shapes ``(N+1, 3, 3)`` and ``(N+1, 3)``.

    **Raises:** what [``AbstractAttitudeEstimator.run``][ambient.estimation.AbstractAttitudeEstimator.run]
    raises for bad data or ``R0_hat``; [``GainConditionError``][ambient.GainConditionError]
    for ``k_P`` not a finite number ``> 0`` or ``k_I`` not ``>= 0``, as
    [``Mahony``][ambient.estimation.Mahony]; [``ArgumentTypeError``][ambient.ArgumentTypeError]
    for a boolean gain or ``bias`` not a bool.
    """
    positive_number("k_P", k_P, what="a finite number > 0", error=GainConditionError)
    positive_number(
        "k_I", k_I, allow_zero=True, what="a finite number >= 0", error=GainConditionError
    )
    bias = check_bool("bias", bias)
    ahrs = _ahrs()
    gyro, ys, R0, _ = _inputs(data, sensors, R0_hat)
    gyr, acc, mag = _previous(gyro), -ys[:, 0], ys[:, 1]
    q0 = _quat(W_MAHONY @ R0)
    options = dict(frequency=1.0 / sensors.dt, k_P=k_P, k_I=k_I)
    if not bias:
        Q = ahrs.filters.Mahony(gyr=gyr, acc=acc, mag=mag, q0=q0, **options).Q
        return np.einsum("ij,kjl->kil", W_MAHONY.T, _mats(Q))
    f = ahrs.filters.Mahony(**options)  # no data: it computes nothing yet
    Q, bs = [q0 / np.linalg.norm(q0)], [np.array(f.b, dtype=float)]
    for t in range(1, len(gyr)):  # the batch constructor's loop
        Q.append(f.updateMARG(Q[-1], gyr[t], acc[t], mag[t]))
        bs.append(np.array(f.b, dtype=float))
    return np.einsum("ij,kjl->kil", W_MAHONY.T, _mats(Q)), np.array(bs)


def quaternion_jacobian(q) -> np.ndarray:
    """``dq/dtheta`` at ``theta = 0`` of ``q (x) (1, theta / 2)`` (Hamilton product, scalar
    first): the body-frame angle ``R exp(theta)`` in the quaternion ``q`` of ``R``, shape
    ``(4, 3)``. For a unit ``q``, ``J^T J = I / 4``, so ``theta = 4 J^T dq``."""
    w, v = q[0], q[1:]
    skew = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return 0.5 * np.vstack([-v[None, :], w * np.eye(3) + skew])


def ahrs_ekf(data: SensorData, sensors: SensorModel, R0_hat, P0=None, *, covariance: bool = False):
    """``ahrs.filters.EKF`` (MARG, ``frame="ENU"``) on ``data``: the attitude estimates in
    ambient's frame, shape ``(N+1, 3, 3)``. ``P0`` (default ``(10 deg)^2 I``, body-frame
    angle) is mapped to the quaternion covariance it keeps.

    With ``covariance=True`` the filter is stepped through its own ``update``, exactly as its
    batch constructor steps it, and its 4x4 quaternion covariance is read after each step and
    mapped to the body-frame angle, ``P_theta = 16 J^T P J``
    (``quaternion_jacobian`` at its estimate; the
    radial direction, which its normalisation removes, drops out). **Returns** then
    ``(R_hat, P_theta)``, shapes ``(N+1, 3, 3)`` each.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for ``covariance`` not a
    bool.
    """
    covariance = check_bool("covariance", covariance)
    ahrs = _ahrs()
    gyro, ys, R0, P0 = _inputs(data, sensors, R0_hat, P0)
    P0 = np.deg2rad(10.0) ** 2 * np.eye(3) if P0 is None else np.asarray(P0)
    refs = np.asarray(sensors.references)
    norms = np.linalg.norm(refs, axis=1)
    var = (np.asarray(sensors.direction_std) / norms) ** 2
    q = _quat(R0)
    J = quaternion_jacobian(q)
    options = dict(
        frequency=1.0 / sensors.dt,
        frame="ENU",
        magnetic_ref=refs[1] / norms[1],
        noises=[sensors.gyro_std**2, var[0], var[1]],
        P=J @ P0 @ J.T + 1e-12 * np.eye(4),
    )
    gyr, acc, mag = _previous(gyro), ys[:, 0], ys[:, 1]
    if not covariance:
        f = ahrs.filters.EKF(gyr=gyr, acc=acc, mag=mag, q0=q, **options)
        return _mats(f.Q)
    # Constructed on the first sample only (it computes nothing more, and knows it is MARG).
    f = ahrs.filters.EKF(gyr=gyr[:1], acc=acc[:1], mag=mag[:1], q0=q, **options)
    Q, Ps = [q / np.linalg.norm(q)], [f.P.copy()]
    for t in range(1, len(gyr)):  # the batch constructor's loop
        Q.append(f.update(Q[-1], gyr[t], acc[t], mag[t]))
        Ps.append(f.P.copy())
    Js = np.array([quaternion_jacobian(q) for q in Q])
    P_theta = 16 * np.einsum("kia,kij,kjb->kab", Js, np.array(Ps), Js)
    return _mats(Q), P_theta
