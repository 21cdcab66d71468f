"""The rooms of the house: generic code names no model and asks a model only what the contract
declares, nothing imports in a circle or reaches the package root, every model has one import
path, the contract's classes are abstract or final, and no private name crosses a module.

The model-specific names are not listed by hand: they are read from the models themselves (the
metrics they declare, the classes their packages export), so a new metric or model is covered.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pathlib
import pkgutil
import re
import types

import jax.numpy as jnp
import pytest

import ambient
import ambient.experiments
import ambient.plot

ROOT = pathlib.Path(ambient.__file__).parent
MODELS = ("rigid_body", "quadrotor", "spherical_pendulum")
GENERIC_ROOMS = ("_core", "_design", "_simulation", "_batch", "_tune", "_estimation")


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in ROOT.rglob("*.py")}
GENERIC = sorted(
    name
    for name in MODULES
    if name == "ambient.plot" or name.split(".")[1:2] and name.split(".")[1] in GENERIC_ROOMS
)


def _model_metric_names() -> set[str]:
    # What the models declare, minus the contract's standard names.
    rb, quad = ambient.rigid_body, ambient.quadrotor
    names = set(rb.RigidBody().metrics(jnp.zeros(12), jnp.zeros(12)))
    q, x = quad.Quadrotor(), quad.hover_state()
    names |= set(q.metrics(x, x)) | set(q.input_metrics(x, q.hover_input()))
    sp = ambient.spherical_pendulum.system()
    x = ambient.spherical_pendulum.upright_state()
    names |= set(sp.metrics(x, x))
    return names - {"err", "drift"}


def _model_class_names() -> set[str]:
    out = set()
    for pkg in MODELS:
        module = getattr(ambient, pkg)
        out |= {n for n in dir(module) if isinstance(getattr(module, n), type)}
    return out


METRICS = _model_metric_names()
CLASSES = _model_class_names()
MODEL_WORDS = re.compile(r"rigid[ _-]?bod|quadrotor|pendulum|\blee\b", re.IGNORECASE)


def test_the_lists_read_from_the_models_are_not_empty():
    # Guards the tests below against checking nothing.
    assert {"err_R", "err_Omega", "err_x", "rotor_max"} <= METRICS
    assert {"RigidBody", "Quadrotor", "LeeController", "TorqueRigidBody"} <= CLASSES
    assert "ambient._core.system" in GENERIC and "ambient.plot" in GENERIC


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
    return ids


@pytest.mark.parametrize("name", GENERIC)
def test_generic_modules_name_no_model(name):
    tree = ast.parse(MODULES[name].read_text())
    docs = _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom | ast.Import):
            mods = [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            mods += [a.name for a in node.names]
            for mod in mods:
                parts = set(mod.split("."))
                assert not parts & {*MODELS, "experiments", "cli", "models"}, (
                    f"{name} imports {mod}"
                )
        if isinstance(node, ast.Name | ast.Attribute):
            ident = node.id if isinstance(node, ast.Name) else node.attr
            assert ident not in CLASSES and ident not in MODELS, f"{name} names {ident}"
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            text = node.value
            found = {m for m in METRICS if re.search(rf"(?<![\w]){re.escape(m)}(?![\w])", text)}
            assert not found, f"{name}: the string {text!r} names the metric(s) {found}"
            assert not MODEL_WORDS.search(text), f"{name}: the string {text!r} names a model"


# _estimation's attitude filters still read R as x[:9] (issue 27, item 4): not yet held to it.
PROBED = [n for n in GENERIC if not n.startswith("ambient._estimation")]


@pytest.mark.parametrize("name", PROBED)
def test_generic_code_never_probes_a_model(name):
    # The contract is the only channel: no getattr/hasattr/isinstance on a system, and no
    # rigid-body state sliced by hand.
    for node in ast.walk(ast.parse(MODULES[name].read_text())):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            if node.func.id in ("getattr", "hasattr", "isinstance") and node.args:
                arg = ast.unparse(node.args[0])
                assert "system" not in arg, f"{name}: {ast.unparse(node)}"
        if isinstance(node, ast.Subscript):
            assert ast.unparse(node.slice) not in (":9", "9:"), f"{name}: {ast.unparse(node)}"


# -- no import circle ---------------------------------------------------------------------
def _absolute(node: ast.ImportFrom, package: str) -> str:
    """The absolute module a ``from ... import`` names, read from inside ``package``."""
    if not node.level:
        return node.module or ""
    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(name: str, path: pathlib.Path, *, lazy: bool) -> set[str]:
    """The ``ambient`` modules that importing ``name`` runs (``lazy=False``: its top-level
    statements), or that it may ever import (``lazy=True``: inside functions too; never an
    ``if TYPE_CHECKING:`` block, which does not run)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    skip = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for n in ast.walk(node)
    }
    out: set[str] = set()
    for node in ast.walk(tree) if lazy else tree.body:
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            mod = _absolute(node, package)
            if not mod.startswith("ambient"):
                continue
            subs = {f"{mod}.{a.name}" for a in node.names} & MODULES.keys()
            out |= subs
            # ``from pkg import sub`` runs pkg's __init__ first; at import time a partly
            # initialised package is fine, so only the lazy graph counts it.
            if node.module is not None and (lazy or len(subs) < len(node.names)):
                out.add(mod)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("ambient")}
    return {m if m in MODULES else m.rpartition(".")[0] for m in out} - {name}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found: list[list[str]] = []
    state: dict[str, int] = {}

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if nxt not in graph:
                continue
            if state.get(nxt) == 1:
                found.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_no_import_circle_at_import_time():
    graph = {n: _imports(n, p, lazy=False) for n, p in MODULES.items() if n != "ambient"}
    assert _cycles(graph) == []


def test_no_import_circle_anywhere_lazy_imports_included():
    # The namespaces (the root and the public model packages) re-export; an import of the
    # root from inside is refused above, so they are the graph's sources only.
    namespaces = {"ambient", *(f"ambient.{m}" for m in MODELS), "ambient.experiments",
                  "ambient.__main__"}  # fmt: skip
    graph = {name: _imports(name, path, lazy=True) - namespaces for name, path in MODULES.items()}
    assert _cycles(graph) == []


# The namespaces re-export; nothing else imports the package root, at import time or lazily.
NAMESPACES = {"ambient", "ambient.rigid_body", "ambient.spherical_pendulum", "ambient.__main__"}


@pytest.mark.parametrize("lazy", [False, True], ids=["at import time", "lazy imports too"])
def test_no_module_imports_the_package_root(lazy):
    offenders = [
        name
        for name, path in MODULES.items()
        if name not in NAMESPACES and "ambient" in _imports(name, path, lazy=lazy)
    ]
    assert offenders == []


def test_the_core_imports_no_manifold():
    # _core is the bottom of the house: the contract and the layout know no manifold. A
    # component carries its distance; the manifolds' modules build theirs (so3.component).
    manifolds = ambient.so3.__name__.rpartition(".")[0]
    assert manifolds in MODULES
    offenders = {
        name: sorted(m for m in _imports(name, path, lazy=True) if m.startswith(manifolds))
        for name, path in MODULES.items()
        if name.startswith("ambient._core")
    }
    assert any(name.startswith("ambient._core.") for name in offenders)
    assert {n: m for n, m in offenders.items() if m} == {}


def test_the_circle_search_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_the_import_reader_sees_lazy_and_relative_imports(tmp_path):
    src = "from . import solve\ndef f():\n    from ambient._batch import plan\n"
    path = tmp_path / "mod.py"
    path.write_text(src)
    eager = _imports("ambient._simulation.mod", path, lazy=False)
    assert eager == {"ambient._simulation.solve"}
    lazy = _imports("ambient._simulation.mod", path, lazy=True)
    assert lazy == eager | {"ambient._batch", "ambient._batch.plan"}


# -- one import path per model ----------------------------------------------------------------
def test_every_model_is_a_package_with_no_second_path():
    for pkg in MODELS:
        assert (ROOT / pkg / "__init__.py").is_file(), pkg
        assert not (ROOT / f"{pkg}.py").exists(), f"ambient/{pkg}.py shadows the package"
    assert not (ROOT / "models").exists()
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("ambient.models")


@pytest.mark.parametrize("pkg", MODELS)
def test_a_model_package_has_no_public_submodule(pkg):
    # A model's names have one path, the package's (ambient.rigid_body.RigidBody), and no
    # second one through a public module inside it: every module there is private.
    module = getattr(ambient, pkg)
    found = sorted(m.name for m in pkgutil.iter_modules(module.__path__))
    assert found, pkg
    assert [n for n in found if not n.startswith("_")] == [], f"public modules of ambient.{pkg}"


def test_a_manifold_has_one_public_path():
    # ambient.so3 and ambient.sphere, and no second path through the package that holds
    # them: that package is private. (Read from the folder, not by importing: an editable
    # install of another checkout would answer the import.)
    assert {"so3", "sphere"} <= {n for n in dir(ambient) if not n.startswith("_")}
    holder = ambient.so3.__name__.rpartition(".")[0]
    assert holder.rpartition(".")[2].startswith("_"), holder
    assert ambient.sphere.__name__.rpartition(".")[0] == holder
    top = {m.name for m in pkgutil.iter_modules(ambient.__path__)}
    assert not {n for n in top if "manifold" in n and not n.startswith("_")}


def _public_namespaces() -> dict[str, types.ModuleType]:
    out = {
        "ambient": ambient,
        "ambient.plot": ambient.plot,
        "ambient.experiments": ambient.experiments,
    }
    for name in dir(ambient):
        obj = getattr(ambient, name)
        if isinstance(obj, types.ModuleType) and not name.startswith("_"):
            out[f"ambient.{name}"] = obj
    return out


@pytest.mark.parametrize("pkg", MODELS)
def test_a_models_names_are_exported_by_its_package_only(pkg):
    module = getattr(ambient, pkg)
    own = {
        id(getattr(module, n)): n
        for n in dir(module)
        if not n.startswith("_")
        and (inspect.isclass(getattr(module, n)) or inspect.isfunction(getattr(module, n)))
    }
    assert own
    for n in own.values():
        obj = getattr(module, n)
        assert obj.__module__.startswith(f"ambient.{pkg}._"), (n, obj.__module__)
    for ns_name, ns in _public_namespaces().items():
        if ns_name == f"ambient.{pkg}":
            continue
        again = {own[id(getattr(ns, n))] for n in dir(ns) if id(getattr(ns, n)) in own}
        assert not again, f"{ns_name} re-exports {sorted(again)} of ambient.{pkg}"


def _submodules() -> list[str]:
    # ambient.__main__ runs the program on import: not a library module.
    return [n for n in sorted(MODULES) if n != "ambient.__main__"]


def test_every_submodule_of_the_package_imports():
    # No stale module left behind by a move.
    for name in _submodules():
        importlib.import_module(name)


# -- abstract or final ------------------------------------------------------------------------
def _all_subclasses(cls):
    for sub in cls.__subclasses__():
        yield sub
        yield from _all_subclasses(sub)


def _concrete_members(cls) -> set[str]:
    out = set()
    for name, value in vars(cls).items():
        if name.startswith("__") or not (callable(value) or isinstance(value, property)):
            continue
        fn = value.fget if isinstance(value, property) else value
        if not getattr(fn, "__isabstractmethod__", False):
            out.add(name)
    return out


@pytest.mark.parametrize(
    "base", [ambient.AbstractSystem, ambient.AbstractManifold, ambient.AbstractController]
)
def test_no_subclass_overrides_a_concrete_member(base):
    for name in _submodules():
        importlib.import_module(name)
    subclasses = [c for c in _all_subclasses(base) if c.__module__.startswith("ambient")]
    assert subclasses
    offenders = []
    for sub in subclasses:
        for ancestor in sub.__mro__[1:]:
            if not (isinstance(ancestor, type) and issubclass(ancestor, base)):
                continue
            overridden = _concrete_members(ancestor) & set(vars(sub))
            offenders += [
                f"{sub.__qualname__}.{n} overrides {ancestor.__qualname__}.{n}" for n in overridden
            ]
    assert offenders == []


# -- private names stay in their module -------------------------------------------------------
def test_no_private_name_is_imported_across_modules():
    # A private module (ambient._cache) may be imported; a private name inside one may not.
    offenders = []
    outside = [ROOT.parent.joinpath(d).rglob("*.py") for d in ("tests", "benchmarks")]
    for path in [*ROOT.rglob("*.py"), *(p for files in outside for p in files)]:
        name = _module_name(path) if ROOT in path.parents else path.stem
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            mod = _absolute(node, package)
            if not mod.startswith("ambient"):
                continue
            for alias in node.names:
                private = alias.name.startswith("_") and not alias.name.startswith("__")
                if private and f"{mod}.{alias.name}" not in MODULES:
                    offenders.append(f"{path.relative_to(ROOT.parent)}: {mod}.{alias.name}")
    assert offenders == []


def test_benchmarks_use_no_private_helper_of_the_library():
    # A benchmark measures what users call: E._helper of an imported ambient module is not.
    offenders = []
    for path in ROOT.parent.joinpath("benchmarks").rglob("*.py"):
        tree = ast.parse(path.read_text())
        aliases: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ambient"):
                aliases |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.Import):
                aliases |= {a.asname or a.name for a in node.names if a.name.startswith("ambient")}
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                private = node.attr.startswith("_") and not node.attr.startswith("__")
                if private and node.value.id in aliases:
                    offenders.append(f"{path.name}: {ast.unparse(node)}")
    assert offenders == []
