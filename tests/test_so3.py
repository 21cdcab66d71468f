"""Tests of ambient.so3 against SciPy's Rotation, closed forms and Lemma ``lemma:prelim``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.stats
from conftest import assert_close, matrices, rotation_vectors, rotations, unit_vectors, vectors
from hypothesis import assume, given
from scipy.spatial.transform import Rotation

from ambient import NotOnManifoldError, ShapeError, so3

SQRT8 = 2.0 * np.sqrt(2.0)

# Compiled once; every hypothesis example reuses them.
hat = jax.jit(so3.hat)
vee = jax.jit(so3.vee)
sym = jax.jit(so3.sym)
skew = jax.jit(so3.skew)
exp = jax.jit(so3.exp)
log = jax.jit(so3.log)
angle = jax.jit(so3.angle)
project = jax.jit(so3.project)
frobenius_distance = jax.jit(so3.frobenius_distance)
geodesic_distance = jax.jit(so3.geodesic_distance)
from_quat = jax.jit(so3.from_quaternion_wxyz)
as_quat = jax.jit(so3.as_quaternion_wxyz)
distance_from_so3 = jax.jit(so3.distance_from_so3)
jac_exp = jax.jit(jax.jacfwd(so3.exp))
jac_log = jax.jit(jax.jacfwd(so3.log))
jac_project = jax.jit(jax.jacfwd(so3.project))
jacrev_exp = jax.jit(jax.jacrev(so3.exp))
jacrev_log = jax.jit(jax.jacrev(so3.log))
jacrev_project = jax.jit(jax.jacrev(so3.project))
jac_angle = jax.jit(jax.jacfwd(so3.angle))
grad_angle = jax.jit(jax.grad(so3.angle))
jvp_angle = jax.jit(lambda r, dr: jax.jvp(so3.angle, (r,), (dr,))[1])
random = jax.jit(so3.random)
grad_frobenius = jax.jit(jax.grad(so3.frobenius_distance))
grad_orthogonality = jax.jit(jax.grad(so3.orthogonality_error))


def inner(a, b) -> float:
    """The paper's <A, B> = tr(A^T B)."""
    return float(np.trace(np.asarray(a).T @ np.asarray(b)))


def np_hat(w) -> np.ndarray:
    """hat from its defining property hat(w) v = w x v, built column by column."""
    return np.stack([np.cross(w, e) for e in np.eye(3)], axis=1)


def scipy_exp(w) -> np.ndarray:
    return Rotation.from_rotvec(np.array(w, dtype=np.float64)).as_matrix()


def scipy_angle(r) -> float:
    return float(Rotation.from_matrix(np.array(r, dtype=np.float64)).magnitude())


def central_jacobian(f, x, h):
    """Central finite differences of f at x, shaped out_shape + in_shape."""
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        e = e.reshape(x.shape)
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    out = np.stack(cols, axis=-1)
    return out.reshape(out.shape[:-1] + x.shape)


AXIS = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])


# -- Notation section: sym, skew and commutators -----------------------------------------
@given(matrices())
def test_sym_skew_orthogonal_decomposition(a):
    s, k = np.asarray(sym(a)), np.asarray(skew(a))
    assert_close(s, 0.5 * (a + a.T), atol=1e-15)
    assert_close(k, 0.5 * (a - a.T), atol=1e-15)
    assert_close(s + k, a, atol=1e-14)
    assert abs(inner(s, k)) < 1e-12
    np.testing.assert_array_equal(s, s.T)
    np.testing.assert_array_equal(k, -k.T)


@given(matrices(), matrices())
def test_commutator_parities(a, b):
    def comm(x, y):
        return x @ y - y @ x

    s1, s2 = np.asarray(sym(a)), np.asarray(sym(b))
    k1, k2 = np.asarray(skew(a)), np.asarray(skew(b))
    assert_close(comm(s1, s2), -comm(s1, s2).T, atol=1e-12)  # [Sym, Sym] in Skew
    assert_close(comm(s1, k2), comm(s1, k2).T, atol=1e-12)  # [Sym, Skew] in Sym
    assert_close(comm(k1, k2), -comm(k1, k2).T, atol=1e-12)  # [Skew, Skew] in Skew


# -- Lemma lemma:prelim --------------------------------------------------------------------
@given(vectors(), matrices(), matrices())
def test_lemma_prelim_1_inner_product_invariance(w, a, b):
    r = np.asarray(exp(w))
    ref = inner(a, b)
    scale = 1.0 + np.linalg.norm(a) * np.linalg.norm(b)
    assert abs(inner(r @ a, r @ b) - ref) < 1e-13 * scale
    assert abs(inner(a @ r, b @ r) - ref) < 1e-13 * scale


@given(rotations(), rotations())
def test_lemma_prelim_2_distance_never_exceeds_2_sqrt_2(r1, r2):
    d = float(frobenius_distance(r1, r2))
    assert d <= SQRT8 + 1e-12
    assert_close(d, np.linalg.norm(r1 - r2), rtol=1e-14, atol=1e-15)
    # ||R1 - R2||^2 = 4 - 4 cos(angle of R1^T R2), angle from SciPy.
    theta = scipy_angle(r1.T @ r2)
    assert_close(d**2, 4.0 - 4.0 * np.cos(theta), atol=1e-12)


@given(rotation_vectors(0.0, np.pi))
def test_lemma_prelim_2_distance_from_identity(w):
    theta = np.linalg.norm(w)
    d = float(frobenius_distance(np.eye(3), scipy_exp(w)))
    assert_close(d**2, 4.0 - 4.0 * np.cos(theta), atol=1e-12)


@given(unit_vectors(), rotations())
def test_lemma_prelim_2_maximum_attained_at_angle_pi(n, r):
    # R and R exp(pi hat n) are as far apart as two rotations can be.
    d = float(frobenius_distance(r, r @ scipy_exp(np.pi * n)))
    assert_close(d, SQRT8, rtol=1e-14)


def test_paper_initial_orientation_error_is_maximal():
    # Section on stabilization: ||exp(2pi/3 hat e2) - diag(-1, -1, 1)|| = 2 sqrt 2.
    r0 = np.diag([-1.0, -1.0, 1.0])
    d = float(frobenius_distance(exp(np.array([0.0, 2 * np.pi / 3, 0.0])), r0))
    assert_close(d, SQRT8, rtol=1e-14)


@given(vectors(), vectors())
def test_lemma_prelim_3_hat_inner_product(u, v):
    assert_close(
        inner(hat(u), hat(v)), 2.0 * np.dot(u, v), atol=1e-12 * (1 + np.dot(u, u) + np.dot(v, v))
    )


@given(vectors(), vectors())
def test_lemma_prelim_4_hat_bracket_and_cross(u, v):
    hu, hv = np.asarray(hat(u)), np.asarray(hat(v))
    assert_close(hu @ hv - hv @ hu, np_hat(np.cross(u, v)), atol=1e-11)
    assert_close(hu @ v, np.cross(u, v), atol=1e-12)


def test_hat_matches_the_paper_matrix():
    np.testing.assert_array_equal(
        hat(np.array([1.0, 2.0, 3.0])), [[0.0, -3.0, 2.0], [3.0, 0.0, -1.0], [-2.0, 1.0, 0.0]]
    )


# -- hat / vee -------------------------------------------------------------------------------
@given(vectors())
def test_vee_hat_round_trip(w):
    np.testing.assert_array_equal(vee(hat(w)), w)


@given(matrices())
def test_hat_vee_round_trip_on_skew_and_vee_ignores_sym(a):
    k = a - a.T
    assert_close(hat(vee(k)), k, atol=1e-15)
    assert_close(vee(a), vee(0.5 * (a - a.T)), atol=1e-15)
    assert_close(vee(a + a.T), np.zeros(3), atol=1e-15)


# -- exp / log against SciPy ------------------------------------------------------------------
@given(vectors(10.0))
def test_exp_matches_scipy(w):
    assert_close(exp(w), scipy_exp(w), atol=1e-14)


SMALL = [0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3 * (1 - 1e-9), 1e-3 * (1 + 1e-9), 1e-2]
NEAR_PI = [np.pi - 1e-3, np.pi - 1e-5, np.pi - 1e-6, np.pi - 1e-7, np.pi - 1e-9]
# Either side of log's switch to the near-pi branch (cos(angle) = -0.9).
BRANCH = [np.arccos(-0.9) * (1 - 1e-9), np.arccos(-0.9) * (1 + 1e-9)]


@pytest.mark.parametrize("theta", SMALL + BRANCH + NEAR_PI + [np.pi])
@pytest.mark.parametrize("axis", [AXIS, np.eye(3)[0], np.eye(3)[1], np.eye(3)[2]])
def test_exp_special_angles(theta, axis):
    assert_close(exp(theta * axis), scipy_exp(theta * axis), atol=1e-15)


@pytest.mark.parametrize("theta", SMALL + BRANCH + NEAR_PI)
@pytest.mark.parametrize("axis", [AXIS, np.eye(3)[0], np.eye(3)[2]])
def test_log_special_angles(theta, axis):
    r = scipy_exp(theta * axis)
    ref = Rotation.from_matrix(r).as_rotvec()
    w = np.asarray(log(r))
    assert_close(w, ref, atol=1e-13, rtol=1e-12)
    assert_close(w, theta * axis, atol=1e-13, rtol=1e-12)
    assert_close(angle(r), theta, atol=1e-13, rtol=1e-12)


@pytest.mark.parametrize(
    "r",
    [np.diag([-1.0, -1.0, 1.0]), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0])]
    + [scipy_exp(np.pi * n) for n in (AXIS, np.array([1.0, 1.0, 0.0]) / np.sqrt(2))],
)
def test_log_at_exactly_pi_returns_w_or_minus_w(r):
    w = np.asarray(log(r))
    assert_close(np.linalg.norm(w), np.pi, rtol=1e-14)
    ref = Rotation.from_matrix(r).as_rotvec()
    assert min(np.abs(w - ref).max(), np.abs(w + ref).max()) < 1e-12
    assert_close(scipy_exp(w), r, atol=1e-14)


@given(rotations())
def test_log_matches_scipy(r):
    assert_close(log(r), Rotation.from_matrix(r).as_rotvec(), atol=1e-12)


@given(rotation_vectors(np.pi - 1e-3, np.pi - 1e-12))
def test_log_near_pi_random_axes(w):
    r = scipy_exp(w)
    assert_close(log(r), w, atol=1e-13)
    assert_close(log(r), Rotation.from_matrix(r).as_rotvec(), atol=1e-13)


@given(rotation_vectors(0.0, 2e-3))
def test_log_near_zero_random_axes(w):
    assert_close(log(scipy_exp(w)), w, atol=1e-16)


@given(rotation_vectors(0.0, np.pi - 1e-6))
def test_log_exp_round_trip(w):
    assert_close(log(exp(w)), w, atol=1e-12)


@given(rotations())
def test_exp_log_round_trip(r):
    assert_close(exp(log(r)), r, atol=1e-14)


@given(rotations(), rotations())
def test_angle_and_geodesic_distance_match_scipy(r1, r2):
    assert_close(angle(r1), scipy_angle(r1), atol=1e-12)
    theta = scipy_angle(r1.T @ r2)
    assert_close(geodesic_distance(r1, r2), theta, atol=1e-12)
    assert_close(geodesic_distance(r2, r1), theta, atol=1e-12)


def test_from_axis_angle_normalises_the_axis():
    assert_close(
        jax.jit(so3.from_axis_angle)(np.array([0.0, 3.0, 0.0]), 0.7),
        scipy_exp([0.0, 0.7, 0.0]),
        atol=1e-15,
    )


# -- differentiability ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "theta", [0.0, 1e-12, 1e-6, 1e-4, 0.8, 2.5, np.pi - 1e-3, np.pi - 1e-6, np.pi]
)
def test_exp_jacobian_finite_and_matches_finite_differences(theta):
    w = theta * AXIS
    jf = np.asarray(jac_exp(w))
    jr = np.asarray(jacrev_exp(w))
    assert np.all(np.isfinite(jf)) and np.all(np.isfinite(jr))
    assert_close(jr, jf, atol=1e-14)
    # exp is smooth everywhere; central differences with a step of 1e-6 are good to ~1e-10.
    assert_close(jf, central_jacobian(exp, w, 1e-6), atol=1e-9)


def test_exp_jacobian_at_zero_is_hat_of_the_basis():
    j = np.asarray(jac_exp(np.zeros(3)))
    for i, e in enumerate(np.eye(3)):
        assert_close(j[:, :, i], np_hat(e), atol=1e-15)


@pytest.mark.parametrize("theta", [0.0, 1e-6, 1e-4, 0.8, 2.5, np.pi - 1e-3])
def test_log_jacobian_finite_and_matches_finite_differences(theta):
    r = scipy_exp(theta * AXIS)
    jf = np.asarray(jac_log(r))
    jr = np.asarray(jacrev_log(r))
    assert np.all(np.isfinite(jf)) and np.all(np.isfinite(jr))
    assert_close(jr, jf, atol=1e-12)
    assert_close(jf, central_jacobian(log, r, 1e-7), atol=1e-6)


@pytest.mark.parametrize("theta", [np.pi - 1e-9, np.pi])
def test_log_jacobian_finite_at_pi(theta):
    r = scipy_exp(theta * AXIS)
    assert np.all(np.isfinite(jac_log(r)))
    assert np.all(np.isfinite(jacrev_log(r)))


def test_log_jacobian_at_identity_is_vee():
    # d/dh log(I + h E) at h = 0 is vee(E) for every E (the angle is second order in h).
    j = np.asarray(jac_log(np.eye(3)))
    for i in range(3):
        for k in range(3):
            e = np.zeros((3, 3))
            e[i, k] = 1.0
            assert_close(
                j[:, i, k],
                0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]]),
                atol=1e-15,
            )


@pytest.mark.parametrize("theta", [1e-4, 0.8, 2.5, np.pi - 1e-3, np.pi - 1e-6])
def test_angle_derivative_along_so3_is_the_axis(theta):
    # d/dt angle(R exp(t hat v)) at t = 0 is <axis, v> for R = exp(theta hat axis).
    r = scipy_exp(theta * AXIS)
    for v in np.eye(3):
        assert_close(jvp_angle(r, r @ np_hat(v)), AXIS @ v, atol=1e-8)


@pytest.mark.parametrize("theta", [0.0, 1e-6, np.pi - 1e-3, np.pi])
def test_angle_gradient_has_no_nan(theta):
    r = scipy_exp(theta * AXIS)
    assert np.all(np.isfinite(jac_angle(r)))
    assert np.all(np.isfinite(grad_angle(r)))


def test_angle_gradient_matches_finite_differences_where_smooth():
    # Off SO(3) on purpose, where angle is NaN unless its check is off (tol=None).
    formula = jax.jit(lambda r: so3.angle(r, tol=None))
    grad_formula = jax.jit(jax.grad(formula))
    for theta in (0.8, 2.5, np.pi - 1e-3):
        r = scipy_exp(theta * AXIS) + 1e-2 * np.arange(9.0).reshape(3, 3) / 9
        # Traced, 1e-2 off SO(3): the angle of the nearest rotation (SciPy's polar factor).
        nearest = Rotation.from_matrix(scipy.linalg.polar(r)[0]).magnitude()
        assert_close(float(angle(r)), nearest, atol=1e-12)
        g = np.asarray(grad_formula(r))
        assert_close(g, central_jacobian(formula, r, 1e-7), atol=1e-6)


def test_gradient_of_a_composition_at_zero_is_not_nan():
    # d/dw angle(exp(w)) = w/|w| has no limit at 0, but must not come out NaN.
    assert np.all(np.isfinite(jax.jit(jax.grad(lambda w: so3.angle(so3.exp(w))))(jnp.zeros(3))))


@given(rotations(), matrices())
def test_distance_gradients_closed_form(r, a):
    # d||r1 - r2||/dr1 = (r1 - r2)/||r1 - r2||; d||A^T A - I||/dA = 2 A f/||f||, f = A^T A - I.
    d = a - r
    assume(np.linalg.norm(d) > 1e-3)
    assert_close(grad_frobenius(a, r), d / np.linalg.norm(d), atol=1e-12)
    f = a.T @ a - np.eye(3)
    assume(np.linalg.norm(f) > 1e-3)
    assert_close(grad_orthogonality(a), 2 * a @ f / np.linalg.norm(f), atol=1e-10)


@given(rotations())
def test_distance_gradients_finite_at_zero_distance(r):
    # Zero distance (r1 == r2, or a rotation for the drift) is where a plain sqrt gives NaN.
    assert np.all(np.isfinite(grad_frobenius(r, r)))
    assert np.all(np.isfinite(grad_orthogonality(r)))


@pytest.mark.parametrize("theta", [0.0, 0.8, np.pi - 1e-3, np.pi])
def test_project_jacobian_at_a_rotation_is_the_tangent_projection(theta):
    # At a rotation R the derivative of the nearest-rotation map is dA -> R skew(R^T dA).
    r = scipy_exp(theta * AXIS)
    j = np.asarray(jac_project(r))
    jr = np.asarray(jacrev_project(r))
    assert np.all(np.isfinite(j)) and np.all(np.isfinite(jr))
    assert_close(jr, j, atol=1e-13)
    for i in range(3):
        for k in range(3):
            e = np.zeros((3, 3))
            e[i, k] = 1.0
            m = r.T @ e
            assert_close(j[:, :, i, k], r @ (0.5 * (m - m.T)), atol=1e-13)


@given(matrices())
def test_project_jacobian_matches_finite_differences(a):
    s = np.linalg.svd(a, compute_uv=False)
    sign = np.sign(np.linalg.det(a))
    # Smooth only where the two smallest signed singular values do not cancel.
    assume(s[2] > 0.1 and (sign > 0 or s[1] - s[2] > 0.1))
    assert_close(jac_project(a), central_jacobian(project, a, 1e-6), atol=1e-6)


# -- vmap ----------------------------------------------------------------------------------
def _nested_vmap(f, depth):
    for _ in range(depth):
        f = jax.vmap(f)
    return f


_RNG = np.random.default_rng(12)
# (function, its jitted single-point version for the loop, argument kinds)
_VMAP_CASES = {
    "hat": (so3.hat, hat, [(3,)]),
    "exp": (so3.exp, exp, [(3,)]),
    "log": (so3.log, log, ["rot"]),
    "angle": (so3.angle, angle, ["rot"]),
    "project": (so3.project, project, [(3, 3)]),
    "frobenius_distance": (so3.frobenius_distance, frobenius_distance, ["rot", "rot"]),
}


@pytest.mark.parametrize("batch", [(5,), (2, 3)])
@pytest.mark.parametrize("name", sorted(_VMAP_CASES))
def test_vmap_matches_a_loop(name, batch):
    f, f1, specs = _VMAP_CASES[name]
    n = int(np.prod(batch))
    args = []
    for spec in specs:
        if spec == "rot":
            a = Rotation.random(n, rng=_RNG).as_matrix()
        else:
            a = _RNG.normal(size=(n, *spec))
        args.append(a)
    looped = np.stack([np.asarray(f1(*(a[i] for a in args))) for i in range(n)])
    batched = jax.jit(_nested_vmap(f, len(batch)))(
        *(a.reshape(*batch, *a.shape[1:]) for a in args)
    )
    assert batched.shape == (*batch, *looped.shape[1:])
    assert_close(np.asarray(batched).reshape(looped.shape), looped, atol=1e-14)


# -- project -------------------------------------------------------------------------------
def scipy_nearest_rotation(a) -> np.ndarray:
    """Polar factor of a, flipped along P's weakest eigenvector when det a < 0."""
    u, p = scipy.linalg.polar(a)
    if np.linalg.det(u) < 0:
        evals, evecs = np.linalg.eigh(p)
        v = evecs[:, 0]
        u = u @ (np.eye(3) - 2.0 * np.outer(v, v))
    return u


@given(matrices())
def test_project_is_the_nearest_rotation(a):
    s = np.linalg.svd(a, compute_uv=False)
    # The nearest rotation is unique only when the signed singular values do not tie.
    assume(s[2] > 1e-3 and (np.linalg.det(a) > 0 or s[1] - s[2] > 1e-3))
    q = np.asarray(project(a))
    assert_close(q.T @ q, np.eye(3), atol=1e-13)
    assert_close(np.linalg.det(q), 1.0, atol=1e-13)
    assert_close(q, scipy_nearest_rotation(a), atol=1e-9)
    # No rotation from a random sample is closer.
    others = Rotation.random(200, rng=np.random.default_rng(0)).as_matrix()
    d = np.linalg.norm(a - q)
    assert np.all(np.linalg.norm(a - others, axis=(1, 2)) >= d - 1e-12)


@given(rotations())
def test_project_is_idempotent_on_rotations(r):
    assert_close(project(r), r, atol=1e-14)
    assert_close(project(project(2.0 * r + 0.1)), project(2.0 * r + 0.1), atol=1e-14)


@pytest.mark.parametrize(
    "a",
    [
        -np.eye(3),
        np.diag([1.0, 2.0, -3.0]),
        np.diag([1.0, 1.0, -1.0]) @ scipy_exp([0.3, -1.0, 0.2]),
        -scipy_exp([0.3, -1.0, 0.2]) + 0.05 * np.arange(9.0).reshape(3, 3),
    ],
    ids=["minus_identity", "diag_neg", "reflection", "perturbed_reflection"],
)
def test_project_handles_negative_determinant(a):
    assert np.linalg.det(a) < 0
    q = np.asarray(project(a))
    assert_close(q.T @ q, np.eye(3), atol=1e-13)
    assert_close(np.linalg.det(q), 1.0, atol=1e-13)
    if np.linalg.svd(a, compute_uv=False)[1] - np.linalg.svd(a, compute_uv=False)[2] > 1e-3:
        assert_close(q, scipy_nearest_rotation(a), atol=1e-12)


def test_project_of_diagonal_negative_matrix_flips_the_weakest_axis():
    # Signed singular values (3, 2, -1): the sign change goes on the weakest axis, e1.
    assert_close(project(np.diag([1.0, 2.0, -3.0])), np.diag([-1.0, 1.0, -1.0]))


# -- random --------------------------------------------------------------------------------
N_RANDOM = 4000
RANDOM_SEED = 20171212


@pytest.fixture(scope="module")
def random_draws():
    keys = jax.random.split(jax.random.PRNGKey(RANDOM_SEED), N_RANDOM)
    return np.asarray(jax.jit(jax.vmap(so3.random))(keys))


def test_vmap_random_matches_a_loop(random_draws):
    keys = np.asarray(jax.random.split(jax.random.PRNGKey(RANDOM_SEED), N_RANDOM))
    looped = np.stack([np.asarray(random(keys[i])) for i in range(5)])
    assert_close(random_draws[:5], looped, atol=1e-15)


def test_random_is_a_rotation(random_draws):
    rtr = np.einsum("nji,njk->nik", random_draws, random_draws)
    assert_close(rtr, np.broadcast_to(np.eye(3), rtr.shape), atol=1e-13)
    assert_close(np.linalg.det(random_draws), 1.0, atol=1e-13)


def test_random_angle_has_the_haar_distribution(random_draws):
    # Under Haar measure the rotation angle has density (1 - cos t)/pi on [0, pi].
    theta = Rotation.from_matrix(random_draws).magnitude()
    res = scipy.stats.kstest(theta, lambda t: (t - np.sin(t)) / np.pi)
    assert res.pvalue > 1e-3, res


def test_random_entry_is_uniform_on_minus_one_one(random_draws):
    # R e3 is uniform on the sphere, so its z-coordinate is uniform on [-1, 1] (Archimedes).
    res = scipy.stats.kstest(random_draws[:, 2, 2], scipy.stats.uniform(-1, 2).cdf)
    assert res.pvalue > 1e-3, res


def test_random_mean_is_zero_and_entries_have_variance_one_third(random_draws):
    # Every entry has mean 0 and variance 1/3; allow 5 standard errors.
    se = np.sqrt(1.0 / 3.0 / N_RANDOM)
    assert np.all(np.abs(random_draws.mean(axis=0)) < 5 * se)
    assert_close((random_draws**2).mean(axis=0), 1.0 / 3.0, atol=0.03)


def test_random_is_reproducible_and_accepts_int_seeds():
    a = np.asarray(so3.random(jax.random.PRNGKey(7)))
    np.testing.assert_array_equal(so3.random(jax.random.PRNGKey(7)), a)
    np.testing.assert_array_equal(so3.random(7), a)
    np.testing.assert_array_equal(so3.random(np.int64(7)), a)
    assert np.abs(np.asarray(so3.random(8)) - a).max() > 1e-3
    b = np.asarray(so3.random(jax.random.key(7)))
    assert_close(b.T @ b, np.eye(3), atol=1e-14)


# -- quaternions (ours wxyz, SciPy's default xyzw) ------------------------------------------
@given(rotations())
def test_as_quaternion_matches_scipy(r):
    q = np.asarray(as_quat(r))
    ref = Rotation.from_matrix(r).as_quat(canonical=True)  # xyzw with w >= 0
    ref_wxyz = np.concatenate([ref[3:], ref[:3]])
    assert q[0] >= 0
    assert_close(np.linalg.norm(q), 1.0, atol=1e-14)
    # At w = 0 (angle pi) q and -q both have w >= 0.
    assert min(np.abs(q - ref_wxyz).max(), np.abs(q + ref_wxyz).max()) < 1e-12


@given(matrices().map(lambda m: m.ravel()[:4]))
def test_from_quaternion_matches_scipy(q):
    assume(np.linalg.norm(q) > 1e-3)
    ref = Rotation.from_quat(np.concatenate([q[1:], q[:1]])).as_matrix()  # xyzw order
    assert_close(from_quat(q), ref, atol=1e-13)
    assert_close(from_quat(3.0 * q), ref, atol=1e-13)  # normalised


@given(rotations())
def test_quaternion_round_trip(r):
    assert_close(from_quat(as_quat(r)), r, atol=1e-14)


def test_quaternion_convention_is_scalar_first():
    # A quarter turn about z: q = (cos(pi/4), 0, 0, sin(pi/4)) in wxyz.
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    assert_close(from_quat(q), scipy_exp([0.0, 0.0, np.pi / 2]), atol=1e-15)
    assert_close(as_quat(scipy_exp([0.0, 0.0, np.pi / 2])), q, atol=1e-15)
    assert_close(as_quat(np.eye(3)), [1.0, 0.0, 0.0, 0.0], atol=1e-15)


# -- validation --------------------------------------------------------------------------
@given(rotations(), vectors(3.0).map(lambda v: float(v[0])))
def test_distance_from_so3_of_scaled_rotation(r, c):
    err, det = distance_from_so3(c * r)
    assert_close(err, abs(c**2 - 1.0) * np.sqrt(3.0), atol=1e-12)
    assert_close(det, c**3, atol=1e-12)


@pytest.mark.parametrize("w", [np.zeros(3), AXIS, np.pi * AXIS, [3.0, -2.0, 1.0]])
def test_is_rotation_and_check_accept_rotations(w):
    r = scipy_exp(w)
    assert bool(so3.is_rotation(r))
    np.testing.assert_array_equal(so3.check(r), r)


def test_check_rejects_scaled_matrix_with_distance_and_det():
    with pytest.raises(NotOnManifoldError, match=r"\|\|R\^T R - I\|\| = 5\.2.*det R = 8"):
        so3.check(2.0 * np.eye(3))
    assert not bool(so3.is_rotation(2.0 * np.eye(3)))


def test_check_rejects_reflection():
    a = np.diag([1.0, 1.0, -1.0]) @ scipy_exp([0.3, 0.2, -0.1])
    with pytest.raises(NotOnManifoldError, match=r"\|\|R\^T R - I\|\| = [0-9.e-]+ .*det R = -1"):
        so3.check(a)
    assert not bool(so3.is_rotation(a))
    err, det = distance_from_so3(a)
    assert float(err) < 1e-14 and abs(float(det) + 1.0) < 1e-14


def test_check_rejects_nan():
    a = np.eye(3)
    a[1, 2] = np.nan
    with pytest.raises(NotOnManifoldError, match=r"= nan"):
        so3.check(a, name="R_ref")
    assert not bool(so3.is_rotation(a))
    # NaN must propagate (a drift metric of 0 would hide a blown-up state).
    assert np.isnan(float(distance_from_so3(a)[0]))
    assert np.isnan(float(frobenius_distance(a, np.eye(3))))
    assert np.all(np.isnan(log(a)))


def test_check_tolerance_and_name():
    a = scipy_exp([0.1, 0.2, 0.3]) * (1.0 + 1e-7)
    with pytest.raises(
        NotOnManifoldError, match=r"\|\|Q\^T Q - I\|\| = 3\.46e-07.*tolerance 1e-09"
    ):
        so3.check(a, name="Q")
    np.testing.assert_array_equal(so3.check(a, tol=1e-6), a)
    assert not bool(so3.is_rotation(a)) and bool(so3.is_rotation(a, tol=1e-6))


_MAT_FUNCS = {
    "vee": so3.vee,
    "sym": so3.sym,
    "skew": so3.skew,
    "log": so3.log,
    "angle": so3.angle,
    "project": so3.project,
    "check": so3.check,
    "is_rotation": so3.is_rotation,
    "distance_from_so3": so3.distance_from_so3,
    "orthogonality_error": so3.orthogonality_error,
    "as_quaternion_wxyz": so3.as_quaternion_wxyz,
    "frobenius_distance": lambda a: so3.frobenius_distance(a, np.eye(3)),
    "geodesic_distance": lambda a: so3.geodesic_distance(np.eye(3), a),
}


@pytest.mark.parametrize("shape", [(3,), (5, 3, 3), (3, 4), (9,)])
@pytest.mark.parametrize("name", sorted(_MAT_FUNCS))
def test_matrix_functions_reject_wrong_shapes(name, shape):
    with pytest.raises(ShapeError, match=r"shape \(3, 3\), got shape " + _esc(str(shape))):
        _MAT_FUNCS[name](np.zeros(shape))


@pytest.mark.parametrize("shape", [(4,), (2, 3), (3, 3), ()])
@pytest.mark.parametrize("f", [so3.hat, so3.exp, lambda w: so3.from_axis_angle(w, 1.0)])
def test_vector_functions_reject_wrong_shapes(f, shape):
    with pytest.raises(ShapeError, match=r"shape \(3,\), got shape " + _esc(str(shape))):
        f(np.ones(shape))


def test_quaternion_rejects_wrong_shape():
    with pytest.raises(ShapeError, match=r"shape \(4,\), got shape \(3,\)"):
        so3.from_quaternion_wxyz(np.ones(3))


def _esc(s: str) -> str:
    return s.replace("(", r"\(").replace(")", r"\)")


@pytest.mark.parametrize("axis", [np.zeros(3), np.array([np.nan, 0.0, 1.0])])
def test_from_axis_angle_rejects_an_axis_with_no_direction(axis):
    with pytest.raises(ValueError, match="axis must be a finite non-zero vector"):
        so3.from_axis_angle(axis, 0.3)


def test_from_axis_angle_matches_scipy_for_an_unnormalised_axis():
    axis, angle = np.array([1.0, 2.0, -0.5]), 2.1
    want = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
    np.testing.assert_allclose(so3.from_axis_angle(axis, angle), want, atol=1e-14)


@pytest.mark.parametrize("off", [1e-5, 1e-3, 0.02])
def test_traced_functions_answer_at_the_nearest_rotation_near_so3(off):
    # Between tol and NEAR_TOL a traced matrix is answered at its polar factor (SciPy's), as
    # an RK4 stage slightly off SO(3) needs; a concrete one still raises.
    rng = np.random.default_rng(3)
    r0 = scipy_exp(np.array([0.4, -1.1, 0.7]))
    r = r0 + off * rng.normal(size=(3, 3))
    q = scipy.linalg.polar(r)[0]
    assert so3.distance_from_so3(r)[0] > 1e-6
    assert_close(np.asarray(jax.jit(so3.log)(r)), Rotation.from_matrix(q).as_rotvec(), atol=1e-12)
    assert_close(float(angle(r)), Rotation.from_matrix(q).magnitude(), atol=1e-12)
    d = jax.jit(so3.geodesic_distance)(r0, r)
    assert_close(float(d), (Rotation.from_matrix(r0).inv() * Rotation.from_matrix(q)).magnitude(),
                 atol=1e-12)  # fmt: skip
    assert np.all(np.isfinite(np.asarray(jax.jit(jax.jacfwd(so3.log))(r))))
    with pytest.raises(NotOnManifoldError):
        so3.log(r)


def test_traced_functions_give_nan_beyond_near_tol():
    r = scipy_exp(np.array([0.4, -1.1, 0.7])) * 1.5  # ||R^T R - I|| = 1.25 sqrt(3)
    assert float(so3.distance_from_so3(r)[0]) > so3.NEAR_TOL
    assert np.all(np.isnan(np.asarray(jax.jit(so3.log)(r))))
    assert np.isnan(float(angle(r)))
