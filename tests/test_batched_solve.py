"""Issue 28.7: no batched simulation reaches a LAPACK call. XLA:CPU can hang for ever on a
``jnp.linalg.solve`` batched under ``vmap`` while two chunks are in flight (``_linalg.py``);
a sweep over drawn inertias vmaps the rigid body's Euler equations over systems.

References: the lowered chunk's text (no LAPACK custom call in it), a sweep that must finish
within a time limit in a fresh interpreter, and NumPy's solve for the cofactor solve."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import _linalg
from ambient._batch import chunk, executors
from ambient.rigid_body import ComputedTorque, PDStabilizer, TorqueFree, TorqueRigidBody

J = np.diag([1.0, 2.0, 3.0])
LAPACK = re.compile(r"lapack|cusolver|hipsolver")


def _sweep(n: int, chunk_size: int):
    inertias = ambient.rigid_body.sample_inertia_near(3, n, J, 0.3)
    plants = [TorqueRigidBody(Ji, k_e=1.0) for Ji in inertias]
    controller = ComputedTorque(PDStabilizer(np.eye(3), 4.0, 2.0), J)
    x0s = ambient.rigid_body.sample_states(4, n, rate_radius=0.5)
    ts = np.linspace(0.0, 1.0, 11)
    return ambient.simulate_batch(
        plants, controller, x0s, ts, solver=ambient.RK4(), dt=0.01, chunk_size=chunk_size
    )


class _Stop(Exception):
    pass


def test_a_sweep_over_drawn_inertias_calls_no_lapack(monkeypatch):
    seen = []

    def record(spec, x0s):  # the chunk the sweep would solve, kept and not compiled
        seen.append((spec, x0s))
        raise _Stop

    monkeypatch.setattr(executors, "solve_chunk", record)
    with pytest.raises(_Stop):
        _sweep(4, 4)
    ((spec, x0s),) = seen
    assert spec.system_batched
    text = eqx.filter_jit(chunk._solve_chunk).lower(spec, jnp.asarray(x0s)).as_text()
    assert not LAPACK.search(text), LAPACK.search(text)


def test_torque_free_and_projection_jvp_call_no_lapack():
    import jax

    x = ambient.rigid_body.pack_state(np.eye(3), np.array([0.1, 0.2, 0.3]))
    inertias = ambient.rigid_body.sample_inertia_near(1, 4, J, 0.3)
    stacked = chunk.stack_modules([TorqueFree(Ji) for Ji in inertias], "controller")
    law = jax.jit(jax.vmap(lambda c: c.control(0.0, x)))
    assert not LAPACK.search(law.lower(stacked).as_text())
    a = jnp.eye(3) + 0.01 * jnp.arange(9.0).reshape(3, 3)
    jvp = jax.jit(jax.vmap(lambda a: jax.jvp(ambient.so3.project, (a,), (jnp.ones((3, 3)),))))
    # Its SVD is still LAPACK (project is reached by estimation errors, not by a simulation);
    # the 3 x 3 solve of its JVP is not.
    assert "getrf" not in jvp.lower(jnp.stack([a, a.T])).as_text()


def test_the_cofactor_solve_is_numpys_to_rounding():
    rng = np.random.default_rng(0)
    for _ in range(20):
        M = rng.standard_normal((3, 3)) + 3 * np.eye(3)
        b = rng.standard_normal(3)
        got = np.asarray(_linalg.solve3(jnp.asarray(M), jnp.asarray(b)))
        np.testing.assert_allclose(got, np.linalg.solve(M, b), rtol=1e-12, atol=1e-13)


GUARD = """
import os
os.cpu_count = lambda: 2  # two chunks in flight, whatever the machine
import numpy as np
import ambient
from ambient.rigid_body import ComputedTorque, PDStabilizer, TorqueRigidBody

J = np.diag([1.0, 2.0, 3.0])
n = 8
plants = [TorqueRigidBody(Ji) for Ji in ambient.rigid_body.sample_inertia_near(3, n, J, 0.3)]
ct = ComputedTorque(PDStabilizer(np.eye(3), 4.0, 2.0), J)
x0s = ambient.rigid_body.sample_states(4, n, rate_radius=0.5)
res = ambient.simulate_batch(plants, ct, x0s, np.linspace(0.0, 1.0, 11), solver=ambient.RK4(),
                             dt=0.01, chunk_size=4, progress=False)
print("done", int(np.sum(res.status == "converged") + np.sum(res.status == "not_converged")))
"""


def test_a_two_chunk_sweep_over_drawn_inertias_finishes():
    # In a fresh interpreter, so that a hang is killed with it (a hung thread here would
    # keep the test process from exiting). It takes a few seconds; the limit is generous.
    try:
        out = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(GUARD)],
            capture_output=True,
            text=True,
            timeout=120,
        )
    except subprocess.TimeoutExpired:
        pytest.fail("a two-chunk sweep over drawn inertias did not finish in 120 s (a hang?)")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "done 8"
