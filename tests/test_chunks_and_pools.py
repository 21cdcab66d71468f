"""One chunker and one pool (issue 27, item 3): the chunk bounds and padding every caller relied
on, checked against arithmetic written out here; the executors' jobs and processes; and no pool
made anywhere but ``ambient/_batch/executors.py``."""

from __future__ import annotations

import ast
import os
import pathlib
import threading

import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient._batch import executors
from ambient._batch.chunks import Chunks, pad_rows
from ambient._batch.states import SampledStates

ROOT = pathlib.Path(ambient.__file__).parent


def _walk(n: int, size: int) -> list[tuple[int, int]]:
    # The bounds by walking the rows: a chunk of `size` from each start, the last cut at n.
    out, lo = [], 0
    while lo < n:
        out.append((lo, min(lo + size, n)))
        lo += size
    return out


@pytest.mark.parametrize("n", [1, 2, 3, 7, 10, 64, 97])
@pytest.mark.parametrize("size", [1, 2, 3, 4, 10, 64, 1000])
def test_bounds_count_and_padding_of_a_sweep_and_the_cost(n, size):
    c = Chunks.at_most(n, size)
    s = min(size, n)  # a chunk never holds more rows than there are
    assert c.size == s and list(c) == _walk(n, s) == [c.bounds(i) for i in range(c.count)]
    assert c.count == len(_walk(n, s)) and c.padded == c.count * s >= n
    assert c.padded - n < s  # only the last chunk is short, by less than a chunk
    rows = np.arange(n * 2, dtype=float).reshape(n, 2)
    padded = c.pad(rows)
    want = np.vstack([rows] + [rows[-1:]] * (c.count * s - n))
    np.testing.assert_array_equal(padded, want)
    assert padded is not rows and not np.shares_memory(padded, rows)
    w = c.weights()
    assert w.shape == (c.padded,) and np.all(w[:n] == 1.0 / n) and np.all(w[n:] == 0.0)


def test_the_cost_keeps_its_chunks_padding_and_weights():
    x0s = np.arange(5 * 3, dtype=float).reshape(5, 3)
    ts = np.linspace(0.0, 0.1, 3)
    cost = ambient.MonteCarloCost(x0s, ts, dt=0.05, chunk_size=2)
    want = np.array([x0s[0:2], x0s[2:4], np.stack([x0s[4], x0s[4]])])
    np.testing.assert_array_equal(np.asarray(cost.x0s), want)
    np.testing.assert_array_equal(np.asarray(cost.weights), [[0.2, 0.2], [0.2, 0.2], [0.2, 0.0]])
    whole = ambient.MonteCarloCost(x0s, ts, dt=0.05)  # default: one chunk of all
    assert whole.x0s.shape == (1, 5, 3) and whole.n_trajectories == 5


@pytest.mark.parametrize("n", [1, 2, 4, 6, 7, 12, 100, 101])
@pytest.mark.parametrize("chunk", [1, 2, 3, 4, 5, 50, 100, 1000])
def test_the_estimation_studys_chunks_are_the_largest_divisor(n, chunk):
    # run_batch's own rule, kept: the largest d <= min(chunk, n) with n % d == 0.
    divisors = [d for d in range(1, n + 1) if n % d == 0]
    want = max(d for d in divisors if d <= min(chunk, n))
    c = Chunks.dividing(n, chunk)
    assert c.size == want and c.padded == n  # every chunk full, none padded
    assert list(c) == [(i, i + want) for i in range(0, n, want)]


def test_pad_rows_repeats_the_last_row_in_numpy_and_jax():
    block = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert pad_rows(block, 2) is block and pad_rows(block, 1) is block
    np.testing.assert_array_equal(pad_rows(block, 4), [[1, 2], [3, 4], [3, 4], [3, 4]])
    out = pad_rows(jnp.asarray(block), 3, jnp)
    assert isinstance(out, type(jnp.zeros(1)))
    np.testing.assert_array_equal(np.asarray(out), [[1, 2], [3, 4], [3, 4]])


def test_sampled_states_pad_as_the_array_states_do():
    def sample(key):
        return jnp.full(2, 1.0) * key[-1]

    s = SampledStates(sample, 0, 5)
    rows = s.rows(3, 5, 4)
    np.testing.assert_array_equal(rows, np.vstack([s.rows(3, 5), s.rows(4, 5), s.rows(4, 5)]))
    np.testing.assert_array_equal(s.rows(0, 3, 2), s.rows(0, 3))


@pytest.mark.parametrize(
    ("size", "error"),
    [(0, ambient.ArgumentError), (-3, ambient.ArgumentError), (1.5, ambient.ArgumentError),
     (True, ambient.ArgumentTypeError), ("4", ambient.ArgumentTypeError)],
)  # fmt: skip
def test_a_bad_chunk_size_is_a_named_error(size, error):
    with pytest.raises(error, match="chunk_size must be a positive integer"):
        Chunks.at_most(10, size)
    with pytest.raises(error, match="chunk must be a positive integer"):
        Chunks.dividing(10, size)
    with pytest.raises(error, match="chunk_size must be a positive integer"):
        ambient.MonteCarloCost(np.zeros((3, 2)), np.linspace(0, 0.1, 3), dt=0.05, chunk_size=size)


def test_jobs_run_side_by_side_in_order_and_share_the_cores():
    # All three running at once, or this fails; each asks for its share while all three run.
    started, asked = threading.Barrier(3, timeout=30), threading.Barrier(3, timeout=30)

    def job(k):
        def run(step):
            started.wait()
            share = executors._cores()
            asked.wait()
            step()
            return k, share

        return run

    out = executors.run_jobs([job(k) for k in range(3)], total=3, progress=False)
    assert [k for k, _ in out] == [0, 1, 2]
    cores = os.cpu_count() or 1
    assert all(share == max(1, cores // 3) for _, share in out)
    assert executors._cores() == cores  # outside a job: every core


def test_a_failed_job_raises_after_the_others_stop():
    done = []

    def bad(step):
        raise ambient.ArgumentError("no")

    def good(step):
        done.append(1)
        return 1

    with pytest.raises(ambient.ArgumentError, match="no"):
        executors.run_jobs([good, bad, good], total=3, progress=False)
    assert done == [1, 1]


def test_map_processes_in_this_process_keeps_order_and_draws_one_item_at_a_time():
    drawn = []

    def items():
        for i in range(4):
            drawn.append(i)
            yield -i

    def fn(item):
        return item, len(drawn)  # the items drawn so far when this one runs

    out = executors.map_processes(fn, items(), count=4, workers=1)
    assert out == [(0, 1), (-1, 2), (-2, 3), (-3, 4)]
    assert executors.map_processes(fn, iter([5]), count=1, workers=8) == [(5, 4)]


POOLS = {"ThreadPoolExecutor", "ProcessPoolExecutor", "Pool", "Thread", "Process", "get_context"}


def test_pools_are_made_in_the_executors_room_only():
    # "One of each": a study that needs threads or processes asks _batch/executors.py.
    home = ROOT / "_batch" / "executors.py"
    offenders = []
    for path in sorted(ROOT.rglob("*.py")):
        if path == home:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import | ast.ImportFrom):
                mod = node.module if isinstance(node, ast.ImportFrom) else None
                names = [mod or "", *(a.name for a in node.names)]
                if any(n.split(".")[0] in ("multiprocessing", "concurrent") for n in names):
                    offenders.append(f"{path.relative_to(ROOT)}: imports {names}")
            if isinstance(node, ast.Attribute) and node.attr in POOLS:
                base = ast.unparse(node.value)
                if base in ("threading", "multiprocessing", "futures"):
                    offenders.append(f"{path.relative_to(ROOT)}: {ast.unparse(node)}")
    assert offenders == []
