"""Lee's quadrotor on SE(3) inside R^18: model, flat references, Lee's geometric controller and
the ambient LQR and TV-LQR designs. Lee 2010's two cases and the Monte-Carlo comparison are
experiments ([``ambient.experiments``][]).

A state is a flat array of shape ``(18,)``, ``(x, v, R.reshape(9), Omega)`` (Lee's frame, ``e3``
down): use [``pack_state``][ambient.quadrotor.pack_state] and
[``unpack_state``][ambient.quadrotor.unpack_state]. The input is ``(f, M)``, shape ``(4,)``.
"""

from .design import default_weights as default_weights
from .design import hover_bandwidth as hover_bandwidth
from .design import hover_linearization as hover_linearization
from .design import hover_lqi as hover_lqi
from .design import hover_lqr as hover_lqr
from .design import tracking_tvlqr as tracking_tvlqr
from .design import vehicle_time_scale as vehicle_time_scale
from .lee import LeeController as LeeController
from .model import E3 as E3
from .model import LAYOUT as LAYOUT
from .model import Quadrotor as Quadrotor
from .model import allocation_matrix as allocation_matrix
from .model import attitude_error as attitude_error
from .model import hover_state as hover_state
from .model import pack_state as pack_state
from .model import unpack_state as unpack_state
from .reference import FlatReference as FlatReference
from .reference import HarmonicPosition as HarmonicPosition
from .reference import PlanarHeading as PlanarHeading
from .reference import frame_from_thrust_axis as frame_from_thrust_axis
from .reference import hover_reference as hover_reference
from .reference import lee_case1_reference as lee_case1_reference
from .sensing import MAGNETIC_FIELD as MAGNETIC_FIELD
from .sensing import mocap_sensors as mocap_sensors
from .sensing import navigation_ekf as navigation_ekf
from .tuning import HoverLQRWeights as HoverLQRWeights
from .tuning import LeeGains as LeeGains
