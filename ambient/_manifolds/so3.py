"""The rotation group SO(3), as 3x3 matrices inside R^{3x3}.

**Conventions:**
- A rotation is a ``(3, 3)`` array ``R`` with ``R^T R = I`` and ``det R = +1``; it maps body
  coordinates to spatial ones.
- ``hat(w) @ v == cross(w, v)`` (the paper's hat map); ``vee`` is its inverse on so(3).
- A rotation vector ``w`` (shape ``(3,)``) is ``angle * unit_axis``; ``exp(w)`` rotates by
  ``angle`` about ``unit_axis`` right-handedly.
- Quaternions are scalar-first, ``wxyz``.

Every function takes a single point (no leading batch axes): batch with ``jax.vmap``. All
are differentiable, including at angle 0 and angle pi.

**Inputs that are not rotations:**
- ``hat``, ``vee``, ``sym``, ``skew``, ``frobenius_distance``, ``orthogonality_error``,
  ``distance_from_so3``, ``is_rotation`` and ``check`` are defined for every matrix.
- ``project`` projects: any finite matrix gives its nearest rotation.
- ``from_quaternion_wxyz`` and ``from_axis_angle`` normalise: any non-zero finite input is
  accepted; a zero quaternion or axis names no rotation and is refused.
- ``log``, ``as_quaternion_wxyz``, ``angle`` and ``geodesic_distance`` need rotations: a concrete
  argument with ``||R^T R - I|| > tol`` (default ``1e-6``) or ``det R <= 0`` raises
  [``NotOnManifoldError``][ambient.NotOnManifoldError]. Under ``jit``/``vmap`` (where no error can
  be raised per element) a matrix within ``tol`` gets the formula's value, one farther but
  within ``NEAR_TOL`` (0.25) of SO(3) with ``det > 0`` the value at its nearest rotation (the
  polar factor), and anything else NaN, which simulations flag as ``non_finite``. A solver's
  intermediate stages sit slightly off SO(3) however small ``tol`` is, and a controller that
  calls ``log`` there gets the answer of the rotation it approximates; far off it, the formula
  would mislead (``log(2 I) = log(diag(1, 1, -1)) = 0``). ``tol=None`` skips the check and
  computes the formula for any matrix.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.layout import Component
from .._errors import ArgumentError, NotOnManifoldError
from .._linalg import polar3, solve3
from .._validate import check_finite, check_shape, is_concrete, positive_number, random_key

_BATCH_HINT = "Functions in ambient.so3 take one point; batch with jax.vmap."

# Below this angle the Taylor branches of exp/log are used (their error is O(angle^6)).
_SMALL_ANGLE = 1e-3
# Above this angle log recovers the axis from the symmetric part, where sin(angle) -> 0.
_NEAR_PI_COS = -0.9
# How far from SO(3) log, angle, ... accept a matrix as a rotation.
_ROTATION_TOL = 1e-6
NEAR_TOL = 0.25
"""How far from SO(3) (``||R^T R - I||``) a traced matrix may be for ``log``, ``angle``,
``geodesic_distance`` and ``as_quaternion_wxyz`` to answer at its nearest rotation (the polar
factor) rather than NaN: within the reach of the six Newton steps that find it (they converge
from 0.5)."""


def _safe_norm(v):
    # The plain norm has a NaN gradient at 0; this one has gradient 0 there. NaN stays NaN.
    n2 = jnp.dot(v, v)
    zero = n2 == 0
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, n2)))


def _vec3(name, w):
    return check_shape(name, w, (3,), hint=_BATCH_HINT)


def _mat3(name, a):
    return check_shape(name, a, (3, 3), hint=_BATCH_HINT)


def hat(w) -> jax.Array:
    """Skew-symmetric matrix of a vector: ``hat(w) @ v == cross(w, v)``.

    **Arguments:** ``w``, shape ``(3,)``. **Returns:** shape ``(3, 3)``.
    """
    w = _vec3("w", w)
    z = jnp.zeros((), w.dtype)
    return jnp.array(
        [
            [z, -w[2], w[1]],
            [w[2], z, -w[0]],
            [-w[1], w[0], z],
        ]
    )


def vee(a) -> jax.Array:
    """Inverse of [``hat``][ambient.so3.hat], applied to the skew-symmetric part of ``a``.

    ``vee(a) == vee(skew(a))``, so the symmetric part of ``a`` is ignored and
    ``vee(hat(w)) == w`` exactly.

    **Arguments:** ``a``, shape ``(3, 3)``. **Returns:** shape ``(3,)``.
    """
    a = _mat3("a", a)
    return 0.5 * jnp.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


def sym(a) -> jax.Array:
    """Symmetric part ``(a + a^T) / 2`` of a ``(3, 3)`` matrix."""
    a = _mat3("a", a)
    return 0.5 * (a + a.T)


def skew(a) -> jax.Array:
    """Skew-symmetric part ``(a - a^T) / 2`` of a ``(3, 3)`` matrix."""
    a = _mat3("a", a)
    return 0.5 * (a - a.T)


def exp(w) -> jax.Array:
    """Rotation matrix of a rotation vector (Rodrigues' formula).

    **Arguments:** ``w``, shape ``(3,)``: ``angle * unit_axis``.
    **Returns:** ``R``, shape ``(3, 3)``.
    """
    w = _vec3("w", w)
    t2 = jnp.dot(w, w)
    small = t2 < _SMALL_ANGLE**2
    # Safe argument keeps sqrt and its gradient finite on the branch jnp.where discards.
    t2_safe = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(t2_safe)
    a = jnp.where(small, 1.0 - t2 / 6.0 + t2**2 / 120.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0 + t2**2 / 720.0, (1.0 - jnp.cos(t)) / t2_safe)
    k = hat(w)
    return jnp.eye(3, dtype=w.dtype) + a * k + b * (k @ k)


def from_axis_angle(axis, angle) -> jax.Array:
    """Rotation by ``angle`` radians about ``axis`` (shape ``(3,)``, normalised here).

    **Raises:** ``ValueError`` for a zero (or non-finite) axis, which names no direction.
    """
    axis = _vec3("axis", axis)
    norm = jnp.linalg.norm(axis)
    if is_concrete(norm) and not (np.isfinite(float(norm)) and float(norm) > 0):
        raise ArgumentError(f"axis must be a finite non-zero vector, got {np.asarray(axis)}.")
    return exp(axis / norm * angle)


def _require_rotation(fn: str, name: str, a, tol) -> jax.Array | None:
    """``None`` when unchecked, else whether ``a`` is a rotation within ``tol`` (traced);
    raise for a concrete non-rotation."""
    if tol is None:
        return None
    tol = positive_number("tol", tol, allow_zero=True)
    if is_concrete(a):
        err, det = (float(v) for v in distance_from_so3(a))
        if not (err <= tol and det > 0):
            raise NotOnManifoldError(
                f"so3.{fn} needs a rotation, but {name} is not one: ||{name}^T {name} - I|| = "
                f"{err:.3g} (tolerance {tol:.3g}), det {name} = {det:.6g}. Pass "
                f"so3.project({name}) for the nearest rotation, or tol=None for the formula's "
                "value."
            )
    return is_rotation(a, tol)


def _answerable(fn: str, name: str, a, tol) -> tuple[jax.Array, jax.Array | None]:
    """``(m, valid)``: the matrix to evaluate for ``a`` and whether the answer stands
    (``None``: unchecked). A concrete non-rotation raises; a traced ``a`` within ``tol`` is
    itself, one within ``NEAR_TOL`` is its nearest rotation, anything else is not valid."""
    ok = _require_rotation(fn, name, a, tol)
    if ok is None or is_concrete(a):
        return a, ok
    near = is_rotation(a, max(float(tol), NEAR_TOL))
    # The safe argument keeps the discarded branch (and its gradient) finite.
    nearest = polar3(jnp.where(near & ~ok, a, jnp.eye(3, dtype=a.dtype)))
    return jnp.where(ok, a, nearest), near


def _near(fn: str, name: str, a, tol, formula) -> jax.Array:
    """``formula`` of ``a`` as ``_answerable`` gives it, NaN where that is not valid."""
    m, valid = _answerable(fn, name, a, tol)
    return formula(m) if valid is None else jnp.where(valid, formula(m), jnp.nan)


def log(r, tol: float | None = _ROTATION_TOL) -> jax.Array:
    """Rotation vector of a rotation matrix, with angle in ``[0, pi]``.

    Inverse of [``exp``][ambient.so3.exp] for angles below pi. At angle exactly pi both ``w`` and
    ``-w`` are valid; one of them is returned. A concrete ``r`` farther than ``tol`` from SO(3) (or
    with ``det r <= 0``) raises; a traced one is answered at its nearest rotation within
    ``NEAR_TOL``, else NaN (module docstring); ``tol=None`` skips the check.

    **Arguments:** ``r``, shape ``(3, 3)``. **Returns:** ``w``, shape ``(3,)``.

    **Raises:** [``NotOnManifoldError``][ambient.NotOnManifoldError] for a concrete non-rotation.
    """
    r = _mat3("r", r)
    return _near("log", "r", r, tol, _log)


def _log(r):
    s_vec = vee(r)  # sin(angle) * axis
    c = jnp.clip(0.5 * (jnp.trace(r) - 1.0), -1.0, 1.0)  # cos(angle)
    s = _safe_norm(s_vec)
    angle = jnp.arctan2(s, c)

    # Generic and small-angle branch: w = angle / sin(angle) * s_vec.
    small = angle < _SMALL_ANGLE
    s_div = jnp.where(small, 1.0, s)
    a2 = angle**2
    factor = jnp.where(small, 1.0 + a2 / 6.0 + 7.0 * a2**2 / 360.0, angle / s_div)
    w_generic = factor * s_vec

    # Near pi sin(angle) vanishes, so read the axis off sym(r) - c I = (1 - c) n n^T, taking
    # the best-conditioned column and the sign from s_vec.
    b = sym(r) - c * jnp.eye(3, dtype=r.dtype)
    i = jnp.argmax(jnp.diag(b))
    col = b[:, i]
    col_norm2 = jnp.dot(col, col)
    near_pi = c < _NEAR_PI_COS
    col_norm = jnp.sqrt(jnp.where(near_pi & (col_norm2 > 0), col_norm2, 1.0))
    n = col / col_norm
    sign = jnp.where(jnp.dot(n, s_vec) < 0, -1.0, 1.0)
    w_pi = sign * angle * n
    return jnp.where(near_pi, w_pi, w_generic)


def angle(r, tol: float | None = _ROTATION_TOL) -> jax.Array:
    """Rotation angle of ``r`` in ``[0, pi]`` (the geodesic distance from the identity).

    A concrete non-rotation (farther than ``tol``) raises
    [``NotOnManifoldError``][ambient.NotOnManifoldError], a traced one is answered as by
    [``log``][ambient.so3.log]; ``tol=None`` gives ``atan2(|vee(r)|, (tr r - 1) / 2)`` for any matrix."""
    r = _mat3("r", r)
    return _near("angle", "r", r, tol, _angle)


def _angle(r):
    c = jnp.clip(0.5 * (jnp.trace(r) - 1.0), -1.0, 1.0)
    return jnp.arctan2(_safe_norm(vee(r)), c)


def geodesic_distance(r1, r2, tol: float | None = _ROTATION_TOL) -> jax.Array:
    """Angle of the rotation ``r1^T r2``: the bi-invariant geodesic distance, in ``[0, pi]``.

    Both must be rotations within ``tol`` (as for [``angle``][ambient.so3.angle]); ``tol=None``
    computes the angle of ``r1^T r2`` by the formula for any matrices."""
    r1 = _mat3("r1", r1)
    r2 = _mat3("r2", r2)
    m1, ok1 = _answerable("geodesic_distance", "r1", r1, tol)
    m2, ok2 = _answerable("geodesic_distance", "r2", r2, tol)
    d = _angle(m1.T @ m2)
    return d if ok1 is None or ok2 is None else jnp.where(ok1 & ok2, d, jnp.nan)


def component(name: str) -> Component:
    """A state [``Component``][ambient.Component] holding a rotation matrix, shape ``(3, 3)``,
    measured by the geodesic angle on SO(3) (in ``"rad"``).

    The distance is [``geodesic_distance``][ambient.so3.geodesic_distance] unchecked
    (``tol=None``): a state off SO(3) (started there, or drifting) still gets the formula's
    value.
    """
    return Component(name, (3, 3), _component_distance, "rad")


def _component_distance(a, b) -> jax.Array:
    return geodesic_distance(a, b, tol=None)


def frobenius_distance(r1, r2) -> jax.Array:
    """Frobenius norm ``||r1 - r2||``; at most ``2 sqrt(2)`` on SO(3) (Lemma ``lemma:prelim``).

    Its gradient at ``r1 == r2`` is 0 rather than NaN.
    """
    r1 = _mat3("r1", r1)
    r2 = _mat3("r2", r2)
    return _safe_norm((r1 - r2).ravel())


def orthogonality_error(a) -> jax.Array:
    """``||a^T a - I||`` (Frobenius): zero exactly on the orthogonal group O(3).

    Its gradient on O(3) is 0 rather than NaN.
    """
    a = _mat3("a", a)
    return _safe_norm((a.T @ a - jnp.eye(3, dtype=a.dtype)).ravel())


def project(a) -> jax.Array:
    """Nearest rotation to ``a`` in the Frobenius norm (polar decomposition, via SVD).

    Defined for every finite matrix (a singular one gets one of its nearest rotations).

    **Arguments:** ``a``, shape ``(3, 3)``. **Returns:** a rotation, shape ``(3, 3)``.

    **Raises:** [``NonFiniteError``][ambient.NonFiniteError] for a concrete ``a`` holding NaN or
    inf.
    """
    a = _mat3("a", a)
    check_finite("a", a)
    return _project(a)


@jax.custom_jvp
def _project(a):
    u, _, vt = jnp.linalg.svd(a)
    d = jnp.sign(jnp.linalg.det(u @ vt))
    d = jnp.where(d == 0, 1.0, d)
    return u @ jnp.diag(jnp.array([1.0, 1.0, d], dtype=a.dtype)) @ vt


@_project.defjvp
def _project_jvp(primals, tangents):
    # Differentiating through the SVD gives NaN wherever singular values repeat, i.e. at
    # every rotation. Instead: a = q p with p = q^T a symmetric, so dq = q hat(w) where
    # skew(q^T da) = (hat(w) p + p hat(w)) / 2 = hat((tr(p) I - p) w) / 2.
    (a,), (da,) = primals, tangents
    q = _project(a)
    p = sym(q.T @ a)
    m = jnp.trace(p) * jnp.eye(3, dtype=a.dtype) - p
    w = solve3(m, 2.0 * vee(q.T @ da))  # no batched LAPACK solve under vmap (_linalg.py)
    return q, q @ hat(w)


def from_quaternion_wxyz(q) -> jax.Array:
    """Rotation matrix of a quaternion ``(w, x, y, z)``, shape ``(4,)``, normalised here (any
    non-zero quaternion is accepted).

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a concrete zero quaternion (it names
    no rotation; traced, it gives NaN) and [``NonFiniteError``][ambient.NonFiniteError] for NaN or
    inf.
    """
    q = check_shape("q", q, (4,), hint=_BATCH_HINT)
    check_finite("q", q)
    if is_concrete(q) and not float(jnp.linalg.norm(q)) > 0:
        raise ArgumentError(
            "q must be a non-zero quaternion (w, x, y, z); zero names no rotation."
        )
    q = q / jnp.linalg.norm(q)
    w, x, y, z = q
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def as_quaternion_wxyz(r, tol: float | None = _ROTATION_TOL) -> jax.Array:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix, shape ``(4,)``.

    A non-rotation is treated as by [``log``][ambient.so3.log] (raises if concrete; traced,
    the nearest rotation's within ``NEAR_TOL``, else NaN)."""
    w = log(r, tol)
    t = _safe_norm(w)
    t_safe = jnp.where(t > 0, t, 1.0)
    axis_scale = jnp.where(t > 0, jnp.sin(0.5 * t) / t_safe, 0.5)
    return jnp.concatenate([jnp.cos(0.5 * t)[None], axis_scale * w])


def random(key) -> jax.Array:
    """A rotation drawn uniformly (Haar measure) on SO(3).

    **Arguments:** ``key``: a ``jax.random`` key, or an ``int`` seed.
    **Returns:** shape ``(3, 3)``. For ``N`` draws, ``jax.vmap(so3.random)(jax.random.split(key, N))``.
    """
    key = random_key(key)  # an int seed too; booleans and seeds past int64 refused
    # A standard normal in R^4, normalised, is uniform on S^3, and S^3 -> SO(3) is Haar.
    q = jax.random.normal(key, (4,), dtype=jnp.float64)
    return from_quaternion_wxyz(q)


def distance_from_so3(a) -> tuple[jax.Array, jax.Array]:
    """``(||a^T a - I||, det a)``: how far ``a`` is from being a rotation."""
    a = _mat3("a", a)
    return orthogonality_error(a), jnp.linalg.det(a)


def is_rotation(a, tol: float = 1e-9) -> jax.Array:
    """``True`` where ``||a^T a - I|| <= tol`` and ``det a > 0``."""
    if isinstance(tol, int | float):
        tol = positive_number("tol", tol, allow_zero=True)
    err, det = distance_from_so3(a)
    return (err <= tol) & (det > 0)


def check(a, tol: float = 1e-9, *, name: str = "R") -> jax.Array:
    """Return ``a`` if it is a rotation within ``tol``; raise
    [``NotOnManifoldError``][ambient.NotOnManifoldError] if not.

    The error states ``||a^T a - I||`` and ``det a``. Value checks need a concrete array; a
    traced ``a`` (inside ``jit``/``vmap``) has only its shape checked.
    """
    a = _mat3(name, a)
    tol = positive_number("tol", tol, allow_zero=True)
    if is_concrete(a):
        err, det = (float(v) for v in distance_from_so3(a))
        if not np.isfinite(err) or err > tol or det <= 0:
            raise NotOnManifoldError(
                f"{name} is not a rotation matrix: ||{name}^T {name} - I|| = {err:.3g} "
                f"(tolerance {tol:.3g}), det {name} = {det:.6g}."
            )
    return a
