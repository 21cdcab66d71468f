"""The quadrotor's navigation sensors: an IMU, a motion-capture position fix and a magnetometer,
and the ambient navigation EKF for Lee's frame (issue 19, item 3).

The accelerometer reads the specific force, ``-(f / m) e3`` in the body frame
([``Quadrotor.specific_force``][ambient.quadrotor.Quadrotor.specific_force]), not the gravity
direction: an attitude filter that reads it as ``R^T g`` is wrong on a vehicle that thrusts.
The navigation filter takes it as an input of strapdown kinematics instead. At hover it is along
the thrust axis, so it, the position fix and the gyro leave the heading unobservable; the
magnetometer, a direction 60 degrees below the horizon, fixes it.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentTypeError
from .._validate import describe, standard_deviation
from ..estimation import NavigationEKF, NavigationSensors, SensorModel
from ._model import E3, Quadrotor

#: The magnetic field's direction in Lee's frame (``e1`` north, ``e3`` down): 60 degrees below
#: the horizon (mid-latitudes), unit norm.
MAGNETIC_FIELD = np.array([0.5, 0.0, np.sqrt(0.75)])


def mocap_sensors(
    *,
    position_std: float = 0.01,
    gyro_std: float = 0.005,
    accel_std: float = 0.05,
    magnetometer_std: float = 0.05,
    dt: float = 0.01,
    bias_std: float = 0.0,
) -> NavigationSensors:
    """A motion-capture position fix (1 cm per axis), a MEMS IMU (gyro 0.005 rad/s, accelerometer
    0.05 m/s^2 per axis and sample) and a magnetometer (0.05 on the unit field, about 3 degrees),
    all at ``1 / dt`` (100 Hz); with ``bias_std > 0`` (rad/s) a constant gyro bias drawn per run.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a negative standard deviation or a
    non-positive ``dt``.
    """
    standard_deviation("bias_std", bias_std)  # before it picks the bias model
    try:  # its range is SensorModel's to check (direction_std)
        mag_std = jnp.asarray([magnetometer_std])
    except (TypeError, ValueError, OverflowError):
        raise ArgumentTypeError(
            f"magnetometer_std must be a real number, got {describe(magnetometer_std)}."
        ) from None
    mag = SensorModel(
        jnp.asarray(MAGNETIC_FIELD[None]),
        mag_std,
        gyro_std,
        dt,
        "constant" if bias_std > 0 else "zero",
        bias_std,
    )
    return NavigationSensors(mag, accel_std, position_std)


def navigation_ekf(
    quadrotor: Quadrotor,
    sensors: NavigationSensors | None = None,
    *,
    k_e: float = 1.0,
    estimate_bias: bool = False,
) -> NavigationEKF:
    """The ambient [``NavigationEKF``][ambient.estimation.NavigationEKF] for ``quadrotor``'s
    frame (gravity ``g e3``, ``e3`` down) and ``sensors`` (default
    [``mocap_sensors``][ambient.quadrotor.mocap_sensors])."""
    if not isinstance(quadrotor, Quadrotor):
        raise ArgumentTypeError(
            f"quadrotor must be an ambient.quadrotor.Quadrotor, got {describe(quadrotor)}."
        )
    sensors = mocap_sensors() if sensors is None else sensors
    gravity = jnp.asarray(quadrotor.gravity) * jnp.asarray(E3)
    return NavigationEKF(sensors, gravity, k_e=k_e, estimate_bias=estimate_bias)
