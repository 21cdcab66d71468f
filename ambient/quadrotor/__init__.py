"""Lee's quadrotor on SE(3) inside R^18: model, flat references, Lee's geometric controller and
the ambient LQR and TV-LQR designs. Lee 2010's two cases and the Monte-Carlo comparison are
experiments ([``ambient.experiments``][]).

A state is a flat array of shape ``(18,)``, ``(x, v, R.reshape(9), Omega)`` (Lee's frame, ``e3``
down): use [``pack_state``][ambient.quadrotor.pack_state] and
[``unpack_state``][ambient.quadrotor.unpack_state]. The input is ``(f, M)``, shape ``(4,)``.
"""

from ._design import default_weights as default_weights
from ._design import hover_bandwidth as hover_bandwidth
from ._design import hover_linearization as hover_linearization
from ._design import hover_lqi as hover_lqi
from ._design import hover_lqr as hover_lqr
from ._design import tracking_tvlqr as tracking_tvlqr
from ._design import vehicle_time_scale as vehicle_time_scale
from ._lee import LeeController as LeeController
from ._model import E3 as E3
from ._model import LAYOUT as LAYOUT
from ._model import Quadrotor as Quadrotor
from ._model import allocation_matrix as allocation_matrix
from ._model import attitude_error as attitude_error
from ._model import hover_state as hover_state
from ._model import pack_state as pack_state
from ._model import unpack_state as unpack_state
from ._reference import FlatReference as FlatReference
from ._reference import HarmonicPosition as HarmonicPosition
from ._reference import PlanarHeading as PlanarHeading
from ._reference import frame_from_thrust_axis as frame_from_thrust_axis
from ._reference import hover_reference as hover_reference
from ._reference import lee_case1_reference as lee_case1_reference
from ._sensing import MAGNETIC_FIELD as MAGNETIC_FIELD
from ._sensing import mocap_sensors as mocap_sensors
from ._sensing import navigation_ekf as navigation_ekf
from ._tuning import HoverLQRWeights as HoverLQRWeights
from ._tuning import LeeGains as LeeGains
