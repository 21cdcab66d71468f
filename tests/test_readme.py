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
