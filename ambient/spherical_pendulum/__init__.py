"""The spherical pendulum on TS^2 inside R^6, built with
[``ConstrainedSystem``][ambient.ConstrainedSystem].

A state is ``(q, dq)``, shape ``(6,)``; [``system``][ambient.spherical_pendulum.system] builds the
modified ambient system.
"""

from .model import LAYOUT as LAYOUT
from .model import constraint as constraint
from .model import pack_state as pack_state
from .model import system as system
from .model import upright_state as upright_state
