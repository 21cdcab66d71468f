"""The fully actuated rigid body on SO(3) x R^3 inside R^{3x3} x R^3: the paper's example.

A state is a flat array of shape ``(12,)``, ``(R.reshape(9), Omega)``: use
[``pack_state``][ambient.rigid_body.pack_state] and
[``unpack_state``][ambient.rigid_body.unpack_state]. ``RigidBody`` takes the computed-torque input
``u`` of ``(rigid:eq)``; ``TorqueRigidBody`` takes torque, with
[``ComputedTorque``][ambient.rigid_body.ComputedTorque] to drive it.
"""

from ._control import AbstractRestController as AbstractRestController
from ._control import AbstractTrackingController as AbstractTrackingController
from ._control import PDStabilizer as PDStabilizer
from ._control import PIDStabilizer as PIDStabilizer
from ._control import TorqueFree as TorqueFree
from ._control import TrackingCompensatedPD as TrackingCompensatedPD
from ._control import TrackingCompensatedPID as TrackingCompensatedPID
from ._control import TrackingPD as TrackingPD
from ._control import TrackingPDCrossTerm as TrackingPDCrossTerm
from ._control import pd_matrix as pd_matrix
from ._control import pid_matrix as pid_matrix
from ._control import tracking_epsilon_bound as tracking_epsilon_bound
from ._model import LAYOUT as LAYOUT
from ._model import AbstractRigidBody as AbstractRigidBody
from ._model import RigidBody as RigidBody
from ._model import gyroscopic as gyroscopic
from ._model import pack_state as pack_state
from ._model import unpack_state as unpack_state
from ._reference import RigidBodyReference as RigidBodyReference
from ._reference import constant_reference as constant_reference
from ._reference import paper_reference as paper_reference
from ._sampling import sample_inertia as sample_inertia
from ._sampling import sample_inertia_near as sample_inertia_near
from ._sampling import sample_initial_state as sample_initial_state
from ._sampling import sample_principal_moments as sample_principal_moments
from ._sampling import sample_states as sample_states
from ._torque import ComputedTorque as ComputedTorque
from ._torque import TorqueRigidBody as TorqueRigidBody
from ._tuning import CrossTermGains as CrossTermGains
from ._tuning import PDGains as PDGains
from ._tuning import PIDGains as PIDGains
from ._tuning import TrackingPDGains as TrackingPDGains
from ._tuning import epsilon_bound as epsilon_bound
