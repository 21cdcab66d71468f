"""The README's Python examples run as written."""

import pathlib
import re

import matplotlib

matplotlib.use("Agg")

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_opens_with_install_and_test_commands():
    lines = [ln for ln in README.read_text().splitlines() if ln.startswith("python3 -m venv")]
    assert len(lines) >= 2
    assert "ambient reproduce" in lines[0] and "pip install ." in lines[0]
    assert "pytest" in lines[1] and '".[test]"' in lines[1]


def test_readme_first_example_stabilizes():
    ns: dict = {}
    exec(compile(_python_blocks()[0], "README.md", "exec"), ns)
    err = ns["traj"].metrics["err_R"]
    assert err[0] > 2.8 and err[-1] < 1e-2


def test_ci_runs_the_readme_test_command():
    test_line = [ln for ln in README.read_text().splitlines() if ln.startswith("python3 -m venv")][
        1
    ]
    command = test_line.split("&&")[-1].strip()
    ci = (README.parent / ".ci" / "run").read_text()
    assert command in ci.splitlines()


def test_readme_design_toolkit_example_stabilizes_the_pendulum():
    block = next(b for b in _python_blocks() if "ConstrainedSystem(" in b)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    traj = ns["traj"]
    assert traj.metrics["err"][0] > 0.2 and traj.metrics["err"][-1] < 1e-3


def test_readme_monte_carlo_example_runs_scaled_down(tmp_path, monkeypatch):
    block = next(b for b in _python_blocks() if "simulate_batch(" in b)
    assert "10_000" in block
    monkeypatch.chdir(tmp_path)  # the example writes its chunks to ./sweep
    ns: dict = {}
    exec(compile(block.replace("10_000", "16"), "README.md", "exec"), ns)
    report = ns["report"]
    assert (tmp_path / "sweep" / "manifest.json").exists()
    assert report.n == 16
    assert "converged" in report.summary()
