"""``simulate_batch``: a sweep as plan -> store -> executor -> result.

The plan (``plan.py``) checks the arguments and splits ``N`` initial states into chunks of
``chunk_size`` (the last one padded, so one compilation serves all); when a ``directory`` is
given a ``Store`` (``store.py``, over ``files.py``, ``fingerprint.py`` and ``lock.py``) loads
the chunks a previous run finished; an executor (``executors.py``: threads here, or Dask) solves the others
with ``solve_chunk`` and the store writes each as it finishes; the result concatenates them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._errors import SweepFileError, SweepNotFoundError
from .._simulation.options import SolveOptions
from .chunks import Chunks
from .executors import run_plan
from .files import MANIFEST, read_manifest
from .plan import check_callbacks, plan_sweep
from .result import BatchResult
from .store import Store, load_chunks, open_store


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
      with fast math (NaN and infinity honoured); 2-3x faster per trajectory. ``None``
      (default): on for fixed steps (``dt`` given) from ``N`` times the steps of one run
      of 10,000,000 on (e.g. N = 10,000 runs of 1000 steps), where its quicker steps repay
      its longer compilation, and for every fixed-step sweep in a process with multi-output fusion
      ([``ambient.enable_multi_output_fusion``][]; the ``ambient`` program has it); off
      otherwise. ``True``/``False`` force a path. A closed loop with a primitive it cannot
      scalarize runs the standard path, with one warning. Results agree with
      ``fast=False`` to rounding (about 1e-12 here).

    **Returns:** a [``BatchResult``][ambient.BatchResult].

    **Raises:** [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError],
    [``NotOnManifoldError``][ambient.NotOnManifoldError],
    [``NotRegularError``][ambient.NotRegularError],
    [``UnstableStepError``][ambient.UnstableStepError], [``ArgumentError``][ambient.ArgumentError],
    [``ArgumentTypeError``][ambient.ArgumentTypeError] on bad input (all before anything runs);
    [``SweepMismatchError``][ambient.SweepMismatchError] when ``directory`` holds a different
    sweep; [``SweepFileError``][ambient.SweepFileError] when its manifest cannot be read;
    [``OutputPathError``][ambient.OutputPathError] when ``directory`` cannot be created or
    written at the start; [``SweepWriteError``][ambient.SweepWriteError]
    ([``SweepVanishedError``][ambient.SweepVanishedError] when it was deleted) at the end of a
    sweep whose directory stopped taking files while it ran: the sweep finishes in memory,
    and the error's ``result`` holds its [``BatchResult``][ambient.BatchResult].
    """
    check_callbacks(on_chunk, progress, client)
    opts = SolveOptions.collect(options, solve_options)
    ts = opts.check_span(ts)
    plan = plan_sweep(system, controller, x0s, ts, opts, threshold=threshold,
                      converge_on=converge_on, history=history, chunk_size=chunk_size, fast=fast)  # fmt: skip
    store = None
    if directory is not None:
        store = open_store(directory, *plan.manifest(metadata), stacklevel=2)
    chunks: dict[int, dict[str, np.ndarray]] = {}
    try:
        if store is not None:
            chunks.update(store.load_finished(plan.n_chunks, plan.bounds, plan.states.rows))
        run_plan(plan, chunks, store, client=client, progress=progress, on_chunk=on_chunk)
    finally:
        if store is not None:
            store.close()
    result = plan.result(chunks)
    if store is not None and store.failure is not None:
        raise store.error(result)
    return result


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
        n_chunks = Chunks(int(params["n_trajectories"]), int(params["chunk_size"])).count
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
