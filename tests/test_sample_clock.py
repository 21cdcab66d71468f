"""A sampled loop keeps its clock (issue 28): on a span of any length the samples fall at
``ts[0] + k * period`` through ``simulate``, ``simulate_batch`` and ``MonteCarloCost``, checked
against a NumPy zero-order-hold transcription; and a step that does not divide the period is
refused by every entry point, or flagged where it is traced."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import FlatSystem

import ambient

PERIOD = 0.01
DT = PERIOD / 4

# (t0, t1) of every kind: whole periods, whole steps but not periods, not a whole number of
# steps, shorter than one period, a late start off the period grid, a last step of 1e-4 dt.
SPANS = {
    "whole_periods": (0.0, 0.1),
    "whole_steps": (0.0, 0.1025),
    "not_whole": (0.0, 0.1033),
    "under_one_period": (0.0, 0.0061),
    "late_start": (0.37, 0.5013),
    "sliver": (0.0, 0.1000025),
}
X0S = np.array([[1.0, 0.0], [-0.5, 0.0]])


class Ramp(FlatSystem):
    """``x' = u`` on R^2."""

    state_dim: int = eqx.field(static=True, default=2)
    input_dim: int = eqx.field(static=True, default=2)

    def dynamics(self, x, u):
        return u


class Counter(ambient.AbstractSampledController):
    """``z = (samples so far, x_0 at the last sample)``; holds ``u = (-gain x_0(t_k), count)``,
    so ``x_1`` integrates the count."""

    gain: jax.Array = eqx.field(default_factory=lambda: jnp.ones(()))

    def sample_period(self):
        return PERIOD

    def init_state(self):
        return jnp.zeros(2)

    def discrete_update(self, t, x, z):
        return jnp.array([z[0] + 1.0, x[0]])

    def __call__(self, t, x, z):
        return jnp.array([-self.gain * z[1], z[0]])

    def state_rate(self, t, x, z):
        return jnp.zeros(2)

    def reference(self, t):
        return jnp.zeros(2), jnp.zeros(2)


def _zoh(x0, ts):
    """The loop by hand: samples at ``t_k = ts[0] + k P``; a save at ``t`` sees those with
    ``t_k < t`` (the left limit), and the one at ``ts[0]``. Returns ``(count, x)`` at ``ts``."""
    t0 = ts[0]
    count = np.maximum(1, np.ceil((ts - t0) / PERIOD - 1e-9)).astype(int)
    xs = []
    for t, n in zip(ts, count, strict=True):
        t_k = t0 + PERIOD * np.arange(n)  # the samples taken so far
        p_last = x0[0] * (1.0 - PERIOD) ** (n - 1)  # p(t_{k+1}) = p(t_k) (1 - P)
        xs.append([p_last * (1.0 - (t - t_k[-1])), np.sum(t - t_k)])
    return count, np.array(xs)


def _ts(span):
    return np.linspace(*span, 4)


@pytest.mark.parametrize("name", list(SPANS))
def test_simulate_samples_on_the_clock(name):
    ts = _ts(SPANS[name])
    traj = ambient.simulate(Ramp(), Counter(), X0S[0], ts, solver=ambient.RK4(), dt=DT)
    count, xs = _zoh(X0S[0], ts)
    assert traj.status == "success"
    np.testing.assert_array_equal(traj.zs[:, 0], count)
    np.testing.assert_allclose(traj.xs, xs, rtol=0, atol=1e-12)


def test_simulate_batch_samples_on_the_clock():
    for name, span in SPANS.items():
        ts = _ts(span)
        res = ambient.simulate_batch(
            Ramp(), Counter(), X0S, ts, solver=ambient.RK4(), dt=DT, progress=False
        )
        want = np.stack([_zoh(x0, ts)[1][-1] for x0 in X0S])
        np.testing.assert_allclose(res.x_final, want, rtol=0, atol=1e-12, err_msg=name)


def _cost_by_hand(ts):
    """The mean over ``X0S`` of the trapezoid on ``ts`` of ``l = x_0 + x_1 + count``."""
    out = []
    for x0 in X0S:
        count, xs = _zoh(x0, ts)
        ell = xs[:, 0] + xs[:, 1] + count
        out.append(np.sum(0.5 * (ell[1:] + ell[:-1]) * np.diff(ts)))
    return np.mean(out)


def _running(t, x, u, x_ref, u_ref):
    return x[0] + x[1] + u[1]


def test_monte_carlo_cost_samples_on_the_clock():
    for name, span in SPANS.items():
        ts = _ts(span)
        cost = ambient.MonteCarloCost(X0S, ts, dt=DT, running_cost=_running)
        got = float(cost(Ramp(), Counter()))
        np.testing.assert_allclose(got, _cost_by_hand(ts), rtol=1e-12, err_msg=name)


def test_a_step_that_does_not_divide_the_period_is_refused_everywhere():
    ts = _ts(SPANS["whole_periods"])
    system, loop = Ramp(), Counter()
    match = r"dt = 0\.003 does not divide the controller's sample period 0\.01"
    with pytest.raises(ambient.ArgumentError, match=match):
        ambient.simulate(system, loop, X0S[0], ts, solver=ambient.RK4(), dt=0.003)
    with pytest.raises(ambient.ArgumentError, match=match):
        ambient.simulate_batch(system, loop, X0S, ts, solver=ambient.RK4(), dt=0.003,
                               progress=False)  # fmt: skip
    cost = ambient.MonteCarloCost(X0S, ts, dt=0.003, running_cost=_running)
    with pytest.raises(ambient.ArgumentError, match=match):
        cost(system, loop)
    with pytest.raises(ambient.ArgumentError, match=match):  # traced modules, check() skipped
        eqx.filter_grad(lambda c: cost(system, c))(loop)
    with pytest.raises(ambient.ArgumentError, match=match):
        ambient.tune(_Gain(), system, loop, cost, steps=1)
    args = (ambient.RK4(), diffrax.ConstantStepSize(), jnp.asarray(0.003), 10_000)
    with pytest.raises(ambient.ArgumentError, match=match):
        ambient.solve_closed_loop(system, loop, jnp.asarray(X0S[0]), jnp.asarray(ts), *args)


class _Gain(ambient.Parametrization):
    def init(self, system, controller):
        return controller.gain

    def apply(self, theta, system, controller):
        return system, eqx.tree_at(lambda c: c.gain, controller, theta)


def test_a_traced_step_is_checked_in_the_run():
    ts = jnp.asarray(_ts(SPANS["not_whole"]))
    system, loop, x0 = Ramp(), Counter(), jnp.asarray(X0S[0])

    @jax.jit
    def run(dt):
        args = (ambient.RK4(), diffrax.ConstantStepSize(), dt, 10_000)
        return ambient.solve_closed_loop(system, loop, x0, ts, *args)

    _, zs, _, ok = run(jnp.asarray(DT))
    assert bool(ok)
    np.testing.assert_array_equal(zs[:, 0], _zoh(X0S[0], np.asarray(ts))[0])
    assert not bool(run(jnp.asarray(0.003))[3])  # flagged, not sampled at 0.009 s
