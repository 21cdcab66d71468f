"""Conversion between [``LinearSystem``][ambient.LinearSystem] and python-control's ``StateSpace``.

python-control is optional (``pip install "ambient-control[control]"``); it is imported only
when a function here is called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._design.linear_system import LinearSystem
from .._errors import ArgumentError
from .._validate import require


def _control() -> Any:
    return require("control", "control", by="ambient.interop.python_control",
                   name="python-control")  # fmt: skip


def to_statespace(linear_system: LinearSystem, C=None, D=None):
    """A ``control.StateSpace`` with the system's ``A`` and ``B``.

    **Arguments:** ``C`` (default identity, shape ``(n, n)``: the full state is the output)
    and ``D`` (default zero, shape ``(p, m)``).
    """
    control = _control()
    n, m = linear_system.state_dim, linear_system.input_dim
    C = np.eye(n) if C is None else np.asarray(C, dtype=np.float64)
    D = np.zeros((C.shape[0], m)) if D is None else np.asarray(D, dtype=np.float64)
    return control.ss(linear_system.A, linear_system.B, C, D)


def from_statespace(statespace, x0=None, u0=None) -> LinearSystem:
    """A [``LinearSystem``][ambient.LinearSystem] from a continuous-time ``control.StateSpace``
    (its ``C`` and ``D`` are dropped). ``x0``, ``u0``: the operating point (default zero)."""
    dt = getattr(statespace, "dt", 0)
    if dt not in (0, None):
        raise ArgumentError(f"Only continuous-time systems convert (dt = 0); got dt = {dt!r}.")
    return LinearSystem(np.asarray(statespace.A), np.asarray(statespace.B), x0, u0)
