"""A controller whose output turns NaN mid-run ends the run with the status ``non_finite`` and the
time it happened, with ``throw=False`` and in a batch: nothing deeper (a metric that needs a
rotation) raises on the failed states (issue 16.4).

References: the times at which the controllers are built to fail (t > 1; the initial state, where
Lee's force command ``F = -k_v v - m g e3`` is zero by construction), and the save grid.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import quadrotor as quad
from ambient import rigid_body as rb

TS = np.linspace(0.0, 2.0, 21)  # saves every 0.1


class NaNAfterOne(ambient.AbstractStaticController):
    """The paper's PD law until t = 1, NaN after."""

    inner: ambient.AbstractStaticController

    def control(self, t, x):
        return jnp.where(t > 1.0, jnp.nan, self.inner.control(t, x))

    def reference(self, t):
        return self.inner.reference(t)


BODY = rb.RigidBody(k_e=1.0)
NAN_PD = NaNAfterOne(rb.PDStabilizer(np.diag([-1.0, -1.0, 1.0]), 4.0, 2.0))
X0 = rb.sample_states(2, 3, rate_radius=1.0)


@pytest.mark.parametrize(
    "options",
    [ambient.SolveOptions(solver=ambient.RK4(), dt=0.01), ambient.SolveOptions(max_steps=4000)],
    ids=["fixed", "adaptive"],
)
def test_a_controller_turning_nan_ends_the_run_non_finite(options):
    traj = ambient.simulate(BODY, NAN_PD, X0[0], TS, options=options, throw=False)
    assert traj.status == ambient.Status.NON_FINITE
    # The first save time after t = 1 (the last finite state is the one saved at t = 1).
    assert traj.t_failure == pytest.approx(1.1)
    assert np.all(np.isfinite(traj.xs[TS <= 1.0]))
    with pytest.raises(ambient.SimulationError, match="non-finite from t = 1.1"):
        ambient.simulate(BODY, NAN_PD, X0[0], TS, options=options)
    batch = ambient.simulate_batch(BODY, NAN_PD, X0, TS, options=options, progress=False)
    assert batch.status.tolist() == ["non_finite"] * 3
    np.testing.assert_allclose(batch.t_failure, 1.1)


class ExplainedNaN(NaNAfterOne, ambient.AbstractExplainingController):
    """The same law, which names its singular point (from t = 1 on)."""

    def explain_failure(self, t, x, z) -> str:
        return f"singular from t = 1 (asked at t = {float(t):g})" if float(t) >= 1.0 else ""


def test_a_run_message_carries_the_controller_explanation():
    law = ExplainedNaN(NAN_PD.inner)
    fixed = ambient.SolveOptions(solver=ambient.RK4(), dt=0.01)
    traj = ambient.simulate(BODY, law, X0[0], TS, options=fixed, throw=False)
    # Every saved control at a finite state is finite (the state is NaN from t = 1.1), so the
    # law is asked at the last finite state, saved at t = 1.
    assert traj.status == "non_finite"
    assert traj.explanation == "singular from t = 1 (asked at t = 1)"
    with pytest.raises(ambient.SimulationError, match=r"does this too\)\. singular from t = 1"):
        ambient.simulate(BODY, law, X0[0], TS, options=fixed)
    # The plain law has no account to give.
    plain = ambient.simulate(BODY, NAN_PD, X0[0], TS, options=fixed, throw=False)
    assert plain.explanation == "" and plain.message.endswith("does this too).")


@pytest.fixture(scope="module")
def lee_at_zero_force():
    # Hovering reference, and a start falling at v = -(m g / k_v) e3: Lee's force command
    # F = -k_x e_x - k_v e_v - m g e3 + m a_d is exactly 0, so b3_c = -F / |F| is 0 / 0.
    q = quad.Quadrotor()
    lee = quad.LeeController(quad.hover_reference(q), q)
    x0 = np.array(quad.hover_state())
    x0[3:6] = -(float(q.mass) * float(q.gravity) / float(lee.k_v)) * np.asarray(quad.E3)
    assert np.allclose(np.asarray(lee.force_command(0.0, x0[:3], x0[3:6])), 0.0)
    return q, lee, x0


@pytest.mark.slow  # compiles Lee's controller three times
def test_lee_at_zero_commanded_force_is_non_finite_from_the_start(lee_at_zero_force):
    q, lee, x0 = lee_at_zero_force
    assert np.all(np.isnan(np.asarray(lee(0.0, jnp.asarray(x0), jnp.zeros(0)))[1:]))
    ts = np.linspace(0.0, 1.0, 11)
    # Adaptive: the solver rejects every step into the NaN; it is named, not "max_steps".
    traj = ambient.simulate(q, lee, x0, ts, throw=False)
    assert traj.status == "non_finite" and traj.t_failure == 0.0
    assert "commanded force" in traj.message and "vanishes" in traj.message
    # Fixed steps: the first step is NaN, so the failure is at the first save after the start
    # (the start itself is saved as given on the fixed-step grid path).
    fixed = ambient.SolveOptions(solver=ambient.RK4(), dt=0.01)
    traj = ambient.simulate(q, lee, x0, ts, options=fixed, throw=False)
    first_bad = ts[np.argmin(np.all(np.isfinite(traj.xs), axis=1))]
    assert traj.status == "non_finite" and traj.t_failure == first_bad <= ts[1]
    rows = np.stack([x0, np.asarray(quad.hover_state())])
    batch = ambient.simulate_batch(q, lee, rows, ts, options=fixed, progress=False)
    assert batch.status.tolist() == ["non_finite", "converged"]
    assert batch.t_failure[0] <= ts[1] and np.isnan(batch.t_failure[1])
