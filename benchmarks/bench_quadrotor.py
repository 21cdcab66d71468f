"""Benchmark: the quadrotor batch (issue 9, part 8), fixed-step RK4, per trajectory.

Case: Lee's quadrotor ``ambient.quadrotor.Quadrotor()`` (``k_e = 1``, no rotor limits) at
hover, from ``N`` states at rest at the origin with ``R(0)`` uniform on SO(3) and ``Omega(0)``
uniform in the ball of radius 1 rad/s (``ambient.experiments.sample_initial_states``); classical
RK4, ``dt = 0.005`` on ``[0, 10]`` (2000 steps). Controllers: Lee's geometric controller
(``Omega_c``, ``dOmega_c`` by nested forward-mode autodiff) and the ambient LQR at hover.

Methods, on the same initial conditions:

- (a) :func:`ambient.simulate_batch` over all ``N`` (``ts = [0, 10]``, one chunk per core);
- (b) a Python loop of :func:`ambient.simulate` (same solver and step), on a subset;
- (c) a Python loop of ``scipy.integrate.solve_ivp`` (RK45 with its step capped at ``dt``) on
  a subset, with the closed loop as (c1) NumPy (LQR only: Lee's ``Omega_c`` and ``dOmega_c``
  have no NumPy form here) and (c2) the same JAX closed loop under ``jax.jit``, called once per
  stage evaluation, as a SciPy user would.

Run ``python benchmarks/bench_quadrotor.py --n 1000``; see ``benchmarks/README.md``. Not part of
the test suite.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from bench_pd_rk4 import Clock, load, machine_info

import ambient
import ambient.experiments

Q = ambient.quadrotor
EX = ambient.experiments
T_END, DT = 10.0, 0.005
N_STEPS = int(round(T_END / DT))
SOLVE_IVP_KW = {"method": "RK45", "max_step": DT, "first_step": DT, "rtol": 1e-8, "atol": 1e-10}

PLANT = Q.Quadrotor()
CONTROLLERS = {
    "lee": Q.LeeController(Q.hover_reference(PLANT), PLANT),
    "lqr": Q.hover_lqr(PLANT)[0],
}


def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def lqr_field_numpy():
    """The LQR closed loop in NumPy: Lee's equations with the constraint term and
    ``u = u0 - K (x - x0)``."""
    ctrl = CONTROLLERS["lqr"]
    K, x_h, u_h = (np.asarray(a) for a in (ctrl.K, ctrl.x0, ctrl.u0))
    m, g, J, k_e = (np.asarray(a) for a in (PLANT.mass, PLANT.gravity, PLANT.inertia, PLANT.k_e))
    J_inv, e3 = np.linalg.inv(J), np.array([0.0, 0.0, 1.0])

    def f(t, s):
        u = u_h - K @ (s - x_h)
        v, R, W = s[3:6], s[6:15].reshape(3, 3), s[15:]
        dv = g * e3 - u[0] / m * (R @ e3)
        dR = R @ _hat(W) - k_e * R @ (R.T @ R - np.eye(3))
        dW = J_inv @ (u[1:] - np.cross(W, J @ W))
        return np.concatenate([v, dv, dR.reshape(9), dW])

    return f


def jax_field(ctrl):
    f = jax.jit(lambda t, s: PLANT.vector_field(s, ctrl.control(t, s)))
    return lambda t, s: np.asarray(f(t, s))


def run_scipy(field, x0s):
    from scipy.integrate import solve_ivp

    out, nfev = [], 0
    for x0 in x0s:
        sol = solve_ivp(field, (0.0, T_END), x0, t_eval=[T_END], **SOLVE_IVP_KW)
        out.append(sol.y[:, -1])
        nfev += sol.nfev
    return np.array(out), nfev / len(x0s)


def bench(name, n, args):
    ctrl = CONTROLLERS[name]
    x0s = EX.sample_initial_states(args.seed, n)
    ts = np.array([0.0, T_END])
    rows, ref = [], {}

    def row(method, n_timed, clock, final, compile_s=None, note=""):
        final = np.asarray(final)
        ref.setdefault("x", final)
        k = final.shape[0]
        ok = np.all(np.isfinite(final), axis=1) & np.all(np.isfinite(ref["x"][:k]), axis=1)
        diff = float(np.max(np.abs(final[ok] - ref["x"][:k][ok]))) if ok.any() else float("nan")
        per = clock.wall / n_timed
        rows.append(
            {
                "controller": name,
                "method": method,
                "n_timed": n_timed,
                "wall_s": clock.wall,
                "cpu_s": clock.cpu,
                "us_per_traj": per * 1e6,
                "compile_s": compile_s,
                "max_abs_diff_vs_a": diff,
                "note": note,
            }
        )
        print(
            f"  {name:<4} {method:<38} {per * 1e3:10.2f} ms/traj (n={n_timed}, cpu "
            f"{clock.cpu:.1f}s, max |dx| vs (a) {diff:.1e}) {note}",
            flush=True,
        )

    chunk = args.chunk or min(1024, -(-n // (os.cpu_count() or 1)))
    kw = {"solver": ambient.RK4(), "dt": DT, "chunk_size": chunk, "progress": False}
    with Clock() as first:
        ambient.simulate_batch(PLANT, ctrl, x0s[:chunk], ts, **kw)
    best = None
    for _ in range(args.repeat):
        with Clock() as c:
            res = ambient.simulate_batch(PLANT, ctrl, x0s, ts, **kw)
        best = c if best is None or c.wall < best.wall else best
    row(
        "(a) simulate_batch",
        n,
        best,
        res.x_final,
        compile_s=first.wall - best.wall * chunk / n,
        note=f"chunk_size={chunk}; {int(res.diverged.sum())} diverged",
    )
    m = min(n, args.subset)
    with Clock() as first:
        ambient.simulate(PLANT, ctrl, x0s[0], ts, solver=ambient.RK4(), dt=DT, throw=False)
    with Clock() as c:
        out = [
            ambient.simulate(PLANT, ctrl, x, ts, solver=ambient.RK4(), dt=DT, throw=False).xs[-1]
            for x in x0s[:m]
        ]
    row("(b) simulate, Python loop", m, c, out, compile_s=first.wall - c.wall / m)
    fields = [("(c2) solve_ivp loop, jitted JAX field", jax_field(ctrl))]
    if name == "lqr":
        fields.insert(0, ("(c1) solve_ivp loop, NumPy field", lqr_field_numpy()))
    for method, field in fields:
        field(0.0, x0s[0])  # compile the JAX field outside the clock
        mm = min(m, args.scipy_subset)
        with Clock() as c:
            out, nfev = run_scipy(field, x0s[:mm])
        row(method, mm, c, out, note=f"RK45, {nfev:.0f} evaluations/trajectory")
    return rows


def markdown(rows):
    lines = [
        "| controller | method | trajectories timed | time / trajectory | x (a) | max abs diff "
        "vs (a) | compile | note |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    base = {r["controller"]: r["us_per_traj"] for r in rows if r["method"].startswith("(a)")}
    for r in rows:
        per = r["us_per_traj"]
        t = f"{per / 1e3:.2f} ms" if per >= 1e3 else f"{per:.0f} us"
        comp = "-" if r["compile_s"] is None else f"{r['compile_s']:.1f} s"
        lines.append(
            f"| {r['controller']} | {r['method']} | {r['n_timed']:,} | {t} | "
            f"{per / base[r['controller']]:.0f}x | {r['max_abs_diff_vs_a']:.1e} | {comp} | "
            f"{r['note']} |"
        )
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=1000, help="batch size for (a)")
    p.add_argument("--subset", type=int, default=20, help="trajectories timed for (b)")
    p.add_argument("--scipy-subset", type=int, default=5, help="trajectories timed for (c)")
    p.add_argument("--chunk", type=int, default=0, help="chunk_size; 0: min(1024, N / cores)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeat", type=int, default=1, help="timed repeats of (a): best")
    p.add_argument("--controllers", default="lee,lqr")
    p.add_argument("--json", type=Path, help="write all numbers here")
    args = p.parse_args(argv)
    info = machine_info()
    info["date"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    info["command"] = " ".join([Path(sys.executable).name, *sys.argv])
    info["load_start"] = load()
    print(json.dumps(info, indent=1))
    t0 = time.perf_counter()
    rows = []
    for name in args.controllers.split(","):
        rows += bench(name, args.n, args)
    info["load_end"] = load()
    info["total_s"] = time.perf_counter() - t0
    table = markdown(rows)
    print(table)
    if args.json:
        args.json.write_text(json.dumps({"info": info, "rows": rows, "n": args.n}, indent=1))
    return 0


if __name__ == "__main__":
    jnp.zeros(())  # initialise JAX (float64 is on via ambient) before timing anything
    sys.exit(main())
