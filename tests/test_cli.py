"""The command line: `ambient reproduce` writes the paper's figures and CSVs; bad input fails cleanly."""

import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

from ambient.cli import main


@pytest.fixture(scope="module")
def paper_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    assert main(["reproduce", "--out", str(out)]) == 0
    return out


def _read_csv(path):
    with open(path) as f:
        header = f.readline().strip()
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.mark.parametrize("name", ["stabilization", "tracking"])
def test_reproduce_writes_csv_on_the_paper_grid(paper_out, name):
    header, data = _read_csv(paper_out / f"{name}.csv")
    assert header == "t,err_R,err_Omega,drift"
    assert data.shape == (1001, 4)
    np.testing.assert_allclose(data[:, 0], np.arange(1001) * 0.01, atol=1e-12)
    assert np.all(np.isfinite(data))


def test_stabilization_csv_matches_the_paper_setup(paper_out):
    _, d = _read_csv(paper_out / "stabilization.csv")
    t, err_R, err_Omega, drift = d.T
    # R(0) = exp(2pi/3 e2) against R0 = diag(-1,-1,1): the maximal error 2 sqrt 2 on SO(3).
    assert err_R[0] == pytest.approx(2 * np.sqrt(2), abs=1e-12)
    assert err_Omega[0] == pytest.approx(np.sqrt(2), abs=1e-12)  # Omega(0) = (0, 1, 1)
    # Exponential decay at the closed-loop rate 1 = -Re(-1 +- i sqrt 3): the envelope over the
    # last seconds is about e^-10 times the initial error, give or take the oscillation.
    assert err_R[t > 8].max() < 2e-2 and err_R[-1] < 5e-3
    assert drift.max() < 1e-8


def test_tracking_csv_matches_the_paper_setup(paper_out):
    _, d = _read_csv(paper_out / "tracking.csv")
    t, err_R, err_Omega, drift = d.T
    # R(0) = exp(0.99 pi e2) against R0(0) = I: ||I - R|| = sqrt(4 - 4 cos(0.99 pi)).
    assert err_R[0] == pytest.approx(np.sqrt(4 - 4 * np.cos(0.99 * np.pi)), abs=1e-12)
    assert err_Omega[0] == pytest.approx(0.0, abs=1e-12)  # Omega(0) = Omega0(0) = (1, 1, 1)
    assert err_R[-1] < 1e-2 and err_Omega[-1] < 1e-2
    assert drift.max() < 1e-8


@pytest.mark.parametrize("name", ["stabilization", "tracking"])
def test_reproduce_writes_a_png(paper_out, name):
    img = matplotlib.image.imread(paper_out / f"{name}.png")
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_reproduce_drift_bounded_with_ke_and_growing_without(tmp_path):
    assert main(["reproduce", "drift", "--out", str(tmp_path)]) == 0
    header, d = _read_csv(tmp_path / "drift.csv")
    assert header == "t,drift_ke1,drift_ke0"
    t, with_ke, without = d.T
    half = len(t) // 2
    # k_e = 1: bounded, the second half no worse than the first.
    assert with_ke[half:].max() <= 1.1 * with_ke[:half].max()
    # k_e = 0: RK4's error normal to SO(3) accumulates, about linearly in t.
    assert without[-1] / without[half] > 1.5
    # At dt = 0.05 and t = 200 the gap is about 28x against the k_e = 1 peaks; it grows with t.
    assert without[-1] > 20 * with_ke[half:].max()


def test_reproduce_prints_where_it_wrote(tmp_path, capsys):
    assert main(["reproduce", "stabilization", "--out", str(tmp_path / "new" / "dir")]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "new" / "dir" / "stabilization.png") in out
    assert str(tmp_path / "new" / "dir" / "stabilization.csv") in out


def _run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "ambient", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize(
    "args, text",
    [
        (["reproduce", "bogus"], "invalid choice: 'bogus'"),
        (["reproduce", "--bad-flag"], "unrecognized arguments: --bad-flag"),
        ([], "required"),
    ],
)
def test_bad_arguments_give_one_line_and_nonzero_exit(args, text):
    r = _run_cli(*args)
    assert r.returncode == 2
    assert text in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_unwritable_output_is_a_one_line_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = _run_cli("reproduce", "stabilization", "--out", str(blocker))
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert r.stderr.startswith("ambient: error:")
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "args, text",
    [
        (["reproduce", "stabilization", "--n", "-5"], "'stabilization' takes no --n"),
        (["reproduce", "drift", "--n", "3"], "'drift' takes no --n"),
        (["reproduce", "all", "--seed", "3"], "'stabilization' takes no --seed"),
        (["reproduce", "estimation", "--n", "-5"], "--n must be a positive integer, got -5"),
        (
            ["reproduce", "estimation", "--seed", str(2**70)],
            f"int seed in [-2^63, 2^63), got {2**70}",
        ),
        (["reproduce", "output-feedback", "--seed", str(-(2**64))], "--seed must be an int seed"),
    ],
)
def test_options_an_experiment_does_not_take_are_refused_in_one_line(tmp_path, args, text):
    # Before: --n was ignored (exit 0) and a seed past 64 bits ended in a traceback.
    r = _run_cli(*args, "--out", str(tmp_path))
    assert r.returncode == 1
    assert r.stderr.startswith("ambient: error:") and text in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())  # refused before anything ran
