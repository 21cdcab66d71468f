"""ambient: controller design for systems on manifolds in ambient Euclidean coordinates.

Implements Chang, "Controller Design for Systems on Manifolds in Euclidean Space" (CDC 2017).
float64 is enabled on import.

The root holds the generic API, in the order of the data path: model contract -> modified
system -> linearization -> design -> controllers -> simulation -> batch -> report. Each model
is a package of its own and is imported from there only ([``ambient.rigid_body``][],
[``ambient.spherical_pendulum``][], [``ambient.quadrotor``][]), and each manifold has its own
module ([``ambient.so3``][], [``ambient.sphere``][]). The studies that ``ambient reproduce``
runs are [``ambient.experiments``][] (imported on demand: ``from ambient import experiments``).
"""

from . import _config  # noqa: F401  (enables float64 before anything else runs)
from . import estimation as estimation  # noqa: E402
from . import quadrotor as quadrotor  # noqa: E402
from . import rigid_body as rigid_body  # noqa: E402
from . import spherical_pendulum as spherical_pendulum  # noqa: E402

# batch and report
from ._batch.report import VerificationReport as VerificationReport
from ._batch.report import binomial_interval as binomial_interval
from ._batch.report import verification_report as verification_report
from ._batch.result import BatchResult as BatchResult
from ._batch.states import SampledStates as SampledStates
from ._batch.sweep import load_batch as load_batch
from ._batch.sweep import simulate_batch as simulate_batch

# JAX's persistent compilation cache
from ._cache import compilation_cache_dir as compilation_cache_dir
from ._cache import default_cache_dir as default_cache_dir
from ._cache import enable_compilation_cache as enable_compilation_cache

# the contract and the modified system
from ._core.constrained import ConstrainedSystem as ConstrainedSystem
from ._core.controller import AbstractController as AbstractController
from ._core.controller import AbstractExplainingController as AbstractExplainingController
from ._core.controller import AbstractSampledController as AbstractSampledController
from ._core.controller import AbstractStaticController as AbstractStaticController
from ._core.layout import Component as Component
from ._core.layout import StateLayout as StateLayout
from ._core.manifold import AbstractManifold as AbstractManifold
from ._core.manifold import LevelSet as LevelSet
from ._core.manifold import Unconstrained as Unconstrained
from ._core.system import AbstractSystem as AbstractSystem
from ._core.system import AbstractUnboundedSystem as AbstractUnboundedSystem

# linearization and design
from ._design.feedback import StateFeedback as StateFeedback
from ._design.feedback import TimeVaryingStateFeedback as TimeVaryingStateFeedback
from ._design.linear_system import KalmanDecomposition as KalmanDecomposition
from ._design.linear_system import LinearSystem as LinearSystem
from ._design.linearize import TrajectoryLinearization as TrajectoryLinearization
from ._design.linearize import linearize as linearize
from ._design.linearize import linearize_along as linearize_along
from ._design.lqi import IntegralStateFeedback as IntegralStateFeedback
from ._design.lqi import lqi as lqi
from ._design.lqr import lqr as lqr
from ._design.lqr_grad import lqr_gain as lqr_gain
from ._design.lqr_grad import riccati as riccati
from ._design.place import place as place
from ._design.schedule import GainSchedule as GainSchedule
from ._design.schedule import euclidean_distance as euclidean_distance
from ._design.schedule import schedule_lqr as schedule_lqr
from ._design.tvlqr import TimeVaryingGain as TimeVaryingGain
from ._design.tvlqr import tvlqr as tvlqr

# errors
from ._errors import AmbientError as AmbientError
from ._errors import AmbientWarning as AmbientWarning
from ._errors import ArgumentError as ArgumentError
from ._errors import ArgumentTypeError as ArgumentTypeError
from ._errors import CovarianceError as CovarianceError
from ._errors import FastPathWarning as FastPathWarning
from ._errors import FileAccessError as FileAccessError
from ._errors import GainConditionError as GainConditionError
from ._errors import MissingDependencyError as MissingDependencyError
from ._errors import NonFiniteError as NonFiniteError
from ._errors import NotEquilibriumError as NotEquilibriumError
from ._errors import NotOnManifoldError as NotOnManifoldError
from ._errors import NotRegularError as NotRegularError
from ._errors import NotStabilizableError as NotStabilizableError
from ._errors import OutputPathError as OutputPathError
from ._errors import PolePlacementError as PolePlacementError
from ._errors import ReferenceTrajectoryError as ReferenceTrajectoryError
from ._errors import SampleRateError as SampleRateError
from ._errors import ShapeError as ShapeError
from ._errors import SimulationError as SimulationError
from ._errors import SweepFileError as SweepFileError
from ._errors import SweepMismatchError as SweepMismatchError
from ._errors import SweepNotFoundError as SweepNotFoundError
from ._errors import SweepVanishedError as SweepVanishedError
from ._errors import SweepWriteError as SweepWriteError
from ._errors import TuningError as TuningError
from ._errors import UnknownKeyError as UnknownKeyError
from ._errors import UnsafeCacheError as UnsafeCacheError
from ._errors import UnstableStepError as UnstableStepError

# manifolds (one module each: ambient.so3, ambient.sphere) and their samplers
from ._manifolds import so3 as so3
from ._manifolds import sphere as sphere
from ._manifolds.sampling import sample_ball as sample_ball
from ._manifolds.sampling import sample_rotations as sample_rotations
from ._manifolds.so3_constraint import SO3Constraint as SO3Constraint

# simulation
from ._simulation.options import SolveOptions as SolveOptions
from ._simulation.scalarize import enable_multi_output_fusion as enable_multi_output_fusion
from ._simulation.simulate import simulate as simulate
from ._simulation.simulate import solve_closed_loop as solve_closed_loop
from ._simulation.solvers import RK4 as RK4
from ._simulation.stability import stable_step_limit as stable_step_limit
from ._simulation.status import Status as Status
from ._simulation.trajectory import Trajectory as Trajectory

# the differentiable Monte-Carlo cost and gain tuning
from ._tune.cost import MonteCarloCost as MonteCarloCost
from ._tune.cost import QuadraticCost as QuadraticCost
from ._tune.cost import QuadraticMetricCost as QuadraticMetricCost
from ._tune.cost import trajectory_cost as trajectory_cost
from ._tune.tune import LQRWeights as LQRWeights
from ._tune.tune import Parametrization as Parametrization
from ._tune.tune import TuneResult as TuneResult
from ._tune.tune import tune as tune

# interop with python-control
from .interop.python_control import from_statespace as from_statespace
from .interop.python_control import to_statespace as to_statespace

__version__ = "0.1.0"
