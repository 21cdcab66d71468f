"""The fully actuated rigid body on SO(3) x R^3 inside R^{3x3} x R^3: the paper's example.

A state is a flat array of shape ``(12,)``, ``(R.reshape(9), Omega)``: use
[``pack_state``][ambient.rigid_body.pack_state] and
[``unpack_state``][ambient.rigid_body.unpack_state]. ``RigidBody`` takes the computed-torque input
``u`` of ``(rigid:eq)``; ``TorqueRigidBody`` takes torque, with
[``ComputedTorque``][ambient.rigid_body.ComputedTorque] to drive it.
"""

from .control import AbstractRestController as AbstractRestController
from .control import AbstractTrackingController as AbstractTrackingController
from .control import PDStabilizer as PDStabilizer
from .control import PIDStabilizer as PIDStabilizer
from .control import TorqueFree as TorqueFree
from .control import TrackingCompensatedPD as TrackingCompensatedPD
from .control import TrackingCompensatedPID as TrackingCompensatedPID
from .control import TrackingPD as TrackingPD
from .control import TrackingPDCrossTerm as TrackingPDCrossTerm
from .control import pd_matrix as pd_matrix
from .control import pid_matrix as pid_matrix
from .control import tracking_epsilon_bound as tracking_epsilon_bound
from .model import LAYOUT as LAYOUT
from .model import AbstractRigidBody as AbstractRigidBody
from .model import RigidBody as RigidBody
from .model import gyroscopic as gyroscopic
from .model import pack_state as pack_state
from .model import unpack_state as unpack_state
from .reference import RigidBodyReference as RigidBodyReference
from .reference import constant_reference as constant_reference
from .reference import paper_reference as paper_reference
from .sampling import sample_inertia as sample_inertia
from .sampling import sample_inertia_near as sample_inertia_near
from .sampling import sample_initial_state as sample_initial_state
from .sampling import sample_principal_moments as sample_principal_moments
from .sampling import sample_states as sample_states
from .torque import ComputedTorque as ComputedTorque
from .torque import TorqueRigidBody as TorqueRigidBody
from .tuning import CrossTermGains as CrossTermGains
from .tuning import PDGains as PDGains
from .tuning import PIDGains as PIDGains
from .tuning import TrackingPDGains as TrackingPDGains
from .tuning import epsilon_bound as epsilon_bound
