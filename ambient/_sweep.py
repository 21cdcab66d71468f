"""Sweep orchestration: chunks, progress, files, resume and Dask.

A sweep splits ``N`` initial states into chunks of ``chunk_size`` (the last one padded, so one
compilation serves all), solves each chunk with :func:`ambient._batch.solve_chunk` and, when a
``directory`` is given, writes each finished chunk to ``chunk_NNNNNN.npz`` atomically beside a
``manifest.json`` of the sweep's parameters. Running the same sweep again into the same
directory loads the finished chunks instead of recomputing them.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import types
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from ._batch import BatchResult, BatchSpec, solve_chunk, stack_modules
from ._controller import AbstractController
from ._errors import NotOnManifoldError, ShapeError, SweepMismatchError
from ._simulate import _stepping
from ._system import AbstractSystem
from ._validate import check_finite, shape_str

MANIFEST = "manifest.json"
_FORMAT = "ambient-sweep/1"


def simulate_batch(
    system: AbstractSystem | Sequence[AbstractSystem],
    controller: AbstractController | Sequence[AbstractController],
    x0s,
    ts,
    *,
    solver: diffrax.AbstractSolver | None = None,
    dt: float | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-10,
    max_steps: int = 200_000,
    threshold: float = 1e-3,
    converge_on: Sequence[str] | None = None,
    history: bool = False,
    chunk_size: int = 1024,
    manifold_tol: float | None = 1e-6,
    directory: str | os.PathLike | None = None,
    metadata: Mapping[str, Any] | None = None,
    client=None,
    progress: bool | None = None,
    on_chunk: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Simulate a closed loop from each of ``N`` initial states, in chunks.

    Each chunk is ``jax.vmap`` over :func:`ambient.solve_closed_loop`, so every trajectory is
    the one :func:`ambient.simulate` would compute; a diverging trajectory is flagged and
    leaves the others untouched.

    **Arguments:**

    - ``system``, ``controller``: as for :func:`ambient.simulate`; or either one a sequence
      of ``N`` of them, one per trajectory (drawn parameters such as inertias or gains),
      that differ only in the values of their array fields.
    - ``x0s``: initial states, shape ``(N, n)``.
    - ``ts``: save times, shape ``(T,)``, strictly increasing, ``T >= 2``. Convergence and
      divergence times are resolved on this grid, so a coarse grid (say 101 points) with a
      fine fixed step ``dt`` is the usual choice.
    - ``solver``, ``dt``, ``rtol``, ``atol``, ``max_steps``: as for :func:`ambient.simulate`
      (:class:`ambient.RK4` with a fixed ``dt`` is the fast choice).
    - ``threshold``: a trajectory has converged when its error, the maximum of the metrics
      named in ``converge_on`` (default: all of ``system.metrics``), is ``<= threshold`` at
      every save time from ``t_converged`` to the end.
    - ``history``: also keep every metric at every save time (shape ``(N, T)`` each).
    - ``chunk_size``: trajectories per chunk; bounds memory (about
      ``chunk_size * T * n`` floats per chunk). Without ``client``, one chunk per CPU core
      runs at a time, each in its own thread.
    - ``manifold_tol``: how far each initial state may be from the state manifold; ``None``
      allows any.
    - ``directory``: if given, write each finished chunk there as it completes, with a
      ``manifest.json``; rerunning the same sweep resumes, loading finished chunks.
    - ``metadata``: JSON-serializable values recorded in the manifest (and compared on
      resume), e.g. the sampler's seed.
    - ``client``: a ``dask.distributed.Client`` or a scheduler address; each chunk becomes a
      task on that cluster.
    - ``progress``: ``True`` shows a progress bar over chunks, ``False`` never; ``None``
      (default) shows it only once the run has taken more than 3 seconds.
    - ``on_chunk``: called as ``on_chunk(index, n_chunks)`` after each newly computed chunk
      has been stored (not for chunks loaded on resume).

    **Returns:** a :class:`~ambient.BatchResult`.

    **Raises:** :class:`~ambient.ShapeError`, :class:`~ambient.NonFiniteError`,
    :class:`~ambient.NotOnManifoldError`, ``ValueError`` on bad input;
    :class:`~ambient.SweepMismatchError` when ``directory`` holds a different sweep.
    """
    systems, n_systems = _one_or_many(system, AbstractSystem, "system")
    controllers, n_controllers = _one_or_many(controller, AbstractController, "controller")
    system_batched, controller_batched = n_systems > 0, n_controllers > 0
    first_system = _first(systems, system_batched)
    first_controller = _first(controllers, controller_batched)
    x0s = _check_x0s(first_system, x0s, manifold_tol)
    for name, count in (("system", n_systems), ("controller", n_controllers)):
        if count and count != x0s.shape[0]:
            raise ShapeError(
                f"{name} is a sequence of {count} but x0s has {x0s.shape[0]} rows; give one "
                "per trajectory."
            )
    ts = _check_ts(ts)
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number or None, got {dt!r}.")
    if not (isinstance(chunk_size, int | np.integer) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}.")
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold must be a positive number, got {threshold!r}.")
    names = list(first_system.metrics(x0s[0], first_controller.reference(ts[0])[0]))
    converge_on = tuple(names if converge_on is None else converge_on)
    unknown = [c for c in converge_on if c not in names]
    if unknown or not converge_on:
        raise ValueError(f"converge_on must name metrics among {names}, got {list(converge_on)}.")
    solver = diffrax.Tsit5() if solver is None else solver
    spec = BatchSpec(
        system=systems,
        controller=controllers,
        ts=ts,
        solver=solver,
        stepsize_controller=_stepping(solver, dt, rtol, atol),
        dt0=None if dt is None else jnp.asarray(dt, dtype=jnp.float64),
        max_steps=int(max_steps),
        threshold=jnp.asarray(threshold, dtype=jnp.float64),
        converge_on=converge_on,
        history=bool(history),
        system_batched=system_batched,
        controller_batched=controller_batched,
    )
    n = x0s.shape[0]
    size = int(min(chunk_size, n))
    n_chunks = -(-n // size)
    bounds = [(i * size, min((i + 1) * size, n)) for i in range(n_chunks)]

    chunks: dict[int, dict[str, np.ndarray]] = {}
    store = None
    if directory is not None:
        params = {
            "n_trajectories": n,
            "chunk_size": size,
            "ts": ts.tolist(),
            "solver": type(solver).__name__,
            "dt": None if dt is None else float(dt),
            "rtol": None if dt is not None else float(rtol),
            "atol": None if dt is not None else float(atol),
            "max_steps": int(max_steps),
            "threshold": float(threshold),
            "converge_on": list(converge_on),
            "history": bool(history),
            "manifold_tol": manifold_tol,
            "system": type(first_system).__name__,
            "controller": type(first_controller).__name__,
            "fingerprint": {
                "x0s": _digest(x0s),
                "system": fingerprint(systems),
                "controller": fingerprint(controllers),
            },
            "metadata": dict(metadata or {}),
        }
        try:  # normalised as JSON stores it, so tuples and lists compare equal on resume
            params = json.loads(json.dumps(params))
        except TypeError as e:
            raise TypeError(f"metadata must be JSON-serializable: {e}") from None
        store = _Store(Path(directory), params)
        chunks.update(store.load_finished(n_chunks))
    todo = [i for i in range(n_chunks) if i not in chunks]

    def padded(i):
        lo, hi = bounds[i]
        block = x0s[lo:hi]
        if hi - lo < size:  # repeat the last state so every chunk has one shape
            block = np.concatenate([block, np.repeat(block[-1:], size - (hi - lo), axis=0)])
        return block

    def finish(i, out):
        k = bounds[i][1] - bounds[i][0]
        out = {key: v[:k] for key, v in out.items()}
        if store is not None:
            store.write_chunk(i, out)
        chunks[i] = out
        bar.update(1)
        if on_chunk is not None:
            on_chunk(i, n_chunks)

    show = progress is not False
    bar = tqdm(
        total=n_chunks,
        initial=n_chunks - len(todo),
        unit="chunk",
        desc="sweep",
        disable=not show,
        delay=0.0 if progress else 3.0,
    )
    try:
        if client is None:
            _run_local([spec.rows(*bounds[i], size) for i in todo], todo, padded, finish)
        else:
            _run_dask(client, [spec.rows(*bounds[i], size) for i in todo], todo, padded, finish)
    finally:
        bar.close()
    return BatchResult.from_chunks(
        [chunks[i] for i in range(n_chunks)], ts, threshold, converge_on
    )


def _run_local(specs, todo, padded, finish):
    # JAX releases the GIL while a chunk runs, so one thread per core runs chunks on all
    # cores (2.3x on 2 cores, benchmarks/README.md). Chunks are finished (stored, counted)
    # in order, in this thread, with at most one per core in flight.
    workers = max(1, min(os.cpu_count() or 1, len(todo)))
    if workers == 1:
        for i, spec in zip(todo, specs, strict=True):
            finish(i, solve_chunk(spec, padded(i)))
        return
    with ThreadPoolExecutor(workers) as pool:
        pending: deque = deque()
        for i, spec in zip(todo, specs, strict=True):
            pending.append((i, pool.submit(solve_chunk, spec, padded(i))))
            if len(pending) == workers:
                j, future = pending.popleft()
                finish(j, future.result())
        while pending:
            j, future = pending.popleft()
            finish(j, future.result())


def _run_dask(client, specs, todo, padded, finish):
    try:
        from dask.distributed import Client, as_completed
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "client=... needs dask.distributed: pip install 'ambient-control[dask]'."
        ) from e
    own = isinstance(client, str)
    if own:
        client = Client(client)
    futures = []
    try:
        if all(s is specs[0] for s in specs):  # nothing batched: ship the spec once
            specs = [client.scatter(specs[0], broadcast=True)] * len(specs) if specs else []
        futures = [
            client.submit(solve_chunk, spec, padded(i), pure=False)
            for spec, i in zip(specs, todo, strict=True)
        ]
        index = {f.key: i for f, i in zip(futures, todo, strict=True)}
        for future in as_completed(futures):
            finish(index[future.key], future.result())
    finally:
        for f in futures:
            f.cancel()
        if own:
            client.close()


def load_batch(directory: str | os.PathLike) -> BatchResult:
    """The :class:`~ambient.BatchResult` of a finished sweep written to ``directory``.

    **Raises:** ``FileNotFoundError`` when the manifest or a chunk is missing.
    """
    directory = Path(directory)
    path = directory / MANIFEST
    if not path.exists():
        raise FileNotFoundError(f"No sweep manifest {path}.")
    params = json.loads(path.read_text())["params"]
    n_chunks = -(-params["n_trajectories"] // params["chunk_size"])
    chunks = _load_chunks(directory, n_chunks)
    missing = [i for i in range(n_chunks) if i not in chunks]
    if missing:
        raise FileNotFoundError(
            f"The sweep in {directory} is unfinished: {len(missing)} of {n_chunks} chunks "
            f"missing (first: {_Store.chunk_name(missing[0])}). Rerun it to resume."
        )
    return BatchResult.from_chunks(
        [chunks[i] for i in range(n_chunks)],
        params["ts"],
        params["threshold"],
        params["converge_on"],
    )


class _Store:
    """A sweep directory: ``manifest.json`` and one ``.npz`` per finished chunk."""

    def __init__(self, directory: Path, params: dict):
        self.directory = directory
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / MANIFEST
        manifest = {"format": _FORMAT, "params": params}
        if path.exists():
            old = json.loads(path.read_text())
            old_params = old.get("params", {})
            diff = sorted(
                k for k in set(old_params) | set(params) if old_params.get(k) != params.get(k)
            )
            if old.get("format") != _FORMAT or diff:
                details = "; ".join(
                    f"{k}: {_short(old_params.get(k))} there, {_short(params.get(k))} now"
                    for k in diff
                )
                raise SweepMismatchError(
                    f"{path} records a different sweep ({details}). Use another directory, "
                    "or delete this one to start over."
                )
        else:
            _atomic_write(path, lambda f: f.write(json.dumps(manifest, indent=1).encode()))
        for stale in directory.glob(".chunk_*.tmp"):  # left by a run killed mid-write
            stale.unlink(missing_ok=True)

    @staticmethod
    def chunk_name(i: int) -> str:
        return f"chunk_{i:06d}.npz"

    def load_finished(self, n_chunks: int) -> dict[int, dict[str, np.ndarray]]:
        return _load_chunks(self.directory, n_chunks)

    def write_chunk(self, i: int, arrays: dict[str, np.ndarray]) -> None:
        _atomic_write(self.directory / self.chunk_name(i), lambda f: np.savez(f, **arrays))  # type: ignore[arg-type]


def _load_chunks(directory: Path, n_chunks: int) -> dict[int, dict[str, np.ndarray]]:
    out = {}
    for i in range(n_chunks):
        path = directory / _Store.chunk_name(i)
        if path.exists():
            with np.load(path) as data:
                out[i] = {k: data[k] for k in data.files}
    return out


def _atomic_write(path: Path, write: Callable) -> None:
    """Write through a temporary file in the same directory, then ``os.replace`` it, so a
    reader never sees a partial file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _digest(arr) -> str:
    arr = np.ascontiguousarray(np.asarray(arr))
    h = hashlib.sha256(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.tobytes())
    return h.hexdigest()[:16]


def fingerprint(obj) -> str:
    """A stable digest of a pytree (a system or a controller): its structure, its array
    values, and for functions their code and closed-over values."""
    h = hashlib.sha256()
    _feed(h, obj, depth=0)
    return h.hexdigest()[:16]


def _feed(h, obj, depth: int) -> None:
    if depth > 20:
        h.update(b"<deep>")
        return
    if isinstance(obj, types.FunctionType):
        h.update(f"fn:{obj.__module__}.{obj.__qualname__}".encode())
        h.update(obj.__code__.co_code)
        h.update(repr(obj.__code__.co_consts).encode())
        for cell in obj.__closure__ or ():
            _feed(h, cell.cell_contents, depth + 1)
        return
    if isinstance(obj, np.ndarray | jax.Array | np.generic):
        h.update(_digest(obj).encode())
        return
    if isinstance(obj, int | float | str | bool | type(None)):
        h.update(repr(obj).encode())
        return
    leaves, treedef = jax.tree_util.tree_flatten(obj)
    if len(leaves) == 1 and leaves[0] is obj:  # an opaque leaf
        h.update(f"obj:{type(obj).__module__}.{type(obj).__qualname__}".encode())
        return
    h.update(str(treedef).encode())
    for leaf in leaves:
        _feed(h, leaf, depth + 1)


def _check_ts(ts) -> jax.Array:
    ts = jnp.asarray(ts, dtype=jnp.float64)
    if ts.ndim != 1 or ts.shape[0] < 2:
        raise ShapeError(f"ts must have shape (T,) with T >= 2, got shape {shape_str(ts.shape)}.")
    check_finite("ts", ts)
    if not bool(jnp.all(jnp.diff(ts) > 0)):
        raise ValueError("ts must be strictly increasing.")
    return ts


def _one_or_many(obj, kind: type, name: str) -> tuple[Any, int]:
    """``(obj, 0)`` for one module; ``(stacked, N)`` for a sequence of ``N``."""
    if isinstance(obj, kind):
        return obj, 0
    if isinstance(obj, Sequence) and obj and all(isinstance(o, kind) for o in obj):
        return stack_modules(obj, name), len(obj)
    raise TypeError(
        f"{name} must be an {kind.__name__} or a non-empty sequence of them, got "
        f"{type(obj).__name__}."
    )


def _first(obj, batched: bool):
    if not batched:
        return obj
    dyn, static = eqx.partition(obj, eqx.is_array)
    return eqx.combine(jax.tree_util.tree_map(lambda a: a[0], dyn), static)


def _check_x0s(system: AbstractSystem, x0s, tol: float | None) -> np.ndarray:
    x0s = np.asarray(x0s, dtype=np.float64)
    n = system.state_dim
    if x0s.ndim != 2 or x0s.shape[1] != n or x0s.shape[0] < 1:
        raise ShapeError(
            f"x0s must have shape (N, {n}) with N >= 1, got shape {shape_str(x0s.shape)}."
        )
    check_finite("x0s", x0s)
    system.check_state(x0s[0], tol)  # the system's own checks, on one row
    constraint = getattr(system, "constraint", None)
    if tol is not None and constraint is not None:
        dist = np.asarray(jax.vmap(lambda x: jnp.linalg.norm(constraint(x)))(x0s))
        bad = np.flatnonzero(dist > tol)
        if bad.size:
            i = int(bad[0])
            raise NotOnManifoldError(
                f"x0s[{i}] is {dist[i]:.3g} from the state manifold (tolerance {tol:g}); "
                f"{bad.size} of {x0s.shape[0]} rows are off it. Pass manifold_tol=None to "
                "start off the manifold deliberately."
            )
    return x0s
