"""The spherical pendulum on TS^2 inside R^6, built with
[``ConstrainedSystem``][ambient.ConstrainedSystem].

A state is ``(q, dq)``, shape ``(6,)``; [``system``][ambient.spherical_pendulum.system] builds the
modified ambient system.
"""

from ._model import LAYOUT as LAYOUT
from ._model import constraint as constraint
from ._model import pack_state as pack_state
from ._model import system as system
from ._model import upright_state as upright_state
