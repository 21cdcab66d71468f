"""Estimation on the ambient embedding (issue 18): the sensor model, the estimators and the
output-feedback loops.

The sensors act on arrays of rotations and body rates, so they serve any model whose state
holds a rotation. The UKF-M attitude benchmark's scenarios and sensors are experiments, in
[``ambient.experiments``][ambient.experiments] (``benchmark_sensors``, ``scenario``, ...).
"""

from ._estimation.base import AbstractAttitudeEstimator as AbstractAttitudeEstimator
from ._estimation.base import Estimates as Estimates
from ._estimation.base import EstimatorState as EstimatorState
from ._estimation.ekf import AmbientEKF as AmbientEKF
from ._estimation.ekf import correction_flow as correction_flow
from ._estimation.ekf import tangent_basis as tangent_basis
from ._estimation.mahony import Mahony as Mahony
from ._estimation.mekf import MEKF as MEKF
from ._estimation.navigation import NavigationData as NavigationData
from ._estimation.navigation import NavigationEKF as NavigationEKF
from ._estimation.navigation import NavigationEstimates as NavigationEstimates
from ._estimation.navigation import NavigationKinematics as NavigationKinematics
from ._estimation.navigation import NavigationSensors as NavigationSensors
from ._estimation.navigation import NavigationState as NavigationState
from ._estimation.navigation import check_navigation_data as check_navigation_data
from ._estimation.observer import AmbientObserver as AmbientObserver
from ._estimation.observer import ObserverDesign as ObserverDesign
from ._estimation.observer import design_observer as design_observer
from ._estimation.observer import rk4_step as rk4_step
from ._estimation.output_feedback import NavigationFeedback as NavigationFeedback
from ._estimation.output_feedback import OutputFeedback as OutputFeedback
from ._estimation.process import AttitudeErrorSystem as AttitudeErrorSystem
from ._estimation.process import AttitudeKinematics as AttitudeKinematics
from ._estimation.sensors import SensorData as SensorData
from ._estimation.sensors import SensorModel as SensorModel
from ._estimation.sensors import attitude_of as attitude_of
from ._estimation.sensors import check_initial_estimate as check_initial_estimate
from ._estimation.sensors import check_sensor_data as check_sensor_data
from ._estimation.sensors import direction_samples as direction_samples
from ._estimation.sensors import gyro_samples as gyro_samples
from ._estimation.sensors import measure as measure
