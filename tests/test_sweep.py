"""Sweep orchestration: chunk files, interrupted runs that resume, manifests, Dask."""

import functools
import json
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import ambient
import ambient.experiments
from ambient.cli import main
from ambient.rigid_body import sample_initial_state

TS = np.linspace(0.0, 3.0, 31)
N, CHUNK = 16, 6  # three chunks, the last padded from 4 rows to 6


def _problem():
    system = ambient.rigid_body.RigidBody(k_e=1.0)
    controller = ambient.rigid_body.PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), 4.0, 2.0)
    # What `ambient sweep --seed 7 --rate-radius 0 --n 16` samples: row i from fold_in(7, i).
    sample = functools.partial(sample_initial_state, rate_radius=0.0)
    return system, controller, ambient.SampledStates(sample, 7, N).rows(0, N)


def _run(x0s=None, **kwargs):
    system, controller, default_x0s = _problem()
    x0s = default_x0s if x0s is None else x0s
    kwargs = dict(solver=ambient.RK4(), dt=0.02, chunk_size=CHUNK, threshold=0.3) | kwargs
    kwargs.setdefault("progress", False)
    return ambient.simulate_batch(system, controller, x0s, TS, **kwargs)


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted, in-memory sweep."""
    return _run()


def _assert_same(a, b):
    np.testing.assert_array_equal(a.x0, b.x0)
    np.testing.assert_array_equal(a.x_final, b.x_final)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.t_converged, b.t_converged)
    np.testing.assert_array_equal(a.final_error, b.final_error)
    for k in a.final_metrics:
        np.testing.assert_array_equal(a.final_metrics[k], b.final_metrics[k])


class _Interrupt(Exception):
    pass


def test_interrupted_sweep_resumes_without_recomputing(tmp_path, reference):
    out = tmp_path / "sweep"

    def stop_after_two(i, n_chunks):
        assert n_chunks == 3
        if i == 1:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        _run(directory=out, on_chunk=stop_after_two)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["chunk_000000.npz", "chunk_000001.npz", "manifest.json"]
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.glob("chunk_*.npz")}

    computed = []
    resumed = _run(directory=out, on_chunk=lambda i, n: computed.append(i))
    assert computed == [2]  # only the missing chunk ran
    for name, t in mtimes.items():
        assert (out / name).stat().st_mtime_ns == t
    _assert_same(resumed, reference)
    _assert_same(ambient.load_batch(out), reference)

    # A finished sweep reruns without computing anything.
    computed.clear()
    _assert_same(_run(directory=out, on_chunk=lambda i, n: computed.append(i)), reference)
    assert computed == []
    assert not list(out.glob(".*"))  # no temporary files left behind


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX signals")
def test_sweep_killed_hard_keeps_its_chunks_and_resumes(tmp_path, reference):
    out = tmp_path / "sweep"
    # A separate process that SIGKILLs itself once chunk 1 is stored: no cleanup code runs.
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_sweep import _run

        def kill(i, n):
            if i == 1:
                os.kill(os.getpid(), signal.SIGKILL)

        _run(directory={str(out)!r}, on_chunk=kill)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=600)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    assert sorted(p.name for p in out.glob("chunk_*")) == ["chunk_000000.npz", "chunk_000001.npz"]
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.glob("chunk_*.npz")}
    computed = []
    _assert_same(_run(directory=out, on_chunk=lambda i, n: computed.append(i)), reference)
    assert computed == [2]
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("chunk_00000[01].npz")} == mtimes


def test_chunk_files_hold_the_rows_of_their_chunk(tmp_path, reference):
    _run(directory=tmp_path)
    with np.load(tmp_path / "chunk_000002.npz") as data:
        assert data["x0"].shape == (N - 2 * CHUNK, 12)  # the padding is not stored
        np.testing.assert_array_equal(data["x_final"], reference.x_final[2 * CHUNK :])
        np.testing.assert_array_equal(data["status"], reference.status[2 * CHUNK :])
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["params"]["n_trajectories"] == N
    assert manifest["params"]["chunk_size"] == CHUNK
    assert manifest["params"]["ts"] == TS.tolist()


def test_resume_refuses_a_directory_of_another_sweep(tmp_path):
    meta = {"seed": 7, "box": (1, 2)}
    _run(directory=tmp_path, metadata=meta)
    (tmp_path / ".chunk_000001.npz.x1.tmp").write_bytes(b"partial")  # as if killed mid-write
    computed = []
    # JSON has no tuples: a list is the same metadata.
    _run(
        directory=tmp_path,
        metadata=meta | {"box": [1, 2]},
        on_chunk=lambda i, n: computed.append(i),
    )
    assert computed == [] and not list(tmp_path.glob(".*"))
    with pytest.raises(ambient.SweepMismatchError, match=r"different sweep \(threshold: 0.3"):
        _run(directory=tmp_path, threshold=0.1, metadata=meta)
    with pytest.raises(ambient.SweepMismatchError, match="metadata"):
        _run(directory=tmp_path, metadata=meta | {"seed": 8})
    _, _, x0s = _problem()
    with pytest.raises(ambient.SweepMismatchError, match="fingerprint"):
        _run(x0s=x0s[::-1].copy(), directory=tmp_path, metadata=meta)
    with pytest.raises(TypeError, match="metadata must be JSON-serializable"):
        _run(directory=tmp_path, metadata={"key": object()})


def test_unfinished_sweep_does_not_load(tmp_path):
    def stop(i, n):
        raise _Interrupt

    with pytest.raises(_Interrupt):
        _run(directory=tmp_path, on_chunk=stop)
    with pytest.raises(FileNotFoundError, match="unfinished: 2 of 3 chunks missing"):
        ambient.load_batch(tmp_path)
    with pytest.raises(FileNotFoundError, match="No sweep manifest"):
        ambient.load_batch(tmp_path / "nowhere")


def test_progress_bar_counts_chunks(capsys):
    _run(progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err and "chunk" in err


def test_dask_cluster_gives_the_same_numbers(tmp_path, reference):
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        _assert_same(_run(client=client), reference)
        # By address, with files: the driver writes each chunk as its task completes.
        done = []
        result = _run(
            client=cluster.scheduler_address,
            directory=tmp_path,
            on_chunk=lambda i, n: done.append(i),
        )
        assert sorted(done) == [0, 1, 2]
        _assert_same(result, reference)
    _assert_same(ambient.load_batch(tmp_path), reference)


# -- the command line ---------------------------------------------------------------------

_FLAGS = "--n 16 --seed 7 --rate-radius 0 --t1 3 --n-save 31 --dt 0.02 --chunk-size 6"


def _cli(capsys, *args):
    rc = main(["sweep", *_FLAGS.split(), *args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_sweep_reports_the_same_numbers(tmp_path, capsys, reference):
    rc, out, _ = _cli(capsys, "--threshold", "0.3", "--out", str(tmp_path), "--plot")
    assert rc == 0
    expected = reference.report()
    saved = json.loads((tmp_path / "report.json").read_text())["report"]
    assert saved["n_converged"] == expected.n_converged
    assert saved["n_diverged"] == expected.n_diverged
    assert saved["worst_final_error"] == expected.worst_final_error
    assert saved["interval"] == list(expected.interval)
    assert f"converged {expected.n_converged}," in out
    assert (tmp_path / "sweep.png").stat().st_size > 0
    _assert_same(ambient.load_batch(tmp_path), reference)
    # The same sweep as a Python function, from a TOML file, with a flag-style override.
    config = tmp_path / "sweep.toml"
    config.write_text(
        textwrap.dedent(
            """\
            controller = "pd"
            n = 16
            seed = 7
            rate_radius = 0
            t1 = 3
            n_save = 31
            dt = 0.02
            chunk_size = 6
            threshold = 0.5
            """
        )
    )
    report = ambient.experiments.run_sweep(config, threshold=0.3, progress=False)
    assert report.to_dict() == saved


@pytest.mark.parametrize(
    "text, message",
    [
        ("n = 10\nseed = \n", r"bad\.toml: invalid TOML: .*line 2"),
        ("n = 10\nchunksize = 4\n", r"bad\.toml: unknown key 'chunksize'; known keys: model"),
        ('n = "ten"\n', r"bad\.toml: 'n' must be an integer, got str 'ten'"),
        ("threshold = true\n", r"bad\.toml: 'threshold' must be a number, got bool True"),
        ('controller = "lqr"\n', r"'controller' must be one of \['pd', 'pid'"),
        ("[rigid_body]\nk_e = 1.0\n", r"unknown key 'rigid_body'"),
    ],
)
def test_bad_toml_gets_a_one_line_error(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    rc = main(["sweep", "--config", str(path)])
    out, err = capsys.readouterr()
    assert rc == 1
    assert err.count("\n") == 1 and err.startswith("ambient: error: ")
    assert re.search(message, err)
    assert "Traceback" not in err and out == ""


def test_bad_flags_get_a_one_line_error(tmp_path, capsys):
    rc = main(["sweep", "--config", str(tmp_path / "missing.toml")])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot read the config file" in err and err.count("\n") == 1
    rc = main(["sweep", "--n", "0"])
    assert rc == 1 and "'n' must be >= 1, got 0" in capsys.readouterr().err
    rc = main(["sweep", "--plot"])
    assert rc == 1 and "give --out DIR too" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--n", "ten"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "invalid int value: 'ten'" in err and err.count("\n") == 1


def test_everything_but_the_dask_path_works_without_dask(monkeypatch, reference):
    # A fresh interpreter in which dask cannot be imported still imports ambient and its CLI.
    code = (
        "import sys; sys.modules['dask'] = sys.modules['distributed'] = None\n"
        "import ambient, ambient.cli\n"
        "assert 'dask' not in [m.split('.')[0] for m in sys.modules if sys.modules[m]]\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    monkeypatch.setitem(sys.modules, "dask", None)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    _assert_same(_run(), reference)
    with pytest.raises(ImportError, match=r"client=\.\.\. needs dask.distributed"):
        _run(client="tcp://127.0.0.1:1")


def _as_format_2(out: Path, status_codes=None):
    """Rewrite a finished sweep as ambient-sweep/2 wrote it: integer status codes, the failure
    time under ``t_diverged``, the manifest's checksums recomputed (an independent transcription
    of that format: codes 0 converged, 1 not converged, 2 diverged, 3 non_finite, 4 max_steps,
    5 left_manifold)."""
    import hashlib
    import io

    v2 = ["converged", "not_converged", "diverged", "non_finite", "max_steps", "left_manifold"]
    manifest = json.loads((out / "manifest.json").read_text())
    for name in manifest["chunks"]:
        with np.load(out / name) as npz:
            arrays = {k: npz[k] for k in npz.files}
        codes = np.array([v2.index(s) for s in arrays["status"]], dtype=np.int8)
        arrays["status"] = codes if status_codes is None else status_codes(codes)
        arrays["t_diverged"] = arrays.pop("t_failure")
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        (out / name).write_bytes(buf.getvalue())
        manifest["chunks"][name]["sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    manifest["format"] = "ambient-sweep/2"
    (out / "manifest.json").write_text(json.dumps(manifest))


def test_statuses_are_names_everywhere_and_old_chunk_files_still_load(tmp_path, reference):
    out = tmp_path / "sweep"
    _run(directory=out)
    with np.load(out / "chunk_000000.npz") as npz:  # the chunk file holds the names too
        assert set(npz["status"]) <= {s.value for s in ambient.Status}
    assert set(reference.status) <= {"converged", "not_converged"}
    assert "converged" in str(reference.status)  # what a user printing it sees
    _as_format_2(out)
    old = ambient.load_batch(out)
    _assert_same(old, reference)
    np.testing.assert_array_equal(old.t_failure, reference.t_failure)
    # A resume over the old directory takes its chunks as they are.
    computed = []
    _assert_same(_run(directory=out, on_chunk=lambda i, n: computed.append(i)), reference)
    assert computed == []
    # Statuses that are neither names nor format 2's codes are refused, naming the formats.
    bad = tmp_path / "bad"
    _run(directory=bad)
    _as_format_2(bad, status_codes=lambda c: c + 40)
    with pytest.raises(ambient.SweepFileError, match="ambient-sweep/2"):
        ambient.load_batch(bad)
