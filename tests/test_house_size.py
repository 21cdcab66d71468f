"""The house rule a reader checks by eye, checked by machine (beside test_house.py, which holds
the import-circle checks): no function over 60 lines."""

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
