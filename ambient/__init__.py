"""ambient: controller design for systems on manifolds in ambient Euclidean coordinates.

Implements Chang, "Controller Design for Systems on Manifolds in Euclidean Space" (CDC 2017).
float64 is enabled on import.
"""

from . import _config  # noqa: F401  (enables float64 before anything else runs)
from ._batch import BatchResult as BatchResult
from ._constrained import ConstrainedSystem as ConstrainedSystem
from ._controller import AbstractController as AbstractController
from ._controller import AbstractStaticController as AbstractStaticController
from ._design.feedback import StateFeedback as StateFeedback
from ._design.feedback import TimeVaryingStateFeedback as TimeVaryingStateFeedback
from ._design.lqr import lqr as lqr
from ._design.place import place as place
from ._design.schedule import GainSchedule as GainSchedule
from ._design.schedule import euclidean_distance as euclidean_distance
from ._design.schedule import rigid_body_distance as rigid_body_distance
from ._design.schedule import schedule_lqr as schedule_lqr
from ._design.tvlqr import TimeVaryingGain as TimeVaryingGain
from ._design.tvlqr import tvlqr as tvlqr
from ._errors import AmbientError as AmbientError
from ._errors import GainConditionError as GainConditionError
from ._errors import NonFiniteError as NonFiniteError
from ._errors import NotEquilibriumError as NotEquilibriumError
from ._errors import NotOnManifoldError as NotOnManifoldError
from ._errors import NotStabilizableError as NotStabilizableError
from ._errors import ReferenceTrajectoryError as ReferenceTrajectoryError
from ._errors import ShapeError as ShapeError
from ._errors import SimulationError as SimulationError
from ._errors import SweepMismatchError as SweepMismatchError
from ._linear import KalmanDecomposition as KalmanDecomposition
from ._linear import LinearSystem as LinearSystem
from ._linearize import TrajectoryLinearization as TrajectoryLinearization
from ._linearize import linearize as linearize
from ._linearize import linearize_along as linearize_along
from ._report import VerificationReport as VerificationReport
from ._report import binomial_interval as binomial_interval
from ._report import verification_report as verification_report
from ._sampling import sample_ball as sample_ball
from ._sampling import sample_inertia as sample_inertia
from ._sampling import sample_inertia_near as sample_inertia_near
from ._sampling import sample_principal_moments as sample_principal_moments
from ._sampling import sample_rigid_body_states as sample_rigid_body_states
from ._sampling import sample_rotations as sample_rotations
from ._simulate import simulate as simulate
from ._simulate import solve_closed_loop as solve_closed_loop
from ._solvers import RK4 as RK4
from ._sweep import load_batch as load_batch
from ._sweep import simulate_batch as simulate_batch
from ._sweep_cli import run_sweep as run_sweep
from ._system import AbstractSystem as AbstractSystem
from ._trajectory import Trajectory as Trajectory
from .interop.python_control import from_statespace as from_statespace
from .interop.python_control import to_statespace as to_statespace
from .manifolds import so3 as so3
from .manifolds import sphere as sphere
from .models.rigid_body import RigidBody as RigidBody
from .models.rigid_body import pack_state as pack_state
from .models.rigid_body import unpack_state as unpack_state
from .models.rigid_body_control import PDStabilizer as PDStabilizer
from .models.rigid_body_control import PIDStabilizer as PIDStabilizer
from .models.rigid_body_control import TorqueFree as TorqueFree
from .models.rigid_body_control import TrackingCompensatedPD as TrackingCompensatedPD
from .models.rigid_body_control import TrackingCompensatedPID as TrackingCompensatedPID
from .models.rigid_body_control import TrackingPD as TrackingPD
from .models.rigid_body_control import TrackingPDCrossTerm as TrackingPDCrossTerm
from .models.rigid_body_control import pd_matrix as pd_matrix
from .models.rigid_body_control import pid_matrix as pid_matrix
from .models.rigid_body_control import tracking_epsilon_bound as tracking_epsilon_bound
from .models.rigid_body_reference import RigidBodyReference as RigidBodyReference
from .models.rigid_body_reference import constant_reference as constant_reference
from .models.rigid_body_reference import paper_reference as paper_reference
from .models.rigid_body_torque import ComputedTorque as ComputedTorque
from .models.rigid_body_torque import TorqueRigidBody as TorqueRigidBody
from .models.spherical_pendulum import pendulum_constraint as pendulum_constraint
from .models.spherical_pendulum import pendulum_state as pendulum_state
from .models.spherical_pendulum import spherical_pendulum as spherical_pendulum
from .models.spherical_pendulum import upright_state as upright_state

__version__ = "0.1.0"
