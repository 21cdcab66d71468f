"""Where the time of (a) goes: the same RK4 run with one overhead removed at a time.

All rows integrate the paper's PD closed loop (``bench_pd_rk4.py``) with classical RK4,
``dt = 0.01``, from the same ``--n`` initial states, in one process (numba on one thread; XLA
asked for one thread, though its CPU runtime still spins worker threads, which CPU time counts):

- L0 ``vmap(diffeqsolve)``, diffrax's generic Butcher-tableau RK4 (row (d) of the benchmark);
- L1 ``vmap(diffeqsolve)``, ``ambient.RK4`` (hand-written step): what ``simulate_batch`` runs;
- L2 ``vmap(fori_loop(ambient.RK4.step))``: no diffeqsolve driver (no save/step bookkeeping);
- L3 as L2 with the vector field and controller written without 3x3 matmuls (no batched
  ``dot_general`` under vmap; elementwise products of rows);
- L4 as L3 but batch-minor: the time loop outside, ``vmap(step, in_axes=1)`` on a ``(12, N)``
  state, so every component is a contiguous row (what vmap of a whole solve cannot give: the
  while loop's batch axis is always 0);
- (e) the numba SoA kernel on one core.

Run ``python benchmarks/profile_levers.py --n 1024``. Prints ns per trajectory-step (CPU time).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
# One XLA:CPU thread, so that CPU time per row is comparable with the one-core numba row.
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import ambient

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_pd_rk4 import CONTROLLER, DT, K_D, K_E, K_P, R0, SYSTEM, TableauRK4, sample

R0j, KPj, KDj = jnp.asarray(R0), jnp.asarray(K_P), jnp.asarray(K_D)


def field_ambient(t, x, args=None):
    return SYSTEM.vector_field(x, CONTROLLER.control(t, x))


def _mm3(A, B):
    # 3x3 product as a sum of outer products of columns and rows: no dot_general.
    return A[:, 0:1] * B[0] + A[:, 1:2] * B[1] + A[:, 2:3] * B[2]


def _mv3(A, v):
    return A[:, 0] * v[0] + A[:, 1] * v[1] + A[:, 2] * v[2]


def field_elementwise(t, x, args=None):
    R, W = x[:9].reshape(3, 3), x[9:]
    dR = jnp.cross(R, W) - K_E * _mm3(R, _mm3(R.T, R) - jnp.eye(3))  # R hat(W) = rows x W
    E = _mm3(R0j.T, R)
    zk = 0.5 * jnp.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    u = -_mv3(KPj, zk) - _mv3(KDj, W)
    return jnp.concatenate([dR.reshape(9), u])


def diffeqsolve_final(solver, n_steps):
    def one(x0):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field_ambient),
            solver,
            t0=0.0,
            t1=n_steps * DT,
            dt0=DT,
            y0=x0,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.ConstantStepSize(),
            max_steps=n_steps + 16,
        )
        return sol.ys[-1]

    return jax.jit(jax.vmap(one))


def fori_final(field, n_steps):
    solver, term = ambient.RK4(), diffrax.ODETerm(field)

    def one(x0):
        def body(i, carry):
            y, f = carry
            t0 = i * DT
            y1, _, _, f1, _ = solver.step(term, t0, t0 + DT, y, None, f, False)
            return y1, f1

        f0 = solver.init(term, 0.0, DT, x0, None)
        return jax.lax.fori_loop(0, n_steps, body, (x0, f0))[0]

    return jax.jit(jax.vmap(one))


def outer_loop_soa(n_steps):
    def step(y):
        h = DT
        k1 = field_elementwise(0.0, y)
        k2 = field_elementwise(0.0, y + 0.5 * h * k1)
        k3 = field_elementwise(0.0, y + 0.5 * h * k2)
        k4 = field_elementwise(0.0, y + h * k3)
        return y + h / 6 * (k1 + 2 * (k2 + k3) + k4)

    vstep = jax.vmap(step, in_axes=1, out_axes=1)

    def run(x0s):
        return jax.lax.fori_loop(0, n_steps, lambda i, y: vstep(y), x0s.T).T

    return jax.jit(run)


def timed(f, x, repeat):
    jax.block_until_ready(f(x))  # compile
    best, out = None, None
    for _ in range(repeat):
        c = time.process_time()
        out = jax.block_until_ready(f(x))
        dt = time.process_time() - c
        best = dt if best is None or dt < best else best
    return best, np.asarray(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=1024)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    x0s = sample(args.n, 0, 2.0)
    xj = jnp.asarray(x0s)
    rows = [
        ("L0 vmap(diffeqsolve), diffrax tableau RK4", diffeqsolve_final(TableauRK4(), args.steps)),
        ("L1 vmap(diffeqsolve), ambient.RK4 = (a)", diffeqsolve_final(ambient.RK4(), args.steps)),
        ("L2 vmap(fori_loop(RK4.step))", fori_final(field_ambient, args.steps)),
        ("L3 L2 + matmul-free field", fori_final(field_elementwise, args.steps)),
        ("L4 L3 + batch-minor (12, N) outer loop", outer_loop_soa(args.steps)),
    ]
    from _numba_kernel import rk4_pd_soa_serial

    def numba_run(x):
        return rk4_pd_soa_serial(
            np.ascontiguousarray(np.asarray(x).T), DT, args.steps, K_E, R0, K_P, K_D
        ).T

    rows.append(("(e) numba SoA, 1 core", numba_run))
    results = []
    for name, f in rows:
        cpu, out = timed(f, xj, args.repeat)
        results.append((name, cpu, out))
    ref = results[-1][2]
    e_ns = results[-1][1] / (args.n * args.steps) * 1e9
    print(f"N = {args.n}, {args.steps} steps, load {os.getloadavg()}")
    print("| variant | ns / trajectory-step (CPU) | x (e) 1 core | max abs diff vs (e) |")
    print("|---|---:|---:|---:|")
    for name, cpu, out in results:
        ns = cpu / (args.n * args.steps) * 1e9
        print(f"| {name} | {ns:.0f} | {ns / e_ns:.1f}x | {np.max(np.abs(out - ref)):.1e} |")


if __name__ == "__main__":
    main()
