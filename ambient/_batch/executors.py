"""Where chunks run: in threads of this process, or as tasks on a Dask cluster.

An executor takes the chunks to compute and calls ``finish(i, summary)`` for each, in the
calling thread, as they complete.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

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

    bar = tqdm(
        total=n_chunks,
        initial=n_chunks - len(todo),
        unit="chunk",
        desc="sweep",
        disable=progress is False,
        delay=0.0 if progress else 3.0,
    )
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
