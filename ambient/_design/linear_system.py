"""Linear systems ``d(dx)/dt = A dx + B du`` and their controllability structure.

Everything here is NumPy/SciPy on concrete matrices: design happens once, outside ``jit``.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import numpy as np
import scipy.linalg

from .._errors import ArgumentTypeError, ShapeError
from .._validate import concrete_matrix, format_values, shape_str

# Singular values below RANK_RTOL * max(1, ||[A, B]||) count as zero. Autodiff Jacobians are
# exact to rounding (~1e-16), so this separates structure from round-off by orders of
# magnitude; forward differences (errors ~1e-6) land on the wrong side of it.
RANK_RTOL = 1e-9


def _orth(m: np.ndarray, tol: float) -> np.ndarray:
    if m.size == 0:
        return np.zeros((m.shape[0], 0))
    u, s, _ = np.linalg.svd(m, full_matrices=False)
    return u[:, s > tol]


def controllable_subspace(A: np.ndarray, B: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis ``(n, r)`` of the controllable subspace ``span[B, AB, ..., A^{n-1} B]``.

    Built by re-orthogonalised Krylov steps (a staircase), never by forming powers of ``A``.
    """
    V = _orth(B, tol)
    while V.shape[1] < A.shape[0]:
        W = _orth(np.hstack([V, A @ V]), tol)
        if W.shape[1] == V.shape[1]:
            break
        V = W
    return V


@dataclasses.dataclass(frozen=True)
class KalmanDecomposition:
    """An orthogonal change of coordinates ``T = [Vc, Vu]`` with
    ``T^T A T = [[A_c, A_cu], [0, A_u]]`` and ``T^T B = [[B_c], [0]]``.

    ``Vc`` (``(n, r)``) spans the controllable subspace, ``Vu`` (``(n, n - r)``) its
    orthogonal complement; the eigenvalues of ``A_u`` are the uncontrollable modes.
    """

    Vc: np.ndarray
    Vu: np.ndarray
    A_c: np.ndarray
    B_c: np.ndarray
    A_u: np.ndarray


def _fmt_modes(values) -> str:
    return format_values(np.sort_complex(np.asarray(values, dtype=complex)))


class LinearSystem(eqx.Module):
    """A linear(ized) system ``d(dx)/dt = A dx + B du``, with ``dx = x - x0``, ``du = u - u0``.

    **Arguments:**

    - ``A``: shape ``(n, n)``; ``B``: shape ``(n, m)``.
    - ``x0``, ``u0``: the operating point, shapes ``(n,)`` and ``(m,)`` (default zero).
    - ``constraint_jacobian``: ``J_f(x0)``, shape ``(q, n)``, when the system came from one
      with a constraint ``f(x) = 0``; it lets the system tell whether an uncontrollable mode
      is normal to M.
    - ``gain_name``: how errors name the constraint gain (``"k_e"`` for the rigid body).
    """

    A: np.ndarray
    B: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    constraint_jacobian: np.ndarray | None
    gain_name: str = eqx.field(static=True)

    def __init__(
        self, A, B, x0=None, u0=None, *, constraint_jacobian=None, gain_name: str = "the gain"
    ):
        A = np.asarray(A, dtype=np.float64)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ShapeError(f"A must have shape (n, n), got shape {shape_str(A.shape)}.")
        n = A.shape[0]
        A = concrete_matrix("A", A, (n, n))
        B = np.asarray(B, dtype=np.float64)
        if B.ndim != 2 or B.shape[0] != n:
            raise ShapeError(
                f"B must have shape ({n}, m) to match A of shape ({n}, {n}), got shape "
                f"{shape_str(B.shape)}."
            )
        B = concrete_matrix("B", B, B.shape)
        m = B.shape[1]
        self.A = A
        self.B = B
        self.x0 = np.zeros(n) if x0 is None else concrete_matrix("x0", x0, (n,))
        self.u0 = np.zeros(m) if u0 is None else concrete_matrix("u0", u0, (m,))
        if constraint_jacobian is not None:
            J = np.asarray(constraint_jacobian, dtype=np.float64)
            if J.ndim != 2 or J.shape[1] != n:
                raise ShapeError(
                    f"constraint_jacobian must have shape (q, {n}), got shape "
                    f"{shape_str(J.shape)}."
                )
            constraint_jacobian = concrete_matrix("constraint_jacobian", J, J.shape)
        self.constraint_jacobian = constraint_jacobian
        self.gain_name = gain_name

    @property
    def state_dim(self) -> int:
        return self.A.shape[0]

    @property
    def input_dim(self) -> int:
        return self.B.shape[1]

    def _tol(self, rtol: float) -> float:
        return rtol * max(1.0, float(np.linalg.norm(np.hstack([self.A, self.B]), 2)))

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A``, shape ``(n,)``, sorted by real part."""
        return np.sort_complex(np.linalg.eigvals(self.A))

    def kalman_decomposition(self, rtol: float = RANK_RTOL) -> KalmanDecomposition:
        """Split the state space into controllable and uncontrollable parts."""
        Vc = controllable_subspace(self.A, self.B, self._tol(rtol))
        n, r = self.state_dim, Vc.shape[1]
        if r < n:
            full = scipy.linalg.qr(Vc, mode="full")[0] if r else np.eye(n)
            Vu = full[:, r:]
        else:
            Vu = np.zeros((n, 0))
        return KalmanDecomposition(
            Vc=Vc, Vu=Vu, A_c=Vc.T @ self.A @ Vc, B_c=Vc.T @ self.B, A_u=Vu.T @ self.A @ Vu
        )

    def controllability_rank(self, rtol: float = RANK_RTOL) -> int:
        """Dimension of the controllable subspace (``n`` for a controllable system)."""
        return int(controllable_subspace(self.A, self.B, self._tol(rtol)).shape[1])

    def pbh_rank(self, eigenvalue, rtol: float = RANK_RTOL) -> int:
        """Rank of ``[A - lambda I, B]`` (PBH test): below ``n`` iff ``lambda`` is an
        uncontrollable eigenvalue."""
        n = self.state_dim
        M = np.hstack([self.A - complex(eigenvalue) * np.eye(n), self.B])
        s = np.linalg.svd(M, compute_uv=False)
        return int(np.sum(s > self._tol(rtol)))

    def uncontrollable_modes(self, rtol: float = RANK_RTOL) -> np.ndarray:
        """Eigenvalues of the uncontrollable part, with multiplicity, shape ``(n - r,)``.

        Each passes the PBH test: ``rank [A - lambda I, B] < n``.
        """
        return np.sort_complex(np.linalg.eigvals(self.kalman_decomposition(rtol).A_u))

    def controllable_modes(self, rtol: float = RANK_RTOL) -> np.ndarray:
        """Eigenvalues of the controllable part (those feedback can move), shape ``(r,)``."""
        return np.sort_complex(np.linalg.eigvals(self.kalman_decomposition(rtol).A_c))

    def unstable_uncontrollable_modes(self, rtol: float = RANK_RTOL) -> np.ndarray:
        """Uncontrollable eigenvalues with real part ``>= 0`` (to tolerance)."""
        modes = self.uncontrollable_modes(rtol)
        return modes[modes.real >= -self._tol(rtol)]

    def is_stabilizable(self, rtol: float = RANK_RTOL) -> bool:
        """Whether every uncontrollable mode lies in the open left half-plane."""
        return self.unstable_uncontrollable_modes(rtol).size == 0

    def unstable_uncontrollable_directions(self, rtol: float = RANK_RTOL) -> np.ndarray:
        """Left eigen-directions ``w`` (columns, ``(n, k)``) of the uncontrollable modes not in
        the open left half-plane: ``w^T B = 0`` and ``w^T A = Lambda w^T`` on their span."""
        kd = self.kalman_decomposition(rtol)
        if kd.A_u.shape[0] == 0:
            return np.zeros((self.state_dim, 0))
        cut = -self._tol(rtol)
        _, Z, k = scipy.linalg.schur(
            kd.A_u.T.astype(complex), output="complex", sort=lambda z: z.real >= cut
        )
        return kd.Vu @ Z[:, :k]

    def modes_normal_to_manifold(self, rtol: float = RANK_RTOL, atol: float = 1e-6) -> bool:
        """Whether the unstable uncontrollable modes are normal to M at ``x0``.

        That is, their left eigen-directions lie in the row space of ``J_f(x0)``: they measure
        only the constraint violation ``f``, which a positive constraint gain damps.
        ``False`` when there is no such mode or no constraint Jacobian.
        """
        W = self.unstable_uncontrollable_directions(rtol)
        if W.shape[1] == 0 or self.constraint_jacobian is None:
            return False
        N = _orth(self.constraint_jacobian.T, self._tol(rtol))
        residual = float(np.linalg.norm(W - N @ (N.conj().T @ W))) / max(
            float(np.linalg.norm(W)), 1e-300
        )
        return bool(residual < atol)

    def describe_unstabilizable(self, rtol: float = RANK_RTOL) -> str:
        """The message [``ambient.lqr``][] raises with when the system is not stabilizable."""
        bad = self.unstable_uncontrollable_modes(rtol)
        r = self.controllability_rank(rtol)
        msg = (
            f"The linear system is not stabilizable: {bad.size} uncontrollable eigenvalue(s) "
            f"not in the open left half-plane: {_fmt_modes(bad)} (controllable subspace has "
            f"dimension {r} of {self.state_dim})."
        )
        if self.modes_normal_to_manifold(rtol):
            msg += (
                f" These modes are normal to the constraint manifold M (they change only "
                f"f(x)): a positive constraint gain ({self.gain_name} > 0) adds -grad V and "
                f"would make them stable."
            )
        return msg


def linear_system_argument(value) -> LinearSystem:
    """``value`` (the ``linear_system`` argument of a design function) if it is a
    [``LinearSystem``][ambient.LinearSystem]; else an
    [``ArgumentTypeError``][ambient.ArgumentTypeError] saying where one comes from."""
    if not isinstance(value, LinearSystem):
        raise ArgumentTypeError(
            f"linear_system must be an ambient.LinearSystem (e.g. from ambient.linearize, or "
            f"LinearSystem(A, B)), got {type(value).__name__}."
        )
    return value
