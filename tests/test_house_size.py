"""The house rules a reader checks by eye, checked by machine (beside test_house.py): short
functions, and no import circle counting the imports made inside functions too."""

from __future__ import annotations

import ast
import pathlib

import ambient

ROOT = pathlib.Path(ambient.__file__).parent
MAX_LINES = 60


def _code_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of a function from ``def`` to its end, its docstring not counted."""
    lines = fn.end_lineno - fn.lineno + 1  # type: ignore[operator]
    first = fn.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        if isinstance(first.value.value, str):
            lines -= first.end_lineno - first.lineno + 1  # type: ignore[operator]
    return lines


def _functions(tree: ast.AST, prefix: str = ""):
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield f"{prefix}{node.name}", node
            yield from _functions(node, f"{prefix}{node.name}.")


def _long_functions() -> dict[str, int]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        for name, fn in _functions(ast.parse(path.read_text())):
            n = _code_lines(fn)
            if n > MAX_LINES:
                out[f"{path.relative_to(ROOT).as_posix()}:{name}"] = n
    return out


def test_no_function_is_over_60_lines():
    assert _long_functions() == {}


def test_the_line_count_sees_a_long_function():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    fn = ast.parse(f'def f():\n    """Doc.\n\n    More."""\n{body}\n').body[0]
    assert isinstance(fn, ast.FunctionDef) and _code_lines(fn) == MAX_LINES + 1


def _module(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module(p): p for p in ROOT.rglob("*.py")}


def _imports(path: pathlib.Path) -> set[str]:
    """Every ``ambient`` module ``path`` imports, at the top or inside a function (not in an
    ``if TYPE_CHECKING:`` block, which never runs)."""
    name = _module(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    skip = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for n in ast.walk(node)
    }
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("ambient"):
                if node.module is None:
                    out.update(f"{mod}.{a.name}" for a in node.names)
                else:
                    out.add(mod)
                    out.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("ambient"))
    return {m for m in out if m in MODULES}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found, state = [], {}

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                found.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_no_import_circle_anywhere_lazy_imports_included():
    # The namespaces (the root and the public model packages) re-export; an import of the
    # root from inside is refused by test_structure, so they are the graph's sources only.
    namespaces = {"ambient", "ambient.rigid_body", "ambient.quadrotor",
                  "ambient.spherical_pendulum", "ambient.experiments", "ambient.__main__"}  # fmt: skip
    graph = {
        name: {m for m in _imports(path) if m not in namespaces} - {name}
        for name, path in MODULES.items()
    }
    assert _cycles(graph) == []


def test_the_circle_search_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c", "a"]]
