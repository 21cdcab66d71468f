"""First calls: what a user waits for before the first result (issue 17.2, 17.3).

Each row runs in a fresh interpreter, because a first call is what a new process pays: the
process boundary is the subject. Rows:

- ``batch``: the paper's PD loop (Fig. 1 gains, ``k_e = 1``), RK4, ``dt = 0.01``, 10 s, 101
  save points, N = 2048 sampled initial states: first and second ``simulate_batch``;
- ``simulate``: the same loop, one trajectory, 1001 save points: first and second call;
- ``lee``: the quadrotor with Lee's controller on Lee's case 1, 1 s, RK4, ``dt = 0.005``;
- ``tvlqr``: the ambient ``tracking_tvlqr`` design along Lee's case 1 (the experiment's);
- ``reproduce`` and ``quadrotor-montecarlo --n 1``: the ``ambient`` program's wall time, with
  the compilation cache off, then on with an empty folder, then on again (warm);
- ``sweep-resume``: ``ambient sweep --n 4096 --chunk-size 1024``, then the same command on
  its directory with two chunk files removed, with the cache on (cold, then resumed warm).

The library rows run with the compilation cache off (the library leaves it off unless
``ambient.enable_compilation_cache()`` is called). Run
``python benchmarks/bench_first_call.py [--json FILE] [--only ROW ...]`` from the repository root
on an otherwise idle machine; it prints the load average beside each row.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

LIBRARY_ROWS = {
    "batch": """
import jax.numpy as jnp, numpy as np, ambient
rb = ambient.rigid_body
system = rb.RigidBody(k_e=1.0)
ctrl = rb.PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), K_P=4.0, K_D=2.0)
x0s = rb.sample_states(0, 2048, rate_radius=2.0)
ts = np.linspace(0, 10, 101)
def call(i):
    return ambient.simulate_batch(system, ctrl, x0s, ts, solver=ambient.RK4(), dt=0.01,
                                  progress=False).status
""",
    "simulate": """
import jax.numpy as jnp, numpy as np, ambient
rb = ambient.rigid_body
system = rb.RigidBody(k_e=1.0)
ctrl = rb.PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), K_P=4.0, K_D=2.0)
x0s = rb.sample_states(0, 2, rate_radius=2.0)
def call(i):
    return ambient.simulate(system, ctrl, x0s[i], np.linspace(0, 10, 1001),
                            solver=ambient.RK4(), dt=0.01).xs
""",
    "lee": """
import jax.numpy as jnp, ambient
from ambient.experiments import lee_setup
plant, ctrl, x0, _ = lee_setup(1)
def call(i):
    x = x0.at[0].add(0.1 * i)
    return ambient.simulate(plant, ctrl, x, jnp.linspace(0, 1, 201), solver=ambient.RK4(),
                            dt=0.005).xs
""",
    "tvlqr": """
from ambient.experiments import ambient_controller
def call(i):
    return ambient_controller(1)
""",
}

TIMER = """
import time, jax
{setup}
for i in range(2):
    t = time.perf_counter()
    jax.block_until_ready(call(i))
    print(f"CALL{{i}} {{time.perf_counter() - t:.3f}}", flush=True)
"""


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def _library_row(name: str) -> dict:
    env = {**os.environ, "AMBIENT_CACHE": "0", "JAX_PLATFORMS": "cpu"}
    load = _load()
    t = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", TIMER.format(setup=LIBRARY_ROWS[name])],
        capture_output=True,
        text=True,
        env=env,
    )
    if out.returncode:
        raise SystemExit(f"row {name} failed:\n{out.stderr}")
    out = out.stdout
    total = time.perf_counter() - t
    calls = [float(line.split()[1]) for line in out.splitlines() if line.startswith("CALL")]
    return {"row": name, "first_s": calls[0], "second_s": calls[1],
            "process_s": round(total, 2), "load": load}  # fmt: skip


def _program(args: list[str], cache: str | None, cwd: pathlib.Path) -> float:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    if cache is None:
        env["AMBIENT_CACHE"] = "0"
    else:
        env.pop("AMBIENT_CACHE", None)
        env["AMBIENT_CACHE_DIR"] = cache
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ambient", *args], cwd=cwd, env=env, check=True,
                   capture_output=True)  # fmt: skip
    return round(time.perf_counter() - t, 2)


def _program_row(name: str, args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        row: dict = {"row": name, "load": _load()}
        row["cache_off_s"] = _program(args, None, tmp)
        row["cache_cold_s"] = _program(args, str(tmp / "cache"), tmp)
        row["cache_warm_s"] = _program(args, str(tmp / "cache"), tmp)
        return row


def _sweep_row() -> dict:
    args = ["sweep", "--n", "4096", "--chunk-size", "1024", "--out", "sw"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        row: dict = {"row": "sweep-resume", "load": _load()}
        row["cold_s"] = _program(args, str(tmp / "cache"), tmp)
        chunks = sorted((tmp / "sw").glob("chunk*"))
        for path in chunks[-2:]:
            path.unlink()
        row["resumed_warm_s"] = _program(args, str(tmp / "cache"), tmp)
        row["chunks_removed"] = len(chunks[-2:])
        return row


ROWS = {
    **{name: (lambda name=name: _library_row(name)) for name in LIBRARY_ROWS},
    "reproduce": lambda: _program_row("reproduce", ["reproduce", "--out", "figs"]),
    "quadrotor-montecarlo": lambda: _program_row(
        "quadrotor-montecarlo", ["reproduce", "quadrotor-montecarlo", "--n", "1", "--out", "q"]
    ),
    "sweep-resume": _sweep_row,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", help="write the rows to this file")
    parser.add_argument("--only", nargs="+", choices=list(ROWS), help="run only these rows")
    args = parser.parse_args()
    rows = []
    for name in args.only or ROWS:
        row = ROWS[name]()
        print(json.dumps(row), flush=True)
        rows.append(row)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
