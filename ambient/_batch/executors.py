"""Where work runs: the one place that makes thread and process pools.

A sweep's chunks run in threads of this process or as tasks on a Dask cluster (``run_plan``:
the executor calls ``finish(i, summary)`` for each, in the calling thread, as they complete).
Independent jobs that each run sweeps (a study's controllers) run side by side with
``run_jobs``, and Python loops that hold the GIL in worker processes with ``map_processes``.

One rule for threads: a chunk pool has one thread per core it may use, and inside
``run_jobs`` the cores are shared among the jobs still running, so nested pools never hold
more chunks in flight than there are cores.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import threading
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from tqdm.auto import tqdm

from .._errors import ArgumentTypeError
from .._validate import require
from .chunk import solve_chunk

if TYPE_CHECKING:
    from .plan import Plan
    from .store import Store


def run_plan(
    plan: Plan,
    chunks: dict[int, dict[str, np.ndarray]],
    store: Store | None,
    *,
    client=None,
    progress: bool | None = None,
    on_chunk: Callable[[int, int], None] | None = None,
) -> None:
    """Compute every chunk of ``plan`` not yet in ``chunks`` (locally, or on the Dask
    ``client``), adding each to ``chunks`` and writing it through ``store`` as it finishes,
    then calling ``on_chunk(i, n_chunks)``; a progress bar over chunks unless ``progress`` is
    ``False`` (``None``: only after 3 seconds)."""
    n_chunks = plan.n_chunks
    todo = [i for i in range(n_chunks) if i not in chunks]

    def finish(i, out):
        lo, hi = plan.bounds(i)
        out = {key: v[: hi - lo] for key, v in out.items()}
        if store is not None:
            store.write_chunk(i, out, (lo, hi))
        chunks[i] = out
        bar.update(1)
        if on_chunk is not None:
            on_chunk(i, n_chunks)

    bar = progress_bar(n_chunks, unit="chunk", desc="sweep", progress=progress,
                       initial=n_chunks - len(todo))  # fmt: skip
    specs = [plan.chunk_spec(i) for i in todo]
    try:
        if client is None:
            run_local(specs, todo, plan.block, finish)
        else:
            run_dask(client, specs, todo, plan.block, finish)
    finally:
        bar.close()


def run_local(specs, todo, padded, finish):
    # JAX releases the GIL while a chunk runs, so one thread per core runs chunks on all
    # cores (2.3x on 2 cores, benchmarks/README.md). Chunks are finished (stored, counted)
    # in order, in this thread, with at most one per core in flight (per core of this
    # thread's share inside run_jobs).
    workers = max(1, min(_cores(), len(todo)))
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


T = TypeVar("T")


def progress_bar(total: int, *, unit: str, desc: str, progress: bool | None, initial: int = 0):
    """A ``tqdm`` bar over ``total`` items: shown when ``progress`` is ``True``, never when it
    is ``False``, and after 3 seconds when it is ``None``."""
    return tqdm(total=total, initial=initial, unit=unit, desc=desc,
                disable=progress is False, delay=0.0 if progress else 3.0)  # fmt: skip


@dataclasses.dataclass
class _Group:
    """Jobs of one ``run_jobs`` call: the cores they share and how many still run."""

    cores: int
    running: int
    lock: threading.Lock = dataclasses.field(default_factory=threading.Lock)

    def share(self) -> int:
        with self.lock:
            return max(1, self.cores // max(self.running, 1))

    def finished(self) -> None:
        with self.lock:
            self.running -= 1


_thread = threading.local()  # .group: the _Group of the job this thread runs, if any


def _cores() -> int:
    """The cores a chunk pool started in this thread may use: every core, or inside
    ``run_jobs`` this job's share of its group's cores."""
    group = getattr(_thread, "group", None)
    return (os.cpu_count() or 1) if group is None else group.share()


def run_jobs(
    jobs: Sequence[Callable[[Callable[[], None]], T]],
    *,
    total: int,
    unit: str = "job",
    desc: str = "jobs",
    progress: bool | None = None,
) -> list[T]:
    """Run independent ``jobs`` side by side, one thread each, and return their results in
    order (or, once all have stopped, the exception of the first job in order that raised).

    Each job is called as ``job(step)``: ``step()`` advances a progress bar over ``total``
    steps (``progress`` as ``progress_bar``'s). JAX releases the GIL while it compiles and
    runs, so jobs that each compile their own programs compile them side by side
    (``benchmarks/README.md``, issue 17); each job computes what it would alone. A sweep
    inside a job runs its chunks on the job's share of the cores (``run_local``).
    """
    group = _Group(cores=_cores(), running=len(jobs))
    bar = progress_bar(total, unit=unit, desc=desc, progress=progress)
    lock = threading.Lock()

    def step() -> None:
        with lock:
            bar.update(1)

    def run(job):
        _thread.group = group
        try:
            return job(step)
        finally:
            _thread.group = None
            group.finished()

    try:
        with ThreadPoolExecutor(max_workers=max(1, len(jobs))) as pool:
            return list(pool.map(run, jobs))
    finally:
        bar.close()


def map_processes(fn: Callable[[Any], T], items: Iterable, *, count: int, workers: int) -> list[T]:
    """``[fn(item) for item in items]`` (``count`` items), in ``workers`` worker processes when
    ``workers > 1`` and ``count > 1``, else in this process (one item at a time, as ``items``
    yields them). For work that holds the GIL (Python loops); ``fn`` and the items must be
    picklable, ``fn`` a module-level function. The workers start by ``spawn`` (this process
    runs JAX's threads, which ``fork`` would copy mid-flight), so a calling script needs the
    usual ``if __name__ == "__main__":`` guard."""
    if workers == 1 or count == 1:
        return [fn(item) for item in items]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(min(workers, count), mp_context=ctx) as pool:
        return list(pool.map(fn, items))


def check_client(client) -> None:
    """``client`` must be ``None``, a scheduler address (``str``) or a
    ``dask.distributed.Client``; an [``ArgumentTypeError``][ambient.ArgumentTypeError] otherwise
    (checked before anything runs, so a wrong object never fails halfway)."""
    if client is None or isinstance(client, str):
        return
    try:
        from dask.distributed import Client
    except ImportError:  # pragma: no cover - depends on the environment
        ok = False
    else:
        ok = isinstance(client, Client)
    if not ok:
        raise ArgumentTypeError(
            f"client must be None, a scheduler address such as 'tcp://host:8786', or a "
            f"dask.distributed.Client, got {type(client).__name__}."
        )


def run_dask(client, specs, todo, padded, finish):
    distributed = require("dask.distributed", "dask", by="client=...")
    Client, as_completed = distributed.Client, distributed.as_completed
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
