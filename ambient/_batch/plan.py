"""The plan of a sweep: its rows (initial states, one module or a stack of one per row), its
chunks, the spec every chunk runs, and the manifest parameters that identify it on disk.

Everything here is checked before anything runs; ``Plan`` is what the store, the executors
and the result read."""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._errors import ArgumentError, ArgumentTypeError, ShapeError
from .._simulation.fixed_step import default_fast
from .._simulation.options import SolveOptions
from .._simulation.sampled import check_sampling
from .._simulation.scalarize import multi_output_fusion_enabled
from .._simulation.stability import check_initial_states
from .._validate import (
    as_real_array,
    check_bool,
    check_finite,
    check_optional_bool,
    describe,
    positive_number,
    shape_str,
)
from .chunk import BatchSpec, stack_modules
from .chunks import Chunks, pad_rows
from .executors import check_client
from .fingerprint import digest, fingerprint
from .result import BatchResult
from .states import SampledStates

#: A sweep holds at most this many chunks (raise ``chunk_size`` beyond).
MAX_CHUNKS = 1_000_000


@dataclasses.dataclass(frozen=True)
class Plan:
    """A checked sweep: ``N`` rows in ``n_chunks`` chunks of ``size`` (the last one padded by
    repeating its last row, so one compilation serves all) and the ``spec`` they run."""

    systems: Any  # one system, or a stack with one row per trajectory (system_batched)
    controllers: Any
    states: _States
    options: SolveOptions
    size: int
    spec: BatchSpec  # the save times, threshold, metrics and history: kept there, once

    @property
    def ts(self) -> jax.Array:
        return self.spec.ts

    @property
    def threshold(self) -> float:
        return float(self.spec.threshold)

    @property
    def converge_on(self) -> tuple[str, ...]:
        return self.spec.converge_on

    @property
    def history(self) -> bool:
        return self.spec.history

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def chunking(self) -> Chunks:
        """How the ``n`` rows split into chunks of ``size`` (the one chunker, ``chunks.py``)."""
        return Chunks(self.n, self.size)

    @property
    def n_chunks(self) -> int:
        return self.chunking.count

    @property
    def first_system(self) -> AbstractSystem:
        return _first(self.systems, self.spec.system_batched)

    def bounds(self, i: int) -> tuple[int, int]:
        """Rows ``lo:hi`` of chunk ``i``."""
        return self.chunking.bounds(i)

    def check_rows(self, lo: int, block: np.ndarray) -> None:
        """The checks of [``simulate``][ambient.simulate] on rows ``lo:lo + len(block)``."""
        systems, batched = self.systems, self.spec.system_batched
        check_initial_states(
            _rows(systems, lo, lo + block.shape[0]) if batched else systems,
            batched,
            block,
            self.options,
            name=lambda i: f"x0s[{lo + i}]",
            row=lambda i: _row(systems, lo + i) if batched else systems,
        )

    def block(self, i: int) -> np.ndarray:
        """The initial states of chunk ``i``, padded to ``size`` rows (drawn rows are checked
        as they are drawn)."""
        lo, hi = self.bounds(i)
        if self.states.array is None:
            block = self.states.rows(lo, hi, self.size)
            self.check_rows(lo, block[: hi - lo])
            return block
        # The last state repeated, so every chunk has one shape.
        return pad_rows(self.states.array[lo:hi], self.size)

    def chunk_spec(self, i: int) -> BatchSpec:
        return self.spec.rows(*self.bounds(i), self.size)

    def manifest(self, metadata) -> tuple[dict, list[str]]:
        """The parameters a sweep directory records and compares on resume, and the parts
        of the modules the fingerprint could not see into."""
        notes: list[str] = []
        prints = {
            "x0s": self.states.fingerprint(notes),
            "system": fingerprint(self.systems, notes, "system"),
            "controller": fingerprint(self.controllers, notes, "controller"),
        }
        first_controller = _first(self.controllers, self.spec.controller_batched)
        params = {
            "n_trajectories": self.n,
            "chunk_size": self.size,
            "ts": np.asarray(self.ts).tolist(),
            **self.options.to_json(),
            "threshold": float(self.threshold),
            "converge_on": list(self.converge_on),
            "history": self.history,
            "system": type(self.first_system).__name__,
            "controller": type(first_controller).__name__,
            "primary": _primary(self.first_system),
            "fingerprint": prints,
            "metadata": _metadata(metadata),
        }
        return json.loads(json.dumps(params)), notes  # as JSON stores it: tuples become lists

    def result(self, chunks: Mapping[int, dict[str, np.ndarray]]) -> BatchResult:
        return BatchResult.from_chunks(
            [chunks[i] for i in range(self.n_chunks)],
            self.ts,
            self.threshold,
            self.converge_on,
            _primary(self.first_system),
        )


def plan_sweep(
    system,
    controller,
    x0s,
    ts: jax.Array,
    options: SolveOptions,
    *,
    threshold,
    converge_on,
    history,
    chunk_size,
    fast,
) -> Plan:
    """Check a sweep's arguments (``ts`` and ``options`` already checked) and the initial
    states (all of an array now; of drawn states the first chunk now, the others as they are
    drawn), and lay out its chunks."""
    systems, n_systems = _one_or_many(system, AbstractSystem, "system")
    controllers, n_controllers = _one_or_many(controller, AbstractController, "controller")
    first_system = _first(systems, n_systems > 0)
    first_controller = _first(controllers, n_controllers > 0)
    # Here, with the concrete options.dt: inside a chunk's compilation dt0 is traced.
    check_sampling(first_controller, options.stepsize_controller, options.dt)
    states = _States(first_system, x0s)
    n = len(states)
    for name, count in (("system", n_systems), ("controller", n_controllers)):
        if count and count != n:
            raise ShapeError(
                f"{name} is a sequence of {count} but x0s has {n} rows; give one per trajectory."
            )
    chunks = Chunks.at_most(n, chunk_size, name="chunk_size")
    threshold = positive_number("threshold", threshold)
    history = check_bool("history", history)
    names = list(first_system.metrics(states.first, first_controller.reference(ts[0])[0]))
    converge_on = _metric_names(converge_on, names)
    _check_size(n, chunks.size, chunks.count, first_system, len(names), ts.shape[0], history)
    spec = BatchSpec(
        system=systems,
        controller=controllers,
        ts=ts,
        integrator=options.integrator(ts),
        threshold=jnp.asarray(threshold, dtype=jnp.float64),
        bounds=options.bounds,
        converge_on=converge_on,
        history=history,
        system_batched=n_systems > 0,
        controller_batched=n_controllers > 0,
        fast=_use_fast(fast, options, n, ts),
    )
    plan = Plan(systems, controllers, states, options, chunks.size, spec)
    first = states.array if states.array is not None else states.rows(*plan.bounds(0), chunks.size)
    plan.check_rows(0, first)
    return plan


def check_callbacks(on_chunk: Callable | None, progress, client) -> None:
    """``on_chunk`` callable or ``None``, ``progress`` ``True``, ``False`` or ``None``, and
    ``client`` ``None``, an address or a Dask client (``check_client``)."""
    check_optional_bool("progress", progress)
    check_client(client)
    if on_chunk is not None and not callable(on_chunk):
        raise ArgumentTypeError(f"on_chunk must be callable or None, got {describe(on_chunk)}.")


def _use_fast(fast: bool | None, opts: SolveOptions, n: int, ts) -> bool:
    # By default where it pays, compilation counted (fixed_step.default_fast).
    if fast is None:
        return default_fast(opts.dt, n, ts, multi_output_fusion_enabled())
    return bool(check_optional_bool("fast", fast))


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


def _row(obj, i: int):
    dyn, static = eqx.partition(obj, eqx.is_array)
    return eqx.combine(jax.tree_util.tree_map(lambda a: a[i], dyn), static)


def _rows(obj, lo: int, hi: int):
    dyn, static = eqx.partition(obj, eqx.is_array)
    return eqx.combine(jax.tree_util.tree_map(lambda a: a[lo:hi], dyn), static)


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
