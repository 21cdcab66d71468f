"""The lean fixed-step path (``ambient/_simulation/fixed_step.py``) against ``diffeqsolve``: the
same steps, the same saved states to rounding, the same gradients; and when it is taken."""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import rigid_body as rb
from ambient._simulation import fixed_step
from ambient._simulation.solve import Integrator, integrate

SYS = rb.RigidBody(k_e=1.0)
PD = rb.PDStabilizer(np.diag([-1.0, -1.0, 1.0]), 4.0, 2.0)
TS = jnp.linspace(0.0, 2.0, 21)  # 10 steps of 0.01 per save interval
X0 = jnp.asarray(rb.sample_states(3, 1, rate_radius=2.0)[0])


def _integrator(dt=0.01):
    return Integrator(ambient.RK4(), diffrax.ConstantStepSize(), jnp.asarray(dt), 4096)


def test_grid_takes_only_fixed_steps_on_the_save_grid():
    assert fixed_step.grid(_integrator(), TS) == 10
    assert fixed_step.grid(_integrator(0.03), TS) is None  # 0.1 s is not a whole number of steps
    assert fixed_step.grid(_integrator(), jnp.asarray([0.0, 0.05, 0.2])) is None  # uneven
    adaptive = Integrator(diffrax.Tsit5(), diffrax.PIDController(rtol=1e-6, atol=1e-6), None, 99)
    assert fixed_step.grid(adaptive, TS) is None
    few = dataclasses.replace(_integrator(), max_steps=199)  # 200 steps needed
    assert fixed_step.grid(few, TS) is None
    other = dataclasses.replace(_integrator(), adjoint=diffrax.RecursiveCheckpointAdjoint(8))
    assert fixed_step.grid(other, TS) is None
    assert jax.jit(lambda t: fixed_step.grid(_integrator(), t) is None)(TS)  # traced ts


@pytest.mark.slow  # gradient through both paths
def test_lean_path_equals_diffeqsolve_to_rounding_and_in_gradient():
    lean = fixed_step.on_grid(_integrator(), TS)
    assert lean.steps_per_save == 10

    def final(x0, integrator):
        return integrate(SYS, PD, x0, TS, integrator, False)

    a, b = (eqx.filter_jit(final)(X0, i) for i in (lean, _integrator()))
    for name in ("xs", "zs", "us"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-13)
    assert int(a.code) == int(b.code) == 0
    assert int(a.n_steps) == int(b.n_steps) == 200

    # Reverse mode through the scans (one checkpoint per save interval) against diffrax's.
    def loss(x0, integrator):
        return jnp.sum(final(x0, integrator).xs[-1] ** 2)

    g = [eqx.filter_jit(jax.grad(loss))(X0, i) for i in (lean, _integrator())]
    np.testing.assert_allclose(g[0], g[1], rtol=1e-10, atol=1e-12)
    assert np.all(np.isfinite(g[0])) and np.any(g[0] != 0)


def test_the_fast_default_follows_the_documented_rule():
    ts = np.array([0.0, 10.0])  # 1000 steps of 0.01
    assert fixed_step.default_fast(0.01, 10_000, ts, False)  # 1e7 trajectory-steps
    assert not fixed_step.default_fast(0.01, 9_999, ts, False)
    assert fixed_step.default_fast(0.01, 1, ts, True)  # with multi-output fusion
    assert not fixed_step.default_fast(None, 10**6, ts, True)  # adaptive: never


@pytest.mark.parametrize(
    ("t0", "t1", "dt"),
    [
        (0.0, 1.0, 0.01),
        (0.3, 2.3, 0.001),
        (0.0, 0.3, 0.1),
        (0.0, 1.0033, 0.01),
        (0.7, 0.71, 0.003),
    ],
)
def test_step_count_is_the_number_of_steps_diffrax_takes(t0, t1, dt):
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: -y), ambient.RK4(), t0, t1, dt, jnp.ones(1),
        stepsize_controller=diffrax.ConstantStepSize(), saveat=diffrax.SaveAt(t1=True),
    )  # fmt: skip
    assert fixed_step.step_count(t1 - t0, dt) == int(sol.stats["num_steps"])
