"""The package's shape: the data path reads one way, no module imports the package root, and
no generic module asks a model what the system contract does not declare."""

from __future__ import annotations

import ast
import pathlib

import pytest

import ambient

ROOT = pathlib.Path(ambient.__file__).parent
# Modules whose job is to re-export: the root and the public namespaces.
NAMESPACES = {"ambient", "ambient.rigid_body", "ambient.spherical_pendulum", "ambient.__main__"}


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _top_level_imports(path: pathlib.Path) -> set[str]:
    """Modules imported when ``path`` is imported (not lazy imports inside functions, not
    ``TYPE_CHECKING`` blocks)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.If):  # `if TYPE_CHECKING:` imports nothing at run time
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("ambient"):
                continue
            if node.module is None:  # `from . import x`: x is a module
                out.update(f"{mod}.{a.name}" for a in node.names)
            else:
                out.add(mod)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("ambient"))
    return out


MODULES = {_module_name(p): p for p in ROOT.rglob("*.py")}


def _resolve(mod: str) -> str:
    # `from .manifolds import so3` names the package; `ambient.manifolds.so3` is a module.
    return mod if mod in MODULES else mod.rpartition(".")[0]


def test_no_module_imports_the_package_root():
    offenders = [
        name
        for name, path in MODULES.items()
        if name not in NAMESPACES and "ambient" in {_resolve(m) for m in _top_level_imports(path)}
    ]
    assert offenders == []


def test_lazy_imports_do_not_reach_the_root_either():
    offenders = []
    for name, path in MODULES.items():
        if name in NAMESPACES:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level and node.module is None:
                depth = name.count(".") + (1 if path.name == "__init__.py" else 0)
                if node.level > depth:
                    offenders.append(name)
    assert offenders == []


def test_no_import_cycles():
    graph = {
        name: {_resolve(m) for m in _top_level_imports(path)} - {name}
        for name, path in MODULES.items()
    }
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(node, stack):
        state[node] = 1
        for nxt in graph.get(node, ()):
            if nxt in NAMESPACES or nxt not in graph:
                continue
            if state.get(nxt) == 1:
                cycle.extend(stack[stack.index(nxt) :] + [nxt] if nxt in stack else [nxt])
                return
            if nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for node in graph:
        if node not in state and node not in NAMESPACES:
            visit(node, [node])
    assert cycle == []


GENERIC = [
    name
    for name in MODULES
    if name.split(".")[1:2]
    and name.split(".")[1] in ("_design", "_simulation", "_batch", "_tune")
    or name == "ambient.plot"
]
MODEL_NAMES = {"RigidBody", "TorqueRigidBody", "AbstractRigidBody", "ConstrainedSystem"}


@pytest.mark.parametrize("name", sorted(GENERIC))
def test_generic_code_never_probes_a_model(name):
    # The contract is the only channel: no getattr/hasattr/isinstance on a system, no model
    # class named in code, no model module imported.
    tree = ast.parse(MODULES[name].read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            if node.func.id in ("getattr", "hasattr", "isinstance") and node.args:
                arg = ast.unparse(node.args[0])
                assert "system" not in arg, f"{name}: {ast.unparse(node)}"
        if isinstance(node, ast.Name):
            assert node.id not in MODEL_NAMES, f"{name} names {node.id}"
        if isinstance(node, ast.ImportFrom) and node.module:
            assert "models" not in node.module, f"{name} imports {node.module}"
        if isinstance(node, ast.Subscript):  # slicing a rigid-body state by hand
            assert ast.unparse(node.slice) not in (":9", "9:"), f"{name}: {ast.unparse(node)}"
