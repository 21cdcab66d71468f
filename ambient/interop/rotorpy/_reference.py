"""A ``rotorpy`` trajectory as an ambient flat reference: its flat outputs sampled, checked
against each other and rebuilt as Hermite interpolants in Lee's frame."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import ArgumentError, ArgumentTypeError, NonFiniteError, ReferenceTrajectoryError
from ..._validate import positive_number
from ...quadrotor._model import Quadrotor
from ...quadrotor._reference import FlatReference
from ._frames import P
from ._spline import PiecewisePolynomial, hermite

_FLAT_KEYS = ("x", "x_dot", "x_ddot", "x_dddot", "x_ddddot", "yaw", "yaw_dot")


class _LeeHeading(eqx.Module):
    yaw: PiecewisePolynomial

    def __call__(self, t) -> jax.Array:
        psi = self.yaw(t)[0]  # rotorpy's yaw about its z up, so -psi about Lee's e3
        return jnp.stack([jnp.cos(psi), -jnp.sin(psi), jnp.zeros_like(psi)])


def sample_flat_outputs(trajectory, ts) -> dict[str, np.ndarray]:
    """``trajectory.update(t)`` at each of ``ts`` (shape ``(N,)``), stacked: ``x`` ...
    ``x_ddddot`` shape ``(N, 3)``, ``yaw``, ``yaw_dot`` (and ``yaw_ddot`` when given) shape
    ``(N,)``, in ``rotorpy``'s frame.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for an object without
    ``update``; [``ArgumentError``][ambient.ArgumentError] for flat outputs that lack a key;
    [``NonFiniteError``][ambient.NonFiniteError] naming the output and the time of the first
    NaN or infinity."""
    if not callable(getattr(trajectory, "update", None)):
        raise ArgumentTypeError(
            f"trajectory must be a rotorpy trajectory with update(t), got {type(trajectory).__name__}."
        )
    outs = [trajectory.update(float(t)) for t in ts]
    missing = [k for k in _FLAT_KEYS if k not in outs[0]]
    if missing:
        raise ArgumentError(f"the trajectory's flat outputs lack {missing}; got {list(outs[0])}.")
    keys = [*_FLAT_KEYS, *(["yaw_ddot"] if "yaw_ddot" in outs[0] else [])]
    flat = {k: np.array([np.asarray(o[k], dtype=np.float64) for o in outs]) for k in keys}
    for k, v in flat.items():  # NaN passes the derivative check (it compares False)
        bad = np.flatnonzero(~np.all(np.isfinite(v.reshape(len(v), -1)), axis=1))
        if bad.size:
            i = int(bad[0])
            raise NonFiniteError(
                f"the trajectory's flat output {k!r} is not finite at t = {float(ts[i]):.6g} s "
                f"({v[i].tolist()!r}; {bad.size} of {len(v)} samples); a reference needs "
                "finite flat outputs: fix the trajectory, or end t_final before it fails."
            )
    return flat


#: How far (relative) a sampled derivative may be from the increment of the one below it
#: ([``check_derivatives``][]).
DERIVATIVE_TOL = 1e-2


def check_derivatives(ts, derivatives, names, *, tol: float = DERIVATIVE_TOL) -> None:
    """Check that sampled derivatives are each other's derivatives: for each order ``k`` with
    two more above it, the corrected trapezoid rule
    ``y_k(t_+) - y_k(t) = h/2 (y_{k+1}(t) + y_{k+1}(t_+)) - h^2/12 (y_{k+2}(t_+) - y_{k+2}(t))``
    (exact to ``O(h^5)``) must hold on every sample interval to ``tol`` times
    ``h max |y_{k+1}|``.

    **Arguments:** ``ts``, shape ``(N,)``; ``derivatives``, shape ``(N, r, d)``; ``names``,
    the ``r`` names of the orders (for the message).

    **Raises:** [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] naming the
    order, the component and the first time where the samples disagree.
    """
    h = np.diff(ts)[:, None]
    D = np.asarray(derivatives)
    for k in reversed(range(D.shape[1] - 2)):  # from the top: a wrong y_j fails at j - 1 first
        y, dy, ddy = D[:, k], D[:, k + 1], D[:, k + 2]
        res = np.diff(y, axis=0) - 0.5 * h * (dy[1:] + dy[:-1]) + h**2 / 12 * np.diff(ddy, axis=0)
        scale = h * (np.max(np.abs(dy), axis=0) + 1e-12)
        bad = np.argwhere(np.abs(res) > tol * scale)
        if bad.size:
            i, j = (int(v) for v in bad[0])
            raise ReferenceTrajectoryError(
                f"the trajectory's {names[k + 1]!r} and {names[k]!r} disagree (one is not the "
                "other's derivative): "
                f"component {j}, on [{ts[i]:.6g}, {ts[i + 1]:.6g}] s, "
                f"{names[k]} changes by {float(np.diff(y, axis=0)[i, j]):.6g} where "
                f"{names[k + 1]} (and {names[k + 2]}) integrate to "
                f"{float(np.diff(y, axis=0)[i, j] - res[i, j]):.6g}. An ambient flat reference "
                "differentiates the position itself, so it needs flat outputs that agree."
            )


def reference_from_rotorpy(
    trajectory, quadrotor: Quadrotor, t_final: float, *, dt: float = 0.1
) -> FlatReference:
    """A ``rotorpy`` trajectory as an ambient [``FlatReference``][ambient.quadrotor.FlatReference]
    in Lee's frame, for ``quadrotor`` (e.g. from [``quadrotor_from_rotorpy``][]).

    The flat outputs are sampled at the knots ``t = 0, dt, ..., >= t_final`` and rebuilt as
    piecewise polynomials ([``hermite``][]) that match them at every knot: position ``P x_r``
    with its four derivatives (degree 9), yaw with ``yaw_dot`` and ``yaw_ddot`` (degree 5;
    degree 3 without ``yaw_ddot``), heading ``b1_d = (cos psi, -sin psi, 0)``. At the knots
    the reference is ``rotorpy``'s to rounding; between them it is the interpolant (on
    ``rotorpy``'s circle with ``dt = 0.1``: position to 1e-15 m, acceleration to 1e-13 m/s^2,
    snap to 2e-9 m/s^4). The knots are not the simulator's 100 Hz steps: four derivatives of a
    piece of length ``h`` magnify the rounding of the samples by about ``1 / h^4``, which at
    ``h = 0.01`` leaves 1e-5 in the snap and a torque reference that jumps.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a bad ``t_final`` or ``dt``,
    what [``sample_flat_outputs``][] raises ([``NonFiniteError``][ambient.NonFiniteError] for
    NaN or infinite flat outputs, before they become a NaN reference), and
    [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] when the sampled
    derivatives disagree with each other ([``check_derivatives``][]).
    """
    t_final = positive_number("t_final", t_final)
    dt = positive_number("dt", dt)
    n = int(np.ceil(t_final / dt - 1e-9))
    ts = dt * np.arange(n + 1)
    flat = sample_flat_outputs(trajectory, ts)
    position = np.stack([flat[k] @ P for k in _FLAT_KEYS[:5]], axis=1)  # (N, 5, 3)
    yaw_keys = ["yaw", "yaw_dot", *(["yaw_ddot"] if "yaw_ddot" in flat else [])]
    yaw = np.stack([flat[k] for k in yaw_keys], axis=1)[:, :, None]
    check_derivatives(ts, position, _FLAT_KEYS[:5])
    check_derivatives(ts, yaw, yaw_keys)
    return FlatReference(hermite(ts, position), _LeeHeading(hermite(ts, yaw)), quadrotor)
