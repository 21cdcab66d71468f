"""The registry of ``ambient reproduce`` is the one list: the parser's choices, its help, the
docs' defaults and the option checks all come from ``ambient.experiments.EXPERIMENTS``.

Nothing here computes an experiment: runs are recorded, not made."""

from __future__ import annotations

import argparse
import ast
import importlib.util
import pathlib
import re

import pytest

import ambient
import ambient.experiments
from ambient.cli import main
from ambient.cli.main import build_parser
from ambient.experiments import EXPERIMENTS, Experiment, experiment

ROOT = pathlib.Path(__file__).resolve().parents[1]
OPTIONS = ("n", "seed")


def _reproduce_parser() -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["reproduce"]


def _action(dest: str) -> argparse.Action:
    return next(a for a in _reproduce_parser()._actions if a.dest == dest)


def _help(dest: str) -> str:
    return " ".join(str(_action(dest).help).split())


def test_the_parser_choices_are_the_registry():
    assert _action("experiment").choices == ["all", *EXPERIMENTS]
    assert importlib.util.find_spec("ambient.cli.choices") is None  # no second list
    assert [e.name for e in EXPERIMENTS.values()] == list(EXPERIMENTS)
    assert {"stabilization", "tracking", "drift", "quadrotor", "estimation"} <= set(EXPERIMENTS)
    description = " ".join(str(_reproduce_parser().description).split())
    for e in EXPERIMENTS.values():
        assert f"'{e.name}' {e.description}" in description


def test_all_is_the_paper_figures():
    assert [e.name for e in EXPERIMENTS.values() if e.default] == ["stabilization", "tracking"]
    assert "all = stabilization and tracking" in _help("experiment")


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_help_states_the_registry_defaults(name):
    e = EXPERIMENTS[name]
    n_help, seed_help = _help("n"), _help("seed")
    if e.n is None:
        assert not re.search(rf"\b{re.escape(name)}:", n_help)
    else:
        assert f"{name}: {e.n_counts}, default {e.n}" in n_help
    if e.seed is None:
        assert not re.search(rf"\b{re.escape(name)}, default", seed_help)
    else:
        assert f"{name}, default {e.seed}" in seed_help


# Where the docs state an experiment's default size, in the registry's numbers.
DOC_DEFAULTS = {
    "quadrotor-montecarlo": ("README.md", "reproduce quadrotor-montecarlo --out DIR` (default n = {n} per cell)"),
    "estimation": ("docs/tutorials/estimation.md", "reproduce estimation --out DIR` runs the full study ({n:,} runs per estimator and scenario by default"),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(DOC_DEFAULTS))
def test_the_docs_state_the_registry_defaults(name):
    page, claim = DOC_DEFAULTS[name]
    text = " ".join((ROOT / page).read_text().split())
    assert claim.format(n=EXPERIMENTS[name].n) in text


def test_every_experiment_the_docs_name_is_registered():
    pages = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *(ROOT / "docs").rglob("*.md")]
    named = {
        m for p in pages for m in re.findall(r"ambient reproduce ([a-z][a-z-]*)", p.read_text())
    }
    assert named and named <= set(EXPERIMENTS), named - set(EXPERIMENTS)


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_an_option_the_experiment_does_not_take_is_refused(name, tmp_path, capsys):
    e = EXPERIMENTS[name]
    for option in OPTIONS:
        takers = [x.name for x in EXPERIMENTS.values() if option in x.takes]
        if option in e.takes:
            assert e.options(**{option: 3})[option] == 3
            continue
        with pytest.raises(ambient.ArgumentError, match=f"'{name}' takes no --{option}"):
            e.options(**{option: 3})
        assert main(["reproduce", name, f"--{option}", "3", "--out", str(tmp_path)]) == 1
        err = capsys.readouterr().err
        assert err.startswith("ambient: error:") and err.count("\n") == 1
        assert f"'{name}' takes no --{option}" in err and ", ".join(takers) in err
        assert not any(tmp_path.iterdir())  # refused before anything ran


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_the_command_line_runs_what_the_registry_says(name, monkeypatch, tmp_path, capsys):
    calls = []

    def run(self, out, **kw):
        calls.append((self.name, out, kw))
        return [pathlib.Path(out) / f"{self.name}.txt"]

    monkeypatch.setattr(Experiment, "run", run)
    assert main(["reproduce", name, "--out", str(tmp_path)]) == 0
    e = EXPERIMENTS[name]
    defaults = {o: getattr(e, o) for o in OPTIONS if getattr(e, o) is not None}
    assert calls == [(name, str(tmp_path), defaults)]
    assert capsys.readouterr().out == f"wrote {tmp_path / f'{name}.txt'}\n"


def test_run_fills_the_defaults_and_makes_the_folder(tmp_path):
    seen = []
    e = Experiment(
        "toy",
        "a toy",
        lambda out, **kw: seen.append((out, kw)) or [],
        n=7,
        n_counts="toys",
        seed=3,
    )
    assert e.takes == ("n", "seed")
    assert e.run(tmp_path / "a" / "b") == []
    assert (
        seen == [(tmp_path / "a" / "b", {"n": 7, "seed": 3})] and (tmp_path / "a" / "b").is_dir()
    )
    e.run(tmp_path, n=2, extra=1)
    assert seen[-1] == (tmp_path, {"n": 2, "seed": 3, "extra": 1})
    with pytest.raises(ambient.ArgumentError, match="--n must be a positive integer, got 0"):
        e.run(tmp_path, n=0)


def test_an_experiment_is_checked_at_construction():
    def write(out):
        return []

    with pytest.raises(ambient.ArgumentError, match="default n must be a positive integer"):
        Experiment("x", "d", write, n=0, n_counts="runs")
    with pytest.raises(ambient.ArgumentError, match="give n_counts"):
        Experiment("x", "d", write, n=10)
    with pytest.raises(ambient.ArgumentError, match="give n_counts"):
        Experiment("x", "d", write, n_counts="runs")


def test_the_registry_is_read_only_and_a_lookup_names_the_choices():
    with pytest.raises(TypeError):
        EXPERIMENTS["x"] = EXPERIMENTS["drift"]  # type: ignore[index]
    assert experiment("drift") is EXPERIMENTS["drift"]
    with pytest.raises(ambient.UnknownKeyError, match="Unknown experiment 'bogus'.*'drift'"):
        experiment("bogus")


def test_the_reproduce_command_imports_only_the_experiments_namespace():
    path = pathlib.Path(ambient.__file__).parent / "cli" / "reproduce.py"
    public = set(dir(ambient.experiments))
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.level or node.module.startswith("ambient")):
            assert (node.level, node.module) == (2, "experiments"), ast.unparse(node)
            assert {a.name for a in node.names} <= public, ast.unparse(node)
        elif isinstance(node, ast.Import):
            assert not any(a.name.startswith("ambient") for a in node.names), ast.unparse(node)
