"""Benchmark: the paper's PD closed loop from N random initial conditions, fixed-step RK4.

Case: ``(rigid:tilde:eq)`` with ``k_e = 1`` under ``(linear:control:rigid)`` with
``K_P = 4I``, ``K_D = 2I``, ``R0 = diag(-1, -1, 1)``; ``R(0)`` uniform on SO(3), ``Omega(0)``
uniform in a ball; classical RK4, ``dt = 0.01`` on ``[0, 10]`` (1000 steps).

Methods, timed in one run on the same initial conditions:

- (a) ours: :func:`ambient.simulate_batch` (``jax.vmap`` over the per-trajectory closed loop
  per chunk), RK4, ``dt = 0.01``, saving at ``ts = [0, 10]``: the fast path (the default for
  fixed steps), and ``fast=False`` (the standard path);
- (b) a loop over ``scipy.integrate.solve_ivp`` (RK45, ``max_step = dt``) on a subset;
- (c) a loop over python-control's ``input_output_response`` (same solver) on a subset;
- (d) plain ``jax.vmap`` over ``diffrax.diffeqsolve`` (a classical-RK4 Butcher tableau, and
  Tsit5) at constant step, one jitted call over (a subset of) the batch;
- (e) the hand-written numba kernel ``_numba_kernel.py`` (SoA blocks, all cores and one core).

Run ``python benchmarks/bench_pd_rk4.py --n 1000 --n 100000``, and again with ``--fusion``
(XLA's process-wide multi-output fusion, :func:`ambient.enable_multi_output_fusion`, set
before JAX starts); see ``benchmarks/README.md``.
Not part of the test suite.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import ClassVar

if "--fusion" in sys.argv:  # process-wide, so before JAX starts (as the ambient program does)
    _flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = (
        f"{_flags} --xla_backend_extra_options=xla_cpu_use_multi_output_fusion".strip()
    )

import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import ambient  # noqa: E402

T_END = 10.0
DT = 0.01
N_STEPS = 1000
K_E = 1.0
R0 = np.diag([-1.0, -1.0, 1.0])
K_P = 4.0 * np.eye(3)
K_D = 2.0 * np.eye(3)
# Hand count (README): per vector-field evaluation 195 flops, per RK4 step 4 * 195 + 144.
FLOPS_PER_STEP = 924

SYSTEM = ambient.rigid_body.RigidBody(k_e=K_E)
CONTROLLER = ambient.rigid_body.PDStabilizer(R0, K_P, K_D)


# -- (b), (c): the closed loop in NumPy, as a SciPy / python-control user writes it ----------
def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def field_numpy(t, x):
    R, W = x[:9].reshape(3, 3), x[9:]
    E = R0.T @ R
    zk = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    u = -K_P @ zk - K_D @ W
    dR = R @ _hat(W) - K_E * R @ (R.T @ R - np.eye(3))
    return np.concatenate([dR.reshape(9), u])


SOLVE_IVP_KW = {"method": "RK45", "max_step": DT, "first_step": DT, "rtol": 1e-8, "atol": 1e-10}


def run_scipy(x0s):
    from scipy.integrate import solve_ivp

    out, steps = [], 0
    for x0 in x0s:
        sol = solve_ivp(field_numpy, (0.0, T_END), x0, t_eval=[T_END], **SOLVE_IVP_KW)
        out.append(sol.y[:, -1])
        steps += sol.nfev // 6  # RK45: 6 evaluations per step (FSAL)
    return np.array(out), steps / len(x0s)


def run_control(x0s):
    import control

    plant = control.nlsys(
        lambda t, x, u, params: field_numpy(t, x),
        None,
        states=12,
        inputs=0,
        outputs=12,
        name="pd_closed_loop",
    )
    kw = {k: v for k, v in SOLVE_IVP_KW.items() if k != "method"}
    out = []
    for x0 in x0s:
        resp = control.input_output_response(
            plant,
            timepts=np.array([0.0, T_END]),
            initial_state=x0,
            solve_ivp_method=SOLVE_IVP_KW["method"],
            solve_ivp_kwargs=kw,
        )
        out.append(np.asarray(resp.states)[:, -1])
    return np.array(out)


# -- (d): plain jax.vmap over diffrax ---------------------------------------------------------
class TableauRK4(diffrax.AbstractERK):
    """Classical RK4 as a diffrax Butcher tableau (diffrax's generic explicit RK step)."""

    tableau: ClassVar[diffrax.ButcherTableau] = diffrax.ButcherTableau(
        a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
        b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
        b_error=np.zeros(4),
        c=np.array([0.5, 0.5, 1.0]),
    )
    interpolation_cls: ClassVar = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return 4


def plain_diffrax(solver):
    def field(t, x, args):
        return SYSTEM.vector_field(x, CONTROLLER.control(t, x))

    def one(x0):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            solver,
            t0=0.0,
            t1=T_END,
            dt0=DT,
            y0=x0,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.ConstantStepSize(),
            max_steps=N_STEPS + 16,
        )
        return sol.ys[-1]

    return jax.jit(jax.vmap(one))


# -- helpers ------------------------------------------------------------------------------------
class Clock:
    """Wall and process-CPU seconds of a block (CPU time counts every thread)."""

    def __enter__(self):
        self.w0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.w0
        self.cpu = time.process_time() - self.c0


def sample(n, seed, rate_radius):
    return ambient.rigid_body.sample_states(seed, n, rate_radius=rate_radius)


def paper_initial_state():
    R = ambient.so3.exp(jnp.array([0.0, 2 * np.pi / 3, 0.0]))
    return np.asarray(ambient.rigid_body.pack_state(R, jnp.array([0.0, 1.0, 1.0])))


def machine_info():
    info = {"python": platform.python_version(), "platform": platform.platform()}
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in lscpu.splitlines() if ":" in line)
        for key in ("Model name", "CPU(s)", "Thread(s) per core", "L2 cache", "BogoMIPS"):
            info[key] = fields.get(key, "?").strip()
        info["avx512f"] = "avx512f" in fields.get("Flags", "")
    except (OSError, subprocess.CalledProcessError):
        pass
    versions = {}
    for mod in ("jax", "jaxlib", "diffrax", "equinox", "numpy", "scipy", "control", "numba"):
        try:
            versions[mod] = __import__(mod).__version__
        except ImportError:
            versions[mod] = None
    info["versions"] = versions
    return info


def load():
    return os.getloadavg()


# -- the benchmark --------------------------------------------------------------------------
def bench_n(n, args, kernels):
    x0s = sample(n, args.seed, args.rate_radius)
    rows = []
    ref = {}

    def row(name, n_timed, clock, final, compile_s=None, steps=N_STEPS, note=""):
        per = clock.wall / n_timed
        final = np.asarray(final)
        if "x" not in ref:
            ref["x"] = final
        k = final.shape[0]
        diff = float(np.max(np.abs(final - ref["x"][:k])))
        rows.append(
            {
                "method": name,
                "n_timed": n_timed,
                "wall_s": clock.wall,
                "cpu_s": clock.cpu,
                "us_per_traj": per * 1e6,
                "state_steps_per_s": n_timed * N_STEPS / clock.wall,
                "steps_per_traj": steps,
                "compile_s": compile_s,
                "note": note,
                "max_abs_diff_vs_e": diff,
            }
        )
        print(
            f"  {name:<34} {per * 1e6:12.1f} us/traj  (n={n_timed}, cpu {clock.cpu:.2f}s, "
            f"max |dx| vs first row {diff:.1e})",
            flush=True,
        )

    print(f"N = {n}, load {load()}", flush=True)
    # (e) numba, first: the yardstick every other row is compared with.
    if "e" in args.methods:
        rk4_par, rk4_ser = kernels
        x0T = np.ascontiguousarray(x0s.T)
        for name, fn in (
            ("(e) numba SoA, all cores", rk4_par),
            ("(e) numba SoA, 1 core", rk4_ser),
        ):
            best = None
            for _ in range(args.repeat):
                with Clock() as c:
                    out = fn(x0T, DT, N_STEPS, K_E, R0, K_P, K_D)
                best = c if best is None or c.wall < best.wall else best
            row(name, n, best, out.T)
    # (a) ours: the public batched API.
    if "a" in args.methods:
        ts = np.array([0.0, T_END])
        kw = {
            "solver": ambient.RK4(),
            "dt": DT,
            "chunk_size": args.chunk or min(1024, -(-n // (os.cpu_count() or 1))),
            "progress": False,
            "max_steps": N_STEPS + 16,
        }
        for label, fast in (("(a) ours: simulate_batch (fast path)", True),
                            ("(a) ours: simulate_batch, fast=False", False)):  # fmt: skip
            if fast is False and not args.standard:
                continue
            with Clock() as first:
                ambient.simulate_batch(
                    SYSTEM, CONTROLLER, x0s[: kw["chunk_size"]], ts, fast=fast, **kw
                )
            best, walls = None, []
            for _ in range(args.repeat):
                with Clock() as c:
                    res = ambient.simulate_batch(SYSTEM, CONTROLLER, x0s, ts, fast=fast, **kw)
                walls.append(c.wall)
                best = c if best is None or c.wall < best.wall else best
            chunk_s = best.wall * kw["chunk_size"] / n
            spread = max(walls) / min(walls)
            row(
                label,
                n,
                best,
                res.x_final,
                compile_s=first.wall - chunk_s,
                note=f"chunk_size={kw['chunk_size']}; {np.sum(res.status == 'converged')} converged; "
                f"repeats max/min {spread:.2f}",
            )
    # (a) on all cores: the same API with a local Dask cluster, one single-threaded worker
    # per core (simulate_batch runs its chunks one after another in-process).
    if "a" in args.methods and args.dask_workers > 0:
        from dask.distributed import Client, LocalCluster

        with (
            LocalCluster(
                n_workers=args.dask_workers, threads_per_worker=1, dashboard_address=None
            ) as cluster,
            Client(cluster) as client,
        ):
            kw_d = dict(kw, client=client)
            warm = x0s[: kw["chunk_size"] * args.dask_workers]
            with Clock() as first:  # compiles once in every worker
                ambient.simulate_batch(SYSTEM, CONTROLLER, warm, ts, **kw_d)
            with Clock() as c:
                res_d = ambient.simulate_batch(SYSTEM, CONTROLLER, x0s, ts, **kw_d)
        row(
            f"(a) ours, Dask {args.dask_workers} workers",
            n,
            c,
            res_d.x_final,
            compile_s=first.wall,
            note="client=LocalCluster; compile column: first call incl. worker start",
        )
    # (d) plain vmap over diffrax.
    if "d" in args.methods:
        m = min(n, args.d_max)
        for name, solver in (("(d) vmap(diffrax RK4 tableau)", TableauRK4()),
                             ("(d) vmap(diffrax Tsit5)", diffrax.Tsit5())):  # fmt: skip
            f = plain_diffrax(solver)
            xs = jnp.asarray(x0s[:m])
            with Clock() as first:
                f(xs).block_until_ready()
            c = None
            for _ in range(args.repeat):
                with Clock() as ci:
                    out = np.asarray(f(xs))
                c = ci if c is None or ci.wall < c.wall else c
            note = "" if m == n else f"first {m}"
            row(name, m, c, out, compile_s=first.wall - c.wall, note=note)
    # (b), (c): loops over a subset.
    m = min(n, args.subset)
    if "b" in args.methods:
        with Clock() as c:
            out, steps = run_scipy(x0s[:m])
        row("(b) scipy solve_ivp loop", m, c, out, steps=steps, note=f"first {m}; RK45")
    if "c" in args.methods:
        with Clock() as c:
            out = run_control(x0s[:m])
        row("(c) control.input_output_response", m, c, out, note=f"first {m}; RK45")

    return {"n": n, "rows": rows, "load_after": load()}


def single_trajectory(args):
    x0 = paper_initial_state()
    ts = np.linspace(0.0, T_END, N_STEPS + 1)
    with Clock() as first:
        ambient.simulate(SYSTEM, CONTROLLER, x0, ts, solver=ambient.RK4(), dt=DT)
    times = []
    for _ in range(args.repeat_single):
        with Clock() as c:
            traj = ambient.simulate(SYSTEM, CONTROLLER, x0, ts, solver=ambient.RK4(), dt=DT)
        times.append(c.wall)
    med = float(np.median(times))
    print(
        f"single trajectory (paper's Fig. 1 run, ts = 1001 points): first call {first.wall:.2f}s,"
        f" then median {med * 1e3:.2f} ms (min {min(times) * 1e3:.2f} ms)"
    )
    return {
        "first_call_s": first.wall,
        "compile_s": first.wall - med,
        "median_s": med,
        "min_s": float(min(times)),
        "final_err_R": float(traj.metrics["err_R"][-1]),
    }


def markdown(result):
    lines = []
    for block in result["runs"]:
        n = block["n"]
        rows = block["rows"]
        e = next((r for r in rows if r["method"].startswith("(e) numba SoA, all")), None)
        lines.append(f"\nN = {n:,}\n")
        lines.append(
            "| method | trajectories timed | time / trajectory | state-steps / s | GFLOP/s "
            "| x (e) all cores | max abs diff vs (e) | compile | note |"
        )
        lines.append("|---|---:|---:|---:|---:|---:|---:|---:|---|")
        for r in rows:
            ratio = f"{r['us_per_traj'] / e['us_per_traj']:.1f}x" if e else "-"
            diff = r.get("max_abs_diff_vs_e")
            diff = "-" if diff is None else f"{diff:.1e}"
            comp = "-" if r["compile_s"] is None else f"{r['compile_s']:.1f} s"
            lines.append(
                f"| {r['method']} | {r['n_timed']:,} | {_fmt_time(r['us_per_traj'])} | "
                f"{r['state_steps_per_s']:.3g} | {r['state_steps_per_s'] * FLOPS_PER_STEP / 1e9:.2g} | "
                f"{ratio} | {diff} | {comp} | {r['note']} |"
            )
    return "\n".join(lines)


def _fmt_time(us):
    return f"{us / 1e3:.1f} ms" if us >= 1e3 else f"{us:.1f} us"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, action="append", help="batch size (repeatable)")
    p.add_argument("--subset", type=int, default=20, help="trajectories timed for (b), (c)")
    p.add_argument("--d-max", type=int, default=10_000, help="trajectories timed for (d)")
    p.add_argument(
        "--chunk", type=int, default=0, help="chunk_size for (a); 0: min(1024, N / cores)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate-radius", type=float, default=2.0, help="ball of initial rates")
    p.add_argument("--repeat", type=int, default=1, help="timed repeats of (a), (d), (e): best")
    p.add_argument("--repeat-single", type=int, default=20)
    p.add_argument("--methods", default="abcde", help="subset of abcde to run")
    p.add_argument(
        "--dask-workers", type=int, default=0, help="(a) again on a local Dask cluster (0: skip)"
    )
    p.add_argument("--json", type=Path, help="write all numbers here")
    p.add_argument(
        "--fusion",
        action="store_true",
        help="opt in to XLA's process-wide multi-output fusion (before JAX starts)",
    )
    p.add_argument(
        "--no-standard", dest="standard", action="store_false", help="skip (a) with fast=False"
    )
    p.add_argument(
        "--peak-gflops",
        type=float,
        default=134.4,
        help="float64 peak of the machine (default: 2 cores x 2.1 GHz x 2 AVX-512 FMA x 8 x 2)",
    )
    args = p.parse_args(argv)
    ns = args.n or [1000]
    if args.fusion and not ambient.enable_multi_output_fusion(quiet=True):
        raise SystemExit("--fusion: JAX had started before the option could be set")

    info = machine_info()
    info["date"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    info["command"] = " ".join([Path(sys.executable).name, *sys.argv])
    info["load_start"] = load()
    info["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "")
    print(json.dumps(info, indent=1))

    kernels = None
    if "e" in args.methods:
        from _numba_kernel import rk4_pd_soa, rk4_pd_soa_serial

        x = np.ascontiguousarray(sample(8, 1, 1.0).T)
        with Clock() as c:
            rk4_pd_soa(x, DT, 2, K_E, R0, K_P, K_D)
            rk4_pd_soa_serial(x, DT, 2, K_E, R0, K_P, K_D)
        print(f"numba compile/load (cached after the first run): {c.wall:.1f}s")
        import numba

        info["numba_threads"] = numba.get_num_threads()
        kernels = (rk4_pd_soa, rk4_pd_soa_serial)

    result = {"info": info, "runs": [], "single": single_trajectory(args)}
    for n in ns:
        result["runs"].append(bench_n(n, args, kernels))
    info["load_end"] = load()
    print(markdown(result))
    floor = FLOPS_PER_STEP * N_STEPS / (args.peak_gflops * 1e9)
    print(
        f"flop floor: {FLOPS_PER_STEP} flops/step x {N_STEPS} steps / {args.peak_gflops} GFLOP/s"
        f" = {floor * 1e6:.1f} us per trajectory"
    )
    print(f"load at start {info['load_start']}, at end {info['load_end']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":  # the guard matters: Dask's worker processes import this file
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
