"""``simulate_batch``: a sweep as options -> chunks -> executor -> store -> result.

A sweep splits ``N`` initial states into chunks of ``chunk_size`` (the last one padded, so one
compilation serves all), solves each chunk with ``solve_chunk`` in an
executor (threads here, or Dask) and, when a ``directory`` is given, writes each finished chunk
through a ``Store``. Running the same sweep again into the same
directory loads the finished chunks instead of recomputing them.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._errors import (
    AmbientWarning,
    ArgumentError,
    ArgumentTypeError,
    ShapeError,
    SweepFileError,
    SweepNotFoundError,
)
from .._simulation.fixed_step import on_grid
from .._simulation.options import SolveOptions
from .._simulation.scalarize import multi_output_fusion_enabled
from .._simulation.stability import check_initial_states
from .._validate import (
    as_real_array,
    check_bool,
    check_finite,
    check_optional_bool,
    describe,
    positive_int,
    positive_number,
    shape_str,
)
from .chunk import BatchSpec, stack_modules
from .executors import check_client, run_dask, run_local
from .result import BatchResult
from .states import SampledStates
from .store import MANIFEST, Store, digest, fingerprint, load_chunks, read_manifest

#: A sweep holds at most this many chunks (raise ``chunk_size`` beyond).
MAX_CHUNKS = 1_000_000


def simulate_batch(
    system: AbstractSystem | Sequence[AbstractSystem],
    controller: AbstractController | Sequence[AbstractController],
    x0s,
    ts,
    *,
    options: SolveOptions | None = None,
    threshold: float = 1e-3,
    converge_on: Sequence[str] | None = None,
    history: bool = False,
    chunk_size: int = 1024,
    directory: str | os.PathLike | None = None,
    metadata: Mapping[str, Any] | None = None,
    client=None,
    progress: bool | None = None,
    on_chunk: Callable[[int, int], None] | None = None,
    fast: bool | None = None,
    **solve_options,
) -> BatchResult:
    """Simulate a closed loop from each of ``N`` initial states, in chunks.

    Each chunk is ``jax.vmap`` over [``ambient.solve_closed_loop``][], so every trajectory is
    the one [``ambient.simulate``][] would compute; a diverging trajectory is flagged and
    leaves the others untouched.

    **Arguments:**

    - ``system``, ``controller``: as for [``ambient.simulate``][]; or either one a sequence
      of ``N`` of them, one per trajectory (drawn parameters such as inertias or gains),
      that differ only in the values of their array fields.
    - ``x0s``: initial states, shape ``(N, n)``, or a [``SampledStates``][ambient.SampledStates]
      that draws each chunk's rows when the chunk runs (memory bounded by ``chunk_size`` for any
      ``N``). Every row is checked against the state manifold
      ([``manifold_error``][ambient.AbstractSystem.manifold_error], reflections included), for
      ``0`` being a regular value of the constraint, and for a fixed ``dt`` the solver can keep
      stable (see [``ambient.simulate``][]).
    - ``ts``: save times, shape ``(T,)``, strictly increasing, ``T >= 2``. Convergence and
      divergence times are resolved on this grid, so a coarse grid (say 101 points) with a
      fine fixed step ``dt`` is the usual choice.
    - ``options``: a [``SolveOptions``][ambient.SolveOptions], as for [``ambient.simulate``][]
      and validated the same way ([``ambient.RK4``][] with a fixed ``dt`` is the fast choice);
      or, instead, its fields as keywords (``**solve_options``: ``solver=``, ``dt=``, ...).
    - ``threshold``: a trajectory has converged when its error, the maximum of the metrics
      named in ``converge_on`` (a name or a sequence of names; default: all of
      ``system.metrics``), is ``<= threshold`` at every save time from ``t_converged`` to
      the end. A trajectory that fails (``max_steps``, ``non_finite``, ``left_manifold``,
      ``diverged``) has that status instead.
    - ``history``: also keep every metric at every save time (shape ``(N, T)`` each).
    - ``chunk_size``: trajectories per chunk; bounds memory (about
      ``chunk_size * T * n`` floats per chunk). Without ``client``, one chunk per CPU core
      runs at a time, each in its own thread.
    - ``directory``: if given, write each finished chunk there as it completes, with a
      ``manifest.json`` that records each chunk's rows and SHA-256; rerunning the same sweep
      resumes, loading the finished chunks that pass their checks and recomputing (with an
      [``AmbientWarning``][ambient.AmbientWarning] naming them) those that do not. A second sweep
      on the same directory waits for the first (a lock file), then resumes from its chunks.
    - ``metadata``: JSON-serializable values recorded in the manifest and compared on
      resume. The fingerprint of ``system`` and ``controller`` sees their arrays, code and
      the module globals their functions name, but not everything (attributes of imported
      modules, other objects' state, files): give such parameters here. What it could not
      see is listed in the manifest and in an [``AmbientWarning``][ambient.AmbientWarning].
    - ``client``: a ``dask.distributed.Client`` or a scheduler address; each chunk becomes a
      task on that cluster.
    - ``progress``: ``True`` shows a progress bar over chunks, ``False`` never; ``None``
      (default) shows it only once the run has taken more than 3 seconds.
    - ``on_chunk``: called as ``on_chunk(index, n_chunks)`` after each newly computed chunk
      has been stored (not for chunks loaded on resume).
    - ``fast``: the fast path (``ambient/_simulation/scalarize.py``): the same per-trajectory closed
      loop with its small arrays held as scalars and the state as a tuple of rows, compiled
      with fast math (NaN and infinity honoured); 2-3x faster per trajectory, but without
      XLA's multi-output fusion its compilation takes about twice as long. ``None``
      (default): on for fixed steps (``dt`` given) in a process with multi-output fusion
      ([``ambient.enable_multi_output_fusion``][]; the ``ambient`` program has it), where it
      is about twice as fast again and compiles as quickly; off otherwise. A closed loop
      with a primitive it cannot scalarize runs the standard path, with one warning. Results
      agree with ``fast=False`` to rounding (about 1e-13 here).

    **Returns:** a [``BatchResult``][ambient.BatchResult].

    **Raises:** [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError],
    [``NotOnManifoldError``][ambient.NotOnManifoldError],
    [``NotRegularError``][ambient.NotRegularError],
    [``UnstableStepError``][ambient.UnstableStepError], [``ArgumentError``][ambient.ArgumentError],
    [``ArgumentTypeError``][ambient.ArgumentTypeError] on bad input (all before anything runs);
    [``SweepMismatchError``][ambient.SweepMismatchError] when ``directory`` holds a different
    sweep; [``SweepFileError``][ambient.SweepFileError] when its manifest cannot be read.
    """
    opts = SolveOptions.collect(options, solve_options)
    ts = opts.check_span(ts)
    systems, n_systems = _one_or_many(system, AbstractSystem, "system")
    controllers, n_controllers = _one_or_many(controller, AbstractController, "controller")
    batched = n_systems > 0
    first_system = _first(systems, batched)
    first_controller = _first(controllers, n_controllers > 0)
    states = _States(first_system, x0s)
    n = len(states)
    for name, count in (("system", n_systems), ("controller", n_controllers)):
        if count and count != n:
            raise ShapeError(
                f"{name} is a sequence of {count} but x0s has {n} rows; give one per trajectory."
            )
    chunk_size = positive_int("chunk_size", chunk_size)
    threshold = positive_number("threshold", threshold)
    history = check_bool("history", history)
    progress = check_optional_bool("progress", progress)
    fast = check_optional_bool("fast", fast)
    check_client(client)
    if on_chunk is not None and not callable(on_chunk):
        raise ArgumentTypeError(f"on_chunk must be callable or None, got {describe(on_chunk)}.")
    names = list(first_system.metrics(states.first, first_controller.reference(ts[0])[0]))
    converge_on = _metric_names(converge_on, names)
    size = int(min(chunk_size, n))
    n_chunks = -(-n // size)
    _check_size(n, size, n_chunks, first_system, len(names), ts.shape[0], bool(history))

    def bounds(i: int) -> tuple[int, int]:
        return i * size, min((i + 1) * size, n)

    def check_rows(lo: int, block: np.ndarray) -> None:
        sub = _rows(systems, lo, lo + block.shape[0]) if batched else systems
        check_initial_states(
            sub,
            batched,
            block,
            opts,
            name=lambda i: f"x0s[{lo + i}]",
            row=lambda i: _row(systems, lo + i) if batched else systems,
        )

    if states.array is not None:  # every row now, before anything runs
        check_rows(0, states.array)
    else:  # the first chunk now, the others as they are drawn
        check_rows(0, states.rows(*bounds(0), size))
    spec = BatchSpec(
        system=systems,
        controller=controllers,
        ts=ts,
        integrator=on_grid(opts.integrator(), ts),
        threshold=jnp.asarray(threshold, dtype=jnp.float64),
        drift_bound=opts.drift_bound,
        converge_on=converge_on,
        history=bool(history),
        system_batched=batched,
        controller_batched=n_controllers > 0,
        fast=_use_fast(fast, opts),
    )

    chunks: dict[int, dict[str, np.ndarray]] = {}
    store = None
    if directory is not None:
        notes: list[str] = []
        prints = {
            "x0s": states.fingerprint(notes),
            "system": fingerprint(systems, notes, "system"),
            "controller": fingerprint(controllers, notes, "controller"),
        }
        params = {
            "n_trajectories": n,
            "chunk_size": size,
            "ts": np.asarray(ts).tolist(),
            **opts.to_json(),
            "threshold": float(threshold),
            "converge_on": list(converge_on),
            "history": bool(history),
            "system": type(first_system).__name__,
            "controller": type(first_controller).__name__,
            "primary": _primary(first_system),
            "fingerprint": prints,
            "metadata": _metadata(metadata),
        }
        params = json.loads(json.dumps(params))  # as JSON stores it: tuples become lists
        if notes:
            warnings.warn(
                "The resume fingerprint of this sweep cannot see into "
                + "; ".join(notes[:5])
                + (f"; and {len(notes) - 5} more" if len(notes) > 5 else "")
                + ". A change there between runs will not be noticed: give those values "
                "as metadata= (they are listed in the manifest's not_fingerprinted).",
                AmbientWarning,
                stacklevel=2,
            )
        store = Store(Path(directory), params, notes=notes)
    try:
        if store is not None:
            chunks.update(store.load_finished(n_chunks, bounds, states.rows))
        todo = [i for i in range(n_chunks) if i not in chunks]
        _run_chunks(spec, todo, n_chunks, size, bounds, states, check_rows, store, chunks,
                    client, progress, on_chunk)  # fmt: skip
    finally:
        if store is not None:
            store.close()
    return BatchResult.from_chunks(
        [chunks[i] for i in range(n_chunks)],
        ts,
        threshold,
        converge_on,
        _primary(first_system),
    )


def _run_chunks(
    spec,
    todo,
    n_chunks,
    size,
    bounds,
    states,
    check_rows,
    store,
    chunks,
    client,
    progress,
    on_chunk,
):
    def padded(i):
        lo, hi = bounds(i)
        if states.array is None:
            block = states.rows(lo, hi, size)
            check_rows(lo, block[: hi - lo])
            return block
        block = states.array[lo:hi]
        if hi - lo < size:  # repeat the last state so every chunk has one shape
            block = np.concatenate([block, np.repeat(block[-1:], size - (hi - lo), axis=0)])
        return block

    def finish(i, out):
        k = bounds(i)[1] - bounds(i)[0]
        out = {key: v[:k] for key, v in out.items()}
        if store is not None:
            store.write_chunk(i, out, bounds(i))
        chunks[i] = out
        bar.update(1)
        if on_chunk is not None:
            on_chunk(i, n_chunks)

    bar = tqdm(
        total=n_chunks,
        initial=n_chunks - len(todo),
        unit="chunk",
        desc="sweep",
        disable=progress is False,
        delay=0.0 if progress else 3.0,
    )
    specs = [spec.rows(*bounds(i), size) for i in todo]
    try:
        if client is None:
            run_local(specs, todo, padded, finish)
        else:
            run_dask(client, specs, todo, padded, finish)
    finally:
        bar.close()


def _use_fast(fast: bool | None, opts: SolveOptions) -> bool:
    # By default only where it pays at once: with multi-output fusion the fast path compiles
    # about as quickly as the standard one; without it, compilation takes about twice as long.
    if fast is None:
        return opts.dt is not None and multi_output_fusion_enabled()
    return bool(fast)


def load_batch(directory: str | os.PathLike) -> BatchResult:
    """The [``BatchResult``][ambient.BatchResult] of a finished sweep written to ``directory``.

    Every chunk is checked against the row range and SHA-256 that the manifest records.

    **Raises:** [``SweepNotFoundError``][ambient.SweepNotFoundError] (also a
    ``FileNotFoundError``) when the manifest or a chunk is missing;
    [``SweepFileError``][ambient.SweepFileError] naming the file when the manifest cannot be read
    or a chunk fails its checks.
    """
    directory = Path(directory)
    path = directory / MANIFEST
    if not path.exists():
        raise SweepNotFoundError(f"No sweep manifest {path}.")
    params = read_manifest(path)["params"]
    try:
        n_chunks = -(-int(params["n_trajectories"]) // int(params["chunk_size"]))
        ts, threshold, converge_on = params["ts"], params["threshold"], params["converge_on"]
    except (KeyError, TypeError, ValueError, ZeroDivisionError) as e:
        raise SweepFileError(
            f"{path} lacks a valid sweep parameter ({type(e).__name__}: {e}). Delete the "
            "directory to start over."
        ) from None
    chunks = load_chunks(directory, n_chunks)
    missing = [i for i in range(n_chunks) if i not in chunks]
    if missing:
        raise SweepNotFoundError(
            f"The sweep in {directory} is unfinished: {len(missing)} of {n_chunks} chunks "
            f"missing (first: {Store.chunk_name(missing[0])}). Rerun it to resume."
        )
    primary = params.get("primary")
    return BatchResult.from_chunks(
        [chunks[i] for i in range(n_chunks)],
        ts,
        threshold,
        converge_on,
        None if primary is None else tuple(primary),
    )


def _primary(system: AbstractSystem) -> tuple[str, str] | None:
    c = system.layout.primary()
    return None if c is None else (c.name, c.unit)


def _one_or_many(obj, kind: type, name: str) -> tuple[Any, int]:
    """``(obj, 0)`` for one module; ``(stacked, N)`` for a sequence of ``N``."""
    if isinstance(obj, kind):
        return obj, 0
    if isinstance(obj, Sequence) and obj and all(isinstance(o, kind) for o in obj):
        return stack_modules(obj, name), len(obj)
    raise ArgumentTypeError(
        f"{name} must be an {kind.__name__} or a non-empty sequence of them, got {describe(obj)}."
    )


def _first(obj, batched: bool):
    return _row(obj, 0) if batched else obj


class _States:
    """The initial states of a sweep: an ``(N, n)`` array, or a
    [``SampledStates``][ambient.SampledStates]."""

    def __init__(self, system: AbstractSystem, x0s):
        n = system.state_dim
        self.sampled = x0s if isinstance(x0s, SampledStates) else None
        if self.sampled is not None:
            shape = self.sampled.state_shape()
            if shape != (n,):
                raise ShapeError(
                    f"x0s.sample(key) must return one state of shape ({n},), got shape "
                    f"{shape_str(shape)}. {system.layout.describe()}"
                )
            self.array = None
            self.first = self.sampled.rows(0, 1)[0]
            self.n = len(self.sampled)
            return
        x0s = np.asarray(as_real_array("x0s", x0s, hint=system.layout.describe()))
        x0s = x0s.astype(np.float64)
        if x0s.ndim != 2 or x0s.shape[1] != n or x0s.shape[0] < 1:
            raise ShapeError(
                f"x0s must have shape (N, {n}) with N >= 1, got shape {shape_str(x0s.shape)}. "
                f"{system.layout.describe()}"
            )
        check_finite("x0s", x0s)
        self.array, self.first, self.n = x0s, x0s[0], x0s.shape[0]

    def __len__(self) -> int:
        return self.n

    def rows(self, lo: int, hi: int, pad_to: int | None = None) -> np.ndarray:
        if self.sampled is None:
            return self.array[lo:hi]  # type: ignore[index]
        return self.sampled.rows(lo, hi, pad_to)

    def fingerprint(self, notes: list[str]) -> Any:
        return digest(self.array) if self.sampled is None else self.sampled.fingerprint(notes)


def _metric_names(converge_on, names: list[str]) -> tuple[str, ...]:
    if converge_on is None:
        return tuple(names)
    if isinstance(converge_on, str):  # one name, not its characters
        converge_on = (converge_on,)
    if not isinstance(converge_on, Sequence) or not all(isinstance(c, str) for c in converge_on):
        raise ArgumentTypeError(
            f"converge_on must be a metric name or a sequence of them (among {names}), got "
            f"{describe(converge_on)}."
        )
    unknown = [c for c in converge_on if c not in names]
    if unknown or not converge_on:
        raise ArgumentError(
            f"converge_on must name metrics among {names}, got {list(converge_on)}."
        )
    return tuple(converge_on)


def _check_size(n, size, n_chunks, system, n_metrics, n_times, history) -> None:
    """Refuse, before anything runs, a sweep whose result cannot fit in memory."""
    if n_chunks > MAX_CHUNKS:
        raise ArgumentError(
            f"{n} trajectories in chunks of {size} make {n_chunks} chunks; a sweep holds at "
            f"most {MAX_CHUNKS}. Raise chunk_size, or split the sweep."
        )
    # x0, x_final, 6 scalars, the layout's distances and the metrics at both ends (+ history).
    floats = 2 * system.state_dim + 6 + len(system.layout.names) + 2 * n_metrics
    per_row = 8 * (floats + (n_times * n_metrics if history else 0))
    need = n * per_row
    have = _physical_memory()
    if have and need > have:
        raise ArgumentError(
            f"The summaries of {n} trajectories need about {need / 1e9:.3g} GB ({per_row} "
            f"bytes each{', with history' if history else ''}), more than this machine's "
            f"{have / 1e9:.3g} GB of memory. Run fewer trajectories per sweep (several sweeps "
            "with different seeds), or without history."
        )


def _physical_memory() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not on POSIX
        return 0


def _metadata(metadata) -> dict:
    if metadata is None:
        return {}
    if not isinstance(metadata, Mapping):
        raise ArgumentTypeError(
            f"metadata must be a mapping of JSON-serializable values, got {describe(metadata)}."
        )
    try:
        return json.loads(json.dumps(dict(metadata), allow_nan=False))
    except (TypeError, ValueError) as e:
        raise ArgumentTypeError(f"metadata must be JSON-serializable: {e}") from None


def _row(obj, i: int):
    dyn, static = eqx.partition(obj, eqx.is_array)
    return eqx.combine(jax.tree_util.tree_map(lambda a: a[i], dyn), static)


def _rows(obj, lo: int, hi: int):
    dyn, static = eqx.partition(obj, eqx.is_array)
    return eqx.combine(jax.tree_util.tree_map(lambda a: a[lo:hi], dyn), static)
