"""Files that cannot be written (issue 16.5 and the file-writer audit): a sweep whose directory
is deleted, replaced by a file or made read-only while it runs ends in a named error that
carries every trajectory's result; every writer (``Trajectory.to_csv``, ``plot.save``, the
reproduce and sweep outputs, the study CSVs) turns a path into a missing directory, a
directory in place of its file, a file in place of its directory or a read-only target into
an ``OutputPathError`` naming the path and the fix, never a bare ``OSError``.

References: a sweep of the same arguments without a directory (the result must be bitwise the
same), and the paths the tests build.
"""

from __future__ import annotations

import ast
import functools
import os
import pathlib
import shutil

import matplotlib.pyplot as plt
import numpy as np
import pytest

import ambient
from ambient import plot
from ambient.cli import main
from ambient.rigid_body import PDStabilizer, RigidBody, pack_state, sample_initial_state

# The shapes of test_sweep.py and test_reliability_sweep.py, so the suite compiles once.
TS = np.linspace(0.0, 3.0, 31)
N, CHUNK = 16, 6  # chunks of rows 0:6, 6:12, 12:16
SYSTEM = RigidBody(k_e=1.0)
PD = PDStabilizer(np.diag([-1.0, -1.0, 1.0]), 4.0, 2.0)
STATES = ambient.SampledStates(functools.partial(sample_initial_state, rate_radius=0.5), 5, N)
ROOT = os.geteuid() == 0  # root writes into read-only files and directories anyway


def _run(directory=None, **kwargs):
    return ambient.simulate_batch(
        SYSTEM, PD, STATES, TS, solver=ambient.RK4(), dt=0.02, chunk_size=CHUNK,
        threshold=0.3, directory=directory, progress=False, **kwargs,
    )  # fmt: skip


@pytest.fixture(scope="module")
def reference():
    return _run()


def _same(a: ambient.BatchResult, b: ambient.BatchResult) -> None:
    for name in ("x0", "x_final", "t_converged", "t_failure", "final_error", "max_drift"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.status.tolist() == b.status.tolist()


def _delete(d):
    shutil.rmtree(d)


def _replace_by_a_file(d):
    shutil.rmtree(d)
    d.write_text("not a sweep\n")


def _make_read_only(d):
    os.chmod(d, 0o500)


FAULTS = [
    pytest.param(_delete, "vanished", id="deleted"),
    pytest.param(_replace_by_a_file, "was replaced by a file", id="replaced-by-a-file"),
    pytest.param(
        _make_read_only,
        "became read-only",
        id="read-only",
        marks=pytest.mark.skipif(ROOT, reason="root writes into a read-only directory"),
    ),
]


@pytest.mark.parametrize(("fault", "says"), FAULTS)
@pytest.mark.parametrize("after", [1, 3])  # after the first chunk of 3, and after the last
def test_a_sweep_whose_directory_fails_mid_run_loses_nothing(
    tmp_path, reference, fault, says, after
):
    d = tmp_path / "sweep"

    def on_chunk(i, n_chunks):
        if i + 1 == after:
            fault(d)

    if fault is _make_read_only and after == 3:  # every file is on disk already: no fault
        try:
            _same(_run(d, on_chunk=on_chunk), reference)
            _same(ambient.load_batch(d), reference)
        finally:
            os.chmod(d, 0o700)
        return
    try:
        with pytest.raises(ambient.SweepWriteError) as e:
            if after < 3:  # the next chunk cannot be written: one warning, then in memory
                with pytest.warns(ambient.AmbientWarning, match=f"{d} cannot be written"):
                    _run(d, on_chunk=on_chunk)
            else:
                _run(d, on_chunk=on_chunk)
    finally:
        if d.is_dir():
            os.chmod(d, 0o700)
    msg = str(e.value)
    assert f"sweep directory {d} {says}" in msg and ".result" in msg and "rerun" in msg
    assert isinstance(e.value, ambient.AmbientError) and isinstance(e.value, OSError)
    assert e.value.directory == d
    # Nothing lost: every trajectory, bit for bit as without a directory.
    _same(e.value.result, reference)
    if fault is _delete:
        assert isinstance(e.value, ambient.SweepVanishedError)
        assert isinstance(e.value, ambient.SweepNotFoundError)
        assert isinstance(e.value, FileNotFoundError)


def test_a_sweep_on_dask_whose_directory_vanishes_loses_nothing(tmp_path, reference):
    # The driver writes each chunk as its task completes, so the fault is met there too.
    distributed = pytest.importorskip("dask.distributed")
    d = tmp_path / "sweep"
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
        pytest.raises(ambient.SweepVanishedError, match=f"sweep directory {d} vanished") as e,
        pytest.warns(ambient.AmbientWarning, match="goes on in memory"),
    ):
        _run(d, client=client, on_chunk=lambda i, n: shutil.rmtree(d) if d.exists() else None)
    _same(e.value.result, reference)


def test_a_manifest_that_cannot_be_read_is_named(tmp_path):
    # A directory where manifest.json goes: refused on resume and by load_batch, naming it.
    (tmp_path / "manifest.json").mkdir()
    for call in (lambda: _run(tmp_path), lambda: ambient.load_batch(tmp_path)):
        with pytest.raises(ambient.SweepFileError, match="manifest.json cannot be read") as e:
            call()
        assert str(tmp_path / "manifest.json") in str(e.value) and "Delete it" in str(e.value)


def test_a_sweep_directory_that_cannot_be_made_is_named_before_the_run(tmp_path):
    calls = []
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for d, why in [
        (blocker, "is a file, not a directory"),
        (blocker / "sub", f"{blocker} is a file"),
    ]:
        with pytest.raises(ambient.OutputPathError, match=why) as e:
            _run(d, on_chunk=lambda *a: calls.append(a))
        assert str(d) in str(e.value) and "Fix:" in str(e.value)
        assert isinstance(e.value, OSError)
    assert calls == []  # nothing ran


# -- the writers ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trajectory():
    x0 = pack_state(np.eye(3), np.array([0.1, 0.0, 0.0]))
    return ambient.simulate(SYSTEM, PD, x0, TS, solver=ambient.RK4(), dt=0.02)


def _bad_paths(tmp_path, name):
    """A path into a missing directory, a directory where the file goes, and a path below
    a file, each with the words the message must have."""
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    (tmp_path / name).mkdir()
    return [
        (
            tmp_path / "missing" / "deeper" / name,
            f"directory {tmp_path / 'missing'} does not exist",
        ),
        (tmp_path / name, f"{tmp_path / name} is a directory"),
        (blocker / name, f"{blocker} is a file, not a directory"),
    ]


def _check(raised, path, says):
    msg = str(raised.value)
    assert str(path) in msg and says in msg and "Fix:" in msg, msg
    assert isinstance(raised.value, ambient.FileAccessError) and isinstance(raised.value, OSError)


def test_to_csv_names_the_path_it_cannot_write(tmp_path, trajectory):
    for path, says in _bad_paths(tmp_path, "run.csv"):
        with pytest.raises(ambient.OutputPathError) as e:
            trajectory.to_csv(path)
        _check(e, path, says)
    trajectory.to_csv(tmp_path / "ok.csv")  # a good path still writes
    assert (tmp_path / "ok.csv").read_text().startswith("t,")


def test_plot_save_names_the_path_and_closes_the_figure(tmp_path):
    for path, says in _bad_paths(tmp_path, "fig.png"):
        fig = plt.figure()
        with pytest.raises(ambient.OutputPathError) as e:
            plot.save(fig, path)
        _check(e, path, says)
        assert not plt.fignum_exists(fig.number)


@pytest.mark.skipif(ROOT, reason="root writes into read-only files")
def test_a_read_only_target_is_named(tmp_path, trajectory):
    target = tmp_path / "run.csv"
    target.write_text("")
    os.chmod(target, 0o400)
    with pytest.raises(ambient.OutputPathError, match="read-only") as e:
        trajectory.to_csv(target)
    _check(e, target, "read-only")
    fig = plt.figure()
    png = tmp_path / "fig.png"
    png.write_text("")
    os.chmod(png, 0o400)
    with pytest.raises(ambient.OutputPathError, match="read-only"):
        plot.save(fig, png)


def test_read_only_is_told_apart_from_the_other_causes(tmp_path):
    # As root nothing on a normal file system is read-only, so the message is checked on the
    # errors the operating system gives there (EACCES, EROFS).
    import errno

    from ambient._files import output_error

    target = tmp_path / "run.csv"
    for code in (errno.EACCES, errno.EROFS):
        err = output_error(target, OSError(code, os.strerror(code)), "CSV file")
        assert isinstance(err, ambient.OutputPathError) and err.errno == code
        assert f"CSV file {target}: it is read-only" in str(err) and "permissions" in str(err)


def test_the_study_csv_writers_name_the_path(tmp_path):
    from ambient.experiments.estimation import write_csv
    from ambient.experiments.output_feedback import write_output_feedback

    class NoRows:  # the writers fail on the path before they read a row
        rows: list = []

    for path, says in _bad_paths(tmp_path, "estimation.csv"):
        with pytest.raises(ambient.OutputPathError) as e:
            write_csv(NoRows(), path)
        _check(e, path, says)
    blocker = tmp_path / "a_file"
    for out, says in [
        (blocker, "is a file, not a directory"),
        (blocker / "sub", f"{blocker} is a file"),
    ]:
        with pytest.raises(ambient.OutputPathError) as e:
            write_output_feedback(NoRows(), out)
        _check(e, out, says)
    (tmp_path / "of").mkdir()
    (tmp_path / "of" / "output_feedback.csv").mkdir()  # a directory where the CSV goes
    with pytest.raises(ambient.OutputPathError, match="output_feedback.csv is a directory"):
        write_output_feedback(NoRows(), tmp_path / "of")


@pytest.mark.parametrize("command", ["reproduce", "sweep"])
def test_cli_out_paths_are_named_errors(tmp_path, capsys, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for out, says in [
        (blocker, "is a file, not a directory"),
        (blocker / "sub", f"{blocker} is a file"),
    ]:
        args = ["reproduce", "stabilization", "--out", str(out)]
        if command == "sweep":
            args = ["sweep", "--n", "4", "--out", str(out)]
        assert main(args) == 1
        err = capsys.readouterr().err
        assert err.startswith("ambient: error: Cannot write the") and says in err, err
        assert str(out) in err and "Fix:" in err and err.count("\n") == 1


# -- the audit, statically --------------------------------------------------------------------

PACKAGE = pathlib.Path(ambient.__file__).parent
SOURCES = sorted(PACKAGE.rglob("*.py"))
WRITERS = {"savetxt", "savefig", "write_text", "write_bytes", "savez", "savez_compressed",
           "mkdir", "touch"}  # fmt: skip


def _guards(tree: ast.AST) -> list[tuple[int, int]]:
    """Line ranges inside ``with writing(...)`` blocks and ``try`` bodies that catch
    ``OSError`` (or a base of it)."""
    spans = []
    for node in ast.walk(tree):
        if isinstance(node, ast.With) and any(
            isinstance(item.context_expr, ast.Call)
            and getattr(item.context_expr.func, "id", None) in ("writing",)
            for item in node.items
        ):
            spans.append((node.lineno, node.end_lineno or node.lineno))
        if isinstance(node, ast.Try):
            names = set()
            for h in node.handlers:
                kinds = h.type.elts if isinstance(h.type, ast.Tuple) else [h.type]
                names |= {getattr(k, "id", None) for k in kinds}
            if names & {"OSError", "BaseException", "Exception", None}:
                spans.append((node.body[0].lineno, node.body[-1].end_lineno or 0))
    return spans


def _writes(tree: ast.AST) -> list[ast.Call]:
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Attribute) and f.attr in WRITERS:
            out.append(node)
        elif isinstance(f, ast.Name) and f.id == "open" and len(node.args) > 1:
            mode = node.args[1]
            if isinstance(mode, ast.Constant) and set(str(mode.value)) & set("wax"):
                out.append(node)
    return out


def test_the_audit_sees_a_bare_write():
    tree = ast.parse("def f(p):\n    p.write_text('x')\n")
    assert len(_writes(tree)) == 1 and _guards(tree) == []


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_every_file_write_turns_oserror_into_a_named_error(path):
    tree = ast.parse(path.read_text())
    spans = _guards(tree)
    bare = [c.lineno for c in _writes(tree) if not any(a <= c.lineno <= b for a, b in spans)]
    assert not bare, f"{path}: writes outside `with writing(...)` or an OSError handler: {bare}"
