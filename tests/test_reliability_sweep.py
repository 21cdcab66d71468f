"""No sweep file is trusted blindly (issue 8): chunk checksums and row ranges, bad manifests
and chunks, the resume fingerprint, per-chunk sampling, the lock, and the CLI's checks.

Each test fails on the code before its fix: there a tampered chunk was used, a bad file gave
a raw traceback, a changed global reused old results, or two sweeps collided.
"""

import functools
import hashlib
import json
import os
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient.cli import main
from ambient.rigid_body import PDStabilizer, RigidBody, sample_initial_state

# The shapes of test_sweep.py (save grid, chunk size, step), so the suite compiles once.
TS = np.linspace(0.0, 3.0, 31)
N, CHUNK = 16, 6  # chunks of rows 0:6, 6:12, 12:16
SYSTEM = RigidBody(k_e=1.0)
PD = PDStabilizer(np.diag([-1.0, -1.0, 1.0]), 4.0, 2.0)
STATES = ambient.SampledStates(functools.partial(sample_initial_state, rate_radius=0.5), 5, N)


def _run(directory=None, x0s=STATES, **kwargs):
    kwargs = dict(solver=ambient.RK4(), dt=0.02, chunk_size=CHUNK, threshold=0.3) | kwargs
    return ambient.simulate_batch(
        SYSTEM, PD, x0s, TS, directory=directory, progress=False, **kwargs
    )


@pytest.fixture(scope="module")
def reference():
    return _run()


def _same(a, b):
    for name in ("x0", "x_final", "status", "final_error", "max_drift"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


# -- per-chunk sampling -----------------------------------------------------------------------


def test_sampled_rows_do_not_depend_on_the_chunks(reference):
    # Row i is sample(fold_in(key, i)) whichever chunk draws it (the reference drew 6, 6, 4).
    for i in (0, 7, 13):
        row = sample_initial_state(jax.random.fold_in(jax.random.PRNGKey(5), i), 0.5)
        np.testing.assert_allclose(reference.x0[i], row, rtol=0, atol=1e-15)
    # Bit for bit, however the rows are split (XLA's last bit can depend on the batch size,
    # so rows are drawn in fixed blocks).
    split = np.concatenate([STATES.rows(0, 3), STATES.rows(3, 7), STATES.rows(7, N)])
    np.testing.assert_array_equal(split, reference.x0)
    # The last chunk is padded to the chunk size with its last row (one shape, one compilation).
    last = STATES.rows(12, N, CHUNK)
    np.testing.assert_array_equal(last, reference.x0[[12, 13, 14, 15, 15, 15]])
    _same(_run(x0s=reference.x0), reference)  # the same states given as an array
    # Uniform on SO(3) x ball: every R is a rotation, every |Omega| <= 0.5.
    R = reference.x0[:, :9].reshape(-1, 3, 3)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14
    )
    assert np.all(np.linalg.norm(reference.x0[:, 9:], axis=1) <= 0.5)


def test_a_sweep_too_large_for_memory_fails_cleanly_before_running():
    huge = ambient.SampledStates(STATES.sample, 0, 10_000_000_000_000)
    with pytest.raises(ambient.ArgumentError, match=r"make 9765625000 chunks; a sweep holds"):
        _run(x0s=huge, chunk_size=1024)
    with pytest.raises(ambient.ArgumentError, match=r"GB .*more than this machine's"):
        _run(x0s=huge, chunk_size=10_000_000)


def test_cli_sweep_of_ten_trillion_fails_with_one_line(capsys):
    # It used to sample every state first and abort inside XLA.
    assert main(["sweep", "--n", "10000000000000"]) == 1
    out, err = capsys.readouterr()
    assert err.startswith("ambient: error: 10000000000000 trajectories in chunks")
    assert err.count("\n") == 1 and out == ""


# -- chunk checksums and row ranges ------------------------------------------------------------


def test_the_manifest_records_rows_and_checksums(tmp_path):
    _run(tmp_path)
    table = json.loads((tmp_path / "manifest.json").read_text())["chunks"]
    assert [table[f"chunk_00000{i}.npz"]["rows"] for i in range(3)] == [[0, 6], [6, 12], [12, 16]]
    for name, entry in table.items():
        assert entry["sha256"] == hashlib.sha256((tmp_path / name).read_bytes()).hexdigest()


def _tamper_copy(d):
    (d / "chunk_000001.npz").write_bytes((d / "chunk_000000.npz").read_bytes())


def _tamper_truncate(d):
    path = d / "chunk_000001.npz"
    path.write_bytes(path.read_bytes()[:200])


def _tamper_edit(d):
    path = d / "chunk_000001.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["final_error"] = arrays["final_error"] * 0.5
    np.savez(path, **arrays)


def _tamper_flip(d):
    path = d / "chunk_000001.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x40
    path.write_bytes(bytes(data))


def _tamper_empty(d):
    (d / "chunk_000001.npz").write_bytes(b"")


@pytest.mark.parametrize(
    "tamper", [_tamper_copy, _tamper_truncate, _tamper_edit, _tamper_flip, _tamper_empty]
)
def test_a_tampered_chunk_is_refused_by_load_and_recomputed_on_resume(tmp_path, reference, tamper):
    _run(tmp_path)
    tamper(tmp_path)
    with pytest.raises(ambient.SweepFileError, match=r"chunk_000001\.npz .*Rerun the sweep"):
        ambient.load_batch(tmp_path)
    computed = []
    with pytest.warns(ambient.AmbientWarning, match=r"Recomputing 1 chunk .*chunk_000001\.npz"):
        resumed = _run(tmp_path, on_chunk=lambda i, n: computed.append(i))
    assert computed == [1]
    _same(resumed, reference)
    _same(ambient.load_batch(tmp_path), reference)
    assert resumed.report().n == N


def test_a_chunk_without_a_checksum_is_recomputed(tmp_path, reference):
    # A chunk written after the manifest was last saved (a run killed in between).
    _run(tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    del manifest["chunks"]["chunk_000002.npz"]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    computed = []
    with pytest.warns(ambient.AmbientWarning, match=r"chunk_000002\.npz has no checksum"):
        _same(_run(tmp_path, on_chunk=lambda i, n: computed.append(i)), reference)
    assert computed == [2]


@pytest.mark.parametrize(
    "text, match",
    [
        ("[1, 2, 3]", r"manifest\.json holds a JSON list, not a sweep manifest"),
        ("{not json", r"manifest\.json is not valid JSON"),
        ('{"format": "ambient-sweep/2", "params": 3}', r"manifest\.json lacks the 'params'"),
        ('{"format": "other"}', r"manifest\.json has format 'other'"),
    ],
)
def test_a_bad_manifest_is_a_named_error(tmp_path, text, match):
    (tmp_path / "manifest.json").write_text(text)
    with pytest.raises(ambient.SweepFileError, match=match):
        _run(tmp_path)
    with pytest.raises(ambient.SweepFileError, match=match):
        ambient.load_batch(tmp_path)


# -- the resume fingerprint -----------------------------------------------------------------------

G = 9.81


def _falling(x, u):  # turns on the circle at a rate set by the module global G
    return (G / 9.81 + u[0]) * jnp.array([-x[1], x[0]])


def _circle(x):
    return jnp.array([x @ x - 1.0])


def test_a_changed_module_global_is_noticed_on_resume(tmp_path, monkeypatch):
    system = ambient.ConstrainedSystem(_falling, 2, 1, _circle)
    fb = ambient.StateFeedback(np.zeros((1, 2)), np.array([1.0, 0.0]))
    x0s = np.array([[1.0, 0.0], [0.6, 0.8]])
    kw = dict(solver=ambient.RK4(), dt=0.05, progress=False, converge_on="err")
    ambient.simulate_batch(system, fb, x0s, TS, directory=tmp_path, **kw)
    ambient.simulate_batch(system, fb, x0s, TS, directory=tmp_path, **kw)  # same: resumes
    monkeypatch.setitem(globals(), "G", 0.0)
    with pytest.raises(
        ambient.SweepMismatchError, match=r"fingerprint\.system: \"[0-9a-f]{16}\" there"
    ):
        ambient.simulate_batch(system, fb, x0s, TS, directory=tmp_path, **kw)


def test_the_fingerprint_is_the_same_in_every_process():
    # It used to hash the pytree's repr, which holds function addresses.
    from ambient._batch.fingerprint import fingerprint

    code = (
        f"import sys; sys.path.insert(0, {os.path.dirname(__file__)!r})\n"
        f"import ambient, {__name__} as t\n"
        "from ambient._batch.fingerprint import fingerprint\n"
        "print(fingerprint(ambient.ConstrainedSystem(t._falling, 2, 1, t._circle)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    here = fingerprint(ambient.ConstrainedSystem(_falling, 2, 1, _circle))
    assert proc.stdout.strip() == here and len(here) == 16


class _Opaque:  # not a pytree, not a dataclass: the fingerprint sees only its type
    def __init__(self, gain):
        self.gain = gain


class _Gain(ambient.AbstractStaticController):
    params: object

    def control(self, t, x):
        return jnp.zeros(1)

    def reference(self, t):
        return jnp.array([1.0, 0.0]), jnp.zeros(1)


def test_what_the_fingerprint_cannot_see_is_said_and_recorded(tmp_path):
    system = ambient.ConstrainedSystem(_falling, 2, 1, _circle)
    kw = dict(solver=ambient.RK4(), dt=0.05, progress=False, converge_on="err")
    with pytest.warns(ambient.AmbientWarning, match=r"controller\.params: a _Opaque .*metadata="):
        ambient.simulate_batch(
            system, _Gain(_Opaque(2.0)), np.array([[1.0, 0.0]]), TS, directory=tmp_path, **kw
        )
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["not_fingerprinted"] == ["controller.params: a _Opaque (only its type)"]
    assert "metadata=" in manifest["fingerprint_scope"]


def test_a_mismatch_names_the_differing_key_in_full(tmp_path):
    meta = {"options": {"label": "x" * 80, "k_e": 1.0}}
    _run(tmp_path, metadata=meta)
    meta["options"]["k_e"] = 2.0
    with pytest.raises(
        ambient.SweepMismatchError, match=r"metadata\.options\.k_e: 1\.0 there, 2\.0 now\)"
    ):
        _run(tmp_path, metadata=meta)


# -- the lock: two sweeps on one directory ------------------------------------------------------


@pytest.mark.skipif(sys.platform == "win32", reason="flock is POSIX")
def test_two_cli_sweeps_on_one_directory_both_complete(tmp_path):
    import fcntl

    out = tmp_path / "sweep"
    out.mkdir()
    flags = "--n 4 --seed 3 --t1 0.2 --n-save 3 --dt 0.05 --chunk-size 2 --threshold 0.5"
    # Hold the lock as a running sweep would, so both processes must wait for it.
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    stale = out / ".chunk_000001.npz.abc.tmp"  # as if the holder were writing it
    stale.write_bytes(b"partial")
    errs = [open(tmp_path / f"err{i}", "w+") for i in range(2)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "ambient", "sweep", *flags.split(), "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            # The program's process-wide XLA fusion changes rounding at 1 ulp; without it the
            # rows are bitwise those this process draws.
            env={**os.environ, "AMBIENT_XLA_FUSION": "0"},
        )
        for err in errs
    ]
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            texts = [(tmp_path / f"err{i}").read_text() for i in range(2)]
            if all("waiting for it to finish" in t for t in texts):
                break
            assert all(p.poll() is None for p in procs), texts
            time.sleep(0.2)
        assert stale.exists()  # nobody removed a temporary while the lock was held
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
    outs = [p.communicate(timeout=300)[0] for p in procs]
    for err in errs:
        err.close()
    texts = [(tmp_path / f"err{i}").read_text() for i in range(2)]
    assert [p.returncode for p in procs] == [0, 0], texts
    assert outs[0] == outs[1] and "trajectories:  4" in outs[0]
    for text in texts:  # one line each (and perhaps a progress bar), no traceback
        assert text.count("ambient: warning: ") == 1 and "Traceback" not in text, text
    assert not stale.exists() and not (out / ".lock").exists()
    result = ambient.load_batch(out)  # every chunk there and verified
    states = ambient.SampledStates(functools.partial(sample_initial_state, rate_radius=1.0), 3, 4)
    # The ambient program opts in to XLA's multi-output fusion (the fast batch path), which
    # may change the last bit against this process: equal to rounding.
    np.testing.assert_allclose(result.x0, states.rows(0, 4), rtol=0, atol=1e-15)


# -- the command line checks every option before the run -------------------------------------------


@pytest.mark.parametrize(
    "args, match",
    [
        (["--confidence", "1.5"], r"'confidence' must lie strictly between 0 and 1, got 1\.5"),
        (["--solver", "tsit5", "--rtol", "-1"], r"rtol must be a positive number, got -1\.0"),
        (["--dt", "20"], r"dt = 20\.0 is longer than the whole time span"),
        (["--k-e", "200"], r"fixed step dt = 0\.01 is unstable"),
        (["--rate-radius", "-1"], r"'rate_radius' must be a number >= 0"),
    ],
)
def test_cli_options_are_checked_before_the_run(tmp_path, capsys, args, match):
    import re

    rc = main(["sweep", "--n", "4", "--out", str(tmp_path / "out"), *args])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("ambient: error: ") and err.count("\n") == 1
    assert re.search(match, err), err
    assert not (tmp_path / "out" / "manifest.json").exists()  # nothing ran
