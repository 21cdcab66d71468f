"""Numerical faults are named for what they are (issue 16.4, the cases left): an adaptive run
that stalls on NaN (or infinite) states it never saves is ``non_finite``, not ``max_steps``;
the LQR gain's derivative gives NaN for NaN in, never SciPy's raw ``ValueError``. And valid
inputs give bit-identical results: the checked entry points compute exactly what the raw
computation does (issue 16, "How we will know").

References: diffrax's own ``diffeqsolve`` on a closed-loop term written here, SciPy's
``solve_continuous_are`` with ``K = R^-1 B^T P``, and the save grid.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import ambient
from ambient import rigid_body as rb

BODY = rb.RigidBody(k_e=1.0)
PD = rb.PDStabilizer(np.eye(3), 4.0, 2.0)
TS = np.linspace(0.0, 4.0, 5)  # saves every second: the faults below fall between saves
X0 = rb.pack_state(np.eye(3), np.array([1.0, 0.0, 0.0]))
ADAPTIVE = ambient.SolveOptions(max_steps=2000)


class SlowIsNaN(ambient.AbstractStaticController):
    """The PD law, NaN once ``|Omega| < 0.5`` (a state the run reaches between saves)."""

    inner: ambient.AbstractStaticController

    @staticmethod
    def crossing(x) -> float:  # where the law turns NaN: changes sign there
        return float(np.linalg.norm(x[9:12]) - 0.5)

    def control(self, t, x):
        return jnp.where(jnp.linalg.norm(x[9:12]) < 0.5, jnp.nan, self.inner.control(t, x))

    def reference(self, t):
        return self.inner.reference(t)


class TurnedIsInf(SlowIsNaN):
    """The PD law, infinite once the body has turned more than 0.2 rad about ``e1`` (its PD response
    peaks at 0.27 rad near t = 0.6)."""

    def control(self, t, x):
        turned = x[4] < np.cos(0.2)  # R[1, 1]
        return jnp.where(turned, jnp.inf, self.inner.control(t, x))

    @staticmethod
    def crossing(x) -> float:
        return float(x[4] - np.cos(0.2))


def _crossing_time(law) -> float:
    """When the fault-free loop first reaches the law's fault: a root of ``law.crossing``
    along a dense, tightly toleranced diffrax solve of the plain PD loop."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, x, args: BODY.vector_field(x, PD(t, x, jnp.zeros(0)))),
        diffrax.Tsit5(),
        t0=0.0,
        t1=TS[1],
        dt0=None,
        y0=jnp.asarray(X0),
        saveat=diffrax.SaveAt(dense=True),
        stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-12),
        max_steps=10_000,
    )
    g = lambda t: law.crossing(np.asarray(sol.evaluate(t)))  # noqa: E731
    return scipy.optimize.brentq(g, 1e-6, float(TS[1]), xtol=1e-14)


def _raw_adaptive(controller, x0, max_steps):
    """The closed loop through diffrax alone: Tsit5 and a PID controller, as SolveOptions'
    defaults (rtol = 1e-8, atol = 1e-10)."""

    def field(t, x, args):
        return BODY.vector_field(x, controller(t, x, jnp.zeros(0)))

    opts = ambient.SolveOptions()
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        t0=TS[0],
        t1=TS[-1],
        dt0=None,
        y0=jnp.asarray(x0),
        saveat=diffrax.SaveAt(ts=jnp.asarray(TS)),
        stepsize_controller=diffrax.PIDController(rtol=opts.rtol, atol=opts.atol),
        max_steps=max_steps,
        throw=False,
    )


# Three compilations and a solve stalled to max_steps, 10-13 s each: the slow set. The
# everyday run keeps test_reliability_controller.py's NaN-turning controller (adaptive and fixed).
@pytest.mark.slow
@pytest.mark.parametrize("law", [SlowIsNaN(PD), TurnedIsInf(PD)], ids=["nan", "inf"])
def test_an_adaptive_run_stalling_on_unsaved_nan_is_non_finite(law):
    # The mechanism: diffrax rejects every step into the NaN and stalls until max_steps;
    # the saved states are finite up to the stall, inf (not reached) after it.
    raw = _raw_adaptive(law, X0, ADAPTIVE.max_steps)
    assert raw.result == diffrax.RESULTS.max_steps_reached
    finite = np.all(np.isfinite(np.asarray(raw.ys)), axis=1)
    k = int(np.argmin(finite)) - 1
    assert k >= 0 and finite[: k + 1].all() and not finite[k + 1 :].any()
    field = jax.vmap(lambda x: BODY.vector_field(x, law(0.0, x, jnp.zeros(0))))
    assert np.all(np.isfinite(np.asarray(field(raw.ys[: k + 1]))))  # no saved state shows it

    traj = ambient.simulate(BODY, law, X0, TS, options=ADAPTIVE, throw=False)
    assert traj.status == ambient.Status.NON_FINITE
    assert traj.t_failure == TS[k + 1]  # the first save time not reached
    # Where it stalled: where the true trajectory reaches the fault (1e-11 and 1e-9 here).
    assert abs(traj.t_stalled - _crossing_time(law)) < 1e-6
    assert f"the solver stalled at t = {traj.t_stalled:.6g}" in traj.message
    np.testing.assert_array_equal(traj.xs[: k + 1], np.asarray(raw.ys[: k + 1]))
    with pytest.raises(ambient.SimulationError, match=f"non-finite from t = {TS[k + 1]:g}"):
        ambient.simulate(BODY, law, X0, TS, options=ADAPTIVE)
    # A batch flags each row as simulate does (the second row turns about e2 only).
    rows = np.stack([X0, rb.pack_state(np.eye(3), np.array([0.0, 1.0, 0.0]))])
    singles = [ambient.simulate(BODY, law, x, TS, options=ADAPTIVE, throw=False) for x in rows]
    batch = ambient.simulate_batch(BODY, law, rows, TS, options=ADAPTIVE, progress=False)
    assert batch.status[0] == "non_finite" and batch.t_failure[0] == TS[k + 1]
    for i, single in enumerate(singles):
        want = "non_finite" if single.status == "non_finite" else ("converged", "not_converged")
        assert batch.status[i] in want
        np.testing.assert_equal(batch.t_failure[i], single.t_failure)


@pytest.mark.parametrize("max_steps", [3, 12])
def test_a_finite_run_out_of_steps_is_still_max_steps(max_steps):
    # The same loop without the NaN, with too few steps: every trial state is finite.
    raw = _raw_adaptive(PD, X0, max_steps)
    assert raw.result == diffrax.RESULTS.max_steps_reached
    opts = ambient.SolveOptions(max_steps=max_steps)
    traj = ambient.simulate(BODY, PD, X0, TS, options=opts, throw=False)
    assert traj.status == ambient.Status.MAX_STEPS and np.isnan(traj.t_stalled)


# -- the LQR gain's derivative ----------------------------------------------------------------

A = np.array([[0.0, 1.0], [2.0, -1.0]])  # unstable, controllable through B
B = np.array([[0.0], [1.0]])
Q, R = np.eye(2), np.array([[0.5]])


def _k_sum(q):
    return jnp.sum(ambient.lqr_gain(A, B, jnp.diag(q), R))


def test_lqr_gain_gradients_are_nan_for_nan_in_not_a_scipy_error():
    # NaN weights inside a trace: a NaN gain and gradient (reported by the cost and tune).
    g = jax.grad(_k_sum)(jnp.array([np.nan, 1.0]))
    assert np.all(np.isnan(np.asarray(g)))
    # NaN cotangents: NaN derivatives.
    _, pull = jax.vjp(lambda q: ambient.lqr_gain(A, B, jnp.diag(q), R), jnp.ones(2))
    (gq,) = pull(jnp.full((1, 2), np.nan))
    assert np.all(np.isnan(np.asarray(gq)))
    # Weights with no stabilizing solution (Q = 0 with A unstable is fine; B = 0 is not).
    K = jax.jit(lambda b: ambient.lqr_gain(A, b, Q, R))(jnp.zeros((2, 1)))
    assert np.all(np.isnan(np.asarray(K)))
    # Finite weights keep their gradient (checked against finite differences in test_tune).
    assert np.all(np.isfinite(np.asarray(jax.grad(_k_sum)(jnp.ones(2)))))


@pytest.mark.parametrize(
    ("args", "name"),
    [((A, B, np.diag([np.nan, 1.0]), R), "Q"), ((A, B, Q, np.array([[np.inf]])), "R")],
)
def test_lqr_gain_names_a_concrete_non_finite_argument(args, name):
    with pytest.raises(ambient.NonFiniteError, match=f"^{name} must be finite"):
        ambient.lqr_gain(*args)


# -- valid inputs: bit-identical ----------------------------------------------------------------


def test_lqr_is_scipy_bit_for_bit():
    for q, r in ((Q, R), (np.diag([3.0, 0.1]), np.array([[2.0]]))):
        P = scipy.linalg.solve_continuous_are(A, B, q, r)
        want = np.linalg.solve(r, B.T @ P)
        np.testing.assert_array_equal(ambient.lqr(ambient.LinearSystem(A, B), q, r), want)


def test_an_adaptive_simulate_is_diffrax_bit_for_bit():
    # The checks (state, options, step) and the non-finite watch change no bit of a valid run.
    for x0 in (X0, rb.pack_state(np.diag([-1.0, -1.0, 1.0]), np.array([0.2, -0.1, 0.3]))):
        raw = _raw_adaptive(PD, x0, ADAPTIVE.max_steps)
        traj = ambient.simulate(BODY, PD, x0, TS, options=ADAPTIVE)
        np.testing.assert_array_equal(traj.xs, np.asarray(raw.ys))


def test_a_fixed_step_simulate_is_the_solve_core_bit_for_bit():
    from ambient._simulation.solve import solve

    opts = ambient.SolveOptions(solver=ambient.RK4(), dt=0.01)
    for x0 in (X0, rb.pack_state(np.diag([-1.0, -1.0, 1.0]), np.array([0.2, -0.1, 0.3]))):
        raw = solve(BODY, PD, jnp.asarray(x0), jnp.asarray(TS), opts.integrator(TS))
        traj = ambient.simulate(BODY, PD, x0, TS, solver=ambient.RK4(), dt=0.01)
        np.testing.assert_array_equal(traj.xs, np.asarray(raw.xs))
        np.testing.assert_array_equal(traj.us, np.asarray(raw.us))
