"""Every exception that ambient raises on purpose.

All of them derive from [``AmbientError``][ambient.AmbientError]; those about bad input also derive
from ``ValueError``, so ``except ValueError`` keeps working for callers who do not care.
"""


class AmbientError(Exception):
    """Base class of every error raised by ambient."""


class ShapeError(AmbientError, ValueError):
    """An array has the wrong shape (the message states the expected one)."""


class NonFiniteError(AmbientError, ValueError):
    """An input holds NaN or infinity."""


class NotOnManifoldError(AmbientError, ValueError):
    """A point is farther from its manifold than the tolerance allows."""


class NotRegularError(AmbientError, ValueError):
    """``0`` is not a regular value of a constraint: ``J_f`` lacks rank on M."""


class GainConditionError(AmbientError, ValueError):
    """Controller gains fail the condition that their stability theorem needs."""


class NotEquilibriumError(AmbientError, ValueError):
    """A linearization point is not an equilibrium of the system."""


class NotStabilizableError(AmbientError, ValueError):
    """A linear system has uncontrollable modes outside the open left half-plane."""


class ReferenceTrajectoryError(AmbientError, ValueError):
    """A reference trajectory does not satisfy the system's dynamics or leaves the manifold."""


class SimulationError(AmbientError, RuntimeError):
    """A simulation failed: the solver gave up or the state became non-finite."""


class SweepMismatchError(AmbientError, ValueError):
    """A sweep directory holds the results of a sweep with different parameters."""


class ArgumentError(AmbientError, ValueError):
    """An argument has a value that is never valid (a negative tolerance, ``max_steps=0``, a
    confidence outside ``(0, 1)``); the message names the argument, the value and the fix."""


class ArgumentTypeError(AmbientError, TypeError):
    """An argument has the wrong kind (``None`` as a controller, a tuple as a state, a matrix
    where a scalar is needed, complex gains); the message names the argument."""


class UnstableStepError(AmbientError, ValueError):
    """A fixed step ``dt`` lies outside the solver's stability region for the modes normal to
    M that the constraint term creates (``-2 k_e`` for the rigid body): the run would leave M."""


class SweepFileError(AmbientError, ValueError):
    """A sweep's ``manifest.json`` or chunk file cannot be read or fails its checksum; the
    message names the file."""


class UnsafeCacheError(ArgumentError):
    """A compilation cache folder that someone else could write: group- or world-writable, or
    owned by another user. JAX loads compiled machine code from it, so whoever writes there
    runs code in the next process that uses it; the message names the folder and the fix."""


class PolePlacementError(ArgumentError):
    """Poles that [``place``][ambient.place] cannot assign: a non-finite pole, a complex pole
    without its conjugate, or a pole repeated more often than ``rank(B)``; the message names
    the pole."""


class UnknownKeyError(ArgumentError, KeyError):
    """A name (a state component, a metric, an experiment, a controller, a scenario) is not
    among the known ones; the message lists them. Also a ``KeyError``."""

    def __str__(self) -> str:
        # KeyError quotes its argument; the message reads better as written.
        return str(self.args[0]) if self.args else ""


class SweepNotFoundError(SweepFileError, FileNotFoundError):
    """A sweep directory, its manifest or a chunk file is missing (never written, unfinished, or
    deleted while the sweep ran). Also a ``FileNotFoundError``."""


class FileAccessError(AmbientError, OSError):
    """A file cannot be read or written (a configuration file, a CSV, a figure); the message
    names the path and the cause. Also an ``OSError``."""


class OutputPathError(FileAccessError):
    """A file or directory cannot be written where asked: its directory is missing, a
    directory stands where a file should be (or a file where a directory should be), or the
    target is read-only; the message names the path and the fix. Also an ``OSError``."""


class SweepWriteError(SweepFileError, OSError):
    """The sweep directory stopped taking files while the sweep ran (deleted, replaced by a
    file, made read-only, full). Nothing computed is lost: the sweep finishes in memory, and
    ``result`` holds the [``BatchResult``][ambient.BatchResult] of every trajectory
    (``directory`` is the directory). Also an ``OSError``."""

    def __init__(self, message: str, *, directory=None, result=None):
        super().__init__(message)
        self.directory = directory
        self.result = result


class SweepVanishedError(SweepWriteError, SweepNotFoundError):
    """A [``SweepWriteError``][ambient.SweepWriteError] whose directory was deleted. Also a
    [``SweepNotFoundError``][ambient.SweepNotFoundError] and a ``FileNotFoundError``."""


class MissingDependencyError(AmbientError, ImportError):
    """An optional dependency is not installed; the message names the extra to install. Also an
    ``ImportError``."""


class AmbientWarning(UserWarning):
    """Base class of the warnings ambient issues (chunks recomputed on resume, values the
    sweep fingerprint cannot see)."""


class FastPathWarning(AmbientWarning, RuntimeWarning):
    """The scalarized fast path is not taken (the backend started before the fusion option
    could apply, or the modules do not scalarize) and the standard path runs instead."""


class SampleRateError(AmbientError, ValueError):
    """Sensor streams that an estimator fuses do not share one sample rate (different
    lengths or periods); the message gives both and the fix."""


class CovarianceError(AmbientError, ValueError):
    """A covariance matrix is not symmetric positive definite; the message gives its
    eigenvalues."""


class TuningError(SimulationError):
    """[``ambient.tune``][] stopped: the cost or its gradient is not finite at a step (a closed
    loop failed); the message names the step and the statuses of the trajectories."""
