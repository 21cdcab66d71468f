"""One error vocabulary (issue 15.5, 16.6): every exception that ambient raises is an
``AmbientError`` and every warning an ``AmbientWarning``, checked statically on the source of
every module, and the validators of ``ambient._validate`` refuse what they should."""

from __future__ import annotations

import ast
import builtins
import inspect
import pathlib
import warnings

import numpy as np
import pytest

import ambient
from ambient import _errors, _validate

ROOT = pathlib.Path(ambient.__file__).parent
SOURCES = sorted(ROOT.rglob("*.py"))
BUILTIN_EXCEPTIONS = {
    name
    for name, obj in vars(builtins).items()
    if isinstance(obj, type) and issubclass(obj, BaseException)
}
AMBIENT_WARNINGS = {
    name
    for name, obj in vars(_errors).items()
    if isinstance(obj, type) and issubclass(obj, ambient.AmbientWarning)
}


def _raised_name(node: ast.Raise) -> str | None:
    exc = node.exc
    if isinstance(exc, ast.Call):
        exc = exc.func
    if isinstance(exc, ast.Name):
        return exc.id
    if isinstance(exc, ast.Attribute) and isinstance(exc.value, ast.Name):
        if exc.value.id == "builtins":
            return exc.attr
    return None


def _builtin_raises(tree: ast.AST) -> list[tuple[int, str]]:
    return [
        (node.lineno, name)
        for node in ast.walk(tree)
        if isinstance(node, ast.Raise)
        and node.exc is not None
        and (name := _raised_name(node)) in BUILTIN_EXCEPTIONS
    ]


def _is_warn(call: ast.Call) -> bool:
    f = call.func
    return (isinstance(f, ast.Attribute) and f.attr == "warn") or (
        isinstance(f, ast.Name) and f.id == "warn"
    )


def _bad_warnings(tree: ast.AST) -> list[int]:
    bad = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and _is_warn(node)):
            continue
        category = node.args[1] if len(node.args) > 1 else None
        for kw in node.keywords:
            if kw.arg == "category":
                category = kw.value
        name = getattr(category, "id", getattr(category, "attr", None))
        if name not in AMBIENT_WARNINGS:
            bad.append(node.lineno)
    return bad


def test_the_walk_sees_the_package():
    assert len(SOURCES) > 40
    assert {"ValueError", "TypeError", "KeyError", "RuntimeError", "OSError"} <= BUILTIN_EXCEPTIONS
    assert {"AmbientWarning", "FastPathWarning"} <= AMBIENT_WARNINGS


def test_the_checks_catch_what_they_look_for():
    # The walkers themselves, on planted source: each kind of offence is found, and the
    # allowed forms pass.
    planted = ast.parse(
        "def f(x):\n"
        "    if x:\n"
        "        raise ValueError('a')\n"
        "    raise builtins.KeyError\n"
        "def g():\n"
        "    try:\n"
        "        pass\n"
        "    except Exception as e:\n"
        "        raise ArgumentError('b') from e\n"
        "    raise\n"
    )
    assert sorted(_builtin_raises(planted)) == [(3, "ValueError"), (4, "KeyError")]
    warns = ast.parse(
        "warnings.warn('a')\n"
        "warnings.warn('b', RuntimeWarning)\n"
        "warnings.warn('c', AmbientWarning)\n"
        "warnings.warn('d', category=FastPathWarning, stacklevel=2)\n"
        "warn('e', UserWarning)\n"
    )
    assert _bad_warnings(warns) == [1, 2, 5]


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_builtin_exception_is_raised(path):
    found = _builtin_raises(ast.parse(path.read_text()))
    assert not found, (
        f"{path.relative_to(ROOT)} raises builtin exceptions at {found}; raise an AmbientError "
        "subclass (ArgumentError, ArgumentTypeError, ... keep ValueError/TypeError as mixins)."
    )


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_warning_is_an_ambient_warning(path):
    bad = _bad_warnings(ast.parse(path.read_text()))
    assert not bad, f"{path.relative_to(ROOT)}: warnings.warn without an AmbientWarning at {bad}"


def test_every_error_class_is_exported_and_derives_from_the_base():
    classes = [
        obj
        for obj in vars(_errors).values()
        if inspect.isclass(obj) and obj.__module__ == _errors.__name__
    ]
    assert len(classes) >= 20
    for cls in classes:
        assert issubclass(cls, ambient.AmbientError | ambient.AmbientWarning), cls
        assert getattr(ambient, cls.__name__) is cls


def test_mixins_keep_old_except_clauses_working():
    # Code that caught the builtin class before still catches the new one.
    assert issubclass(ambient.UnknownKeyError, KeyError)
    assert issubclass(ambient.UnknownKeyError, ValueError)
    assert issubclass(ambient.SweepNotFoundError, FileNotFoundError)
    assert issubclass(ambient.SweepNotFoundError, ambient.SweepFileError)
    assert issubclass(ambient.FileAccessError, OSError)
    assert issubclass(ambient.MissingDependencyError, ImportError)
    assert issubclass(ambient.PolePlacementError, ambient.ArgumentError)
    assert issubclass(ambient.FastPathWarning, RuntimeWarning)
    # A KeyError subclass would quote its message; this one reads as written.
    assert str(ambient.UnknownKeyError("No component 'v'")) == "No component 'v'"


def test_layout_and_trajectory_lookups_raise_unknown_key():
    layout = ambient.rigid_body.LAYOUT
    with pytest.raises(ambient.UnknownKeyError, match=r"No component 'v'; the state has"):
        layout.component("v")
    with pytest.raises(ambient.UnknownKeyError, match=r"No component 'x'"):
        layout.slice("x")


# -- the one module of validators ---------------------------------------------------------


@pytest.mark.parametrize("value", [True, False, np.True_])
def test_booleans_are_not_numbers(value):
    with pytest.raises(ambient.ArgumentTypeError, match="must be"):
        _validate.positive_number("mass", value)
    with pytest.raises(ambient.ArgumentTypeError, match="must be"):
        _validate.positive_int("n", value)
    with pytest.raises(ambient.ArgumentTypeError, match="must be"):
        _validate.finite_number("x", value)
    with pytest.raises(ambient.ArgumentTypeError, match="must be"):
        _validate.random_key(value)


def test_counts_and_positive_numbers():
    assert _validate.positive_int("n", 3) == 3
    assert _validate.positive_int("n", 1e3) == 1000
    assert _validate.positive_int("t", 0, least=0) == 0
    for bad in (0, -1, 2.5):
        with pytest.raises(ambient.ArgumentError, match="n must be a positive integer"):
            _validate.positive_int("n", bad)
    for bad in ("3", None, [1]):
        with pytest.raises(ambient.ArgumentTypeError, match="n must be a positive integer"):
            _validate.positive_int("n", bad)
    assert _validate.positive_number("m", 2) == 2.0
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ambient.ArgumentError, match=r"m must be a positive number"):
            _validate.positive_number("m", bad)
    with pytest.raises(ambient.GainConditionError, match="k must be a positive number"):
        _validate.positive_number("k", -1.0, error=ambient.GainConditionError)
    with pytest.raises(ambient.ArgumentTypeError, match="complex"):
        _validate.positive_number("m", 1 + 1j)


@pytest.mark.parametrize("value", [float("nan"), 0.0, -1e-6, float("inf")])
def test_tolerances_are_finite_and_positive(value):
    with pytest.raises(ambient.ArgumentError, match=r"tol must be a finite positive tolerance"):
        _validate.tolerance("tol", value)


def test_flags_are_booleans():
    assert _validate.check_bool("history", np.True_) is True
    assert _validate.check_optional_bool("fast", None) is None
    for bad in ("yes", 1, 0.0, None):
        with pytest.raises(ambient.ArgumentTypeError, match="history must be True or False"):
            _validate.check_bool("history", bad)
    for bad in ("yes", 1):
        with pytest.raises(ambient.ArgumentTypeError, match="fast must be True, False or None"):
            _validate.check_optional_bool("fast", bad)


def test_choices_and_lookups():
    assert _validate.check_choice("mode", "blend", ("nearest", "blend")) == "blend"
    for bad in ("Blend", None, ["blend"]):
        with pytest.raises(ambient.ArgumentError, match=r"mode must be one of \['nearest'"):
            _validate.check_choice("mode", bad, ("nearest", "blend"))
    # True == 1, but a flag is not a number.
    with pytest.raises(ambient.ArgumentError, match="case must be one of"):
        _validate.check_choice("case", True, (1, 2))
    assert _validate.lookup("metric", {"a": 1}, "a") == 1
    with pytest.raises(ambient.UnknownKeyError, match=r"Unknown metric 'b'; choose from \['a'\]"):
        _validate.lookup("metric", {"a": 1}, "b")
    with pytest.raises(KeyError):  # still a KeyError
        _validate.lookup("metric", {"a": 1}, ["unhashable"])


def test_the_one_spd_check():
    eye = np.eye(2)
    np.testing.assert_array_equal(_validate.check_symmetric_positive_definite("S", eye), [1, 1])
    with pytest.raises(ambient.GainConditionError, match=r"S must be symmetric; max \|S - S\^T"):
        _validate.check_symmetric_positive_definite("S", np.array([[1.0, 1.0], [0.0, 1.0]]))
    with pytest.raises(
        ambient.GainConditionError, match=r"S must be positive definite.*\[-1, 1\]"
    ):
        _validate.check_symmetric_positive_definite("S", np.diag([1.0, -1.0]))
    # semi-definite: 0 passes, -1 does not
    _validate.check_symmetric_positive_definite("Q", np.diag([0.0, 1.0]), semidefinite=True)
    with pytest.raises(ambient.GainConditionError, match="Q must be positive semi-definite"):
        _validate.check_symmetric_positive_definite("Q", np.diag([-1.0, 1.0]), semidefinite=True)
    with pytest.raises(ambient.GainConditionError, match=r"eigenvalues > 0.5; .*\[0.25, 1\]"):
        _validate.check_symmetric_positive_definite("M", np.diag([0.25, 1.0]), above=0.5)
    with pytest.raises(ambient.ArgumentError, match="NaN must be symmetric"):
        _validate.check_symmetric_positive_definite(
            "NaN", np.full((2, 2), np.nan), error=ambient.ArgumentError
        )


def test_time_spans_and_grids():
    assert _validate.time_span("t_span", (0, 1)) == (0.0, 1.0)
    for bad in ((1.0, 0.0), (0.0, float("nan")), (0.0, 0.0)):
        with pytest.raises(ambient.ArgumentError, match=r"t_span must be \(t0, t1\) with t0 < t1"):
            _validate.time_span("t_span", bad)
    with pytest.raises(ambient.ArgumentTypeError, match=r"t_span must be a pair"):
        _validate.time_span("t_span", 3.0)
    np.testing.assert_array_equal(_validate.time_grid("ts", [0, 1, 2]), [0.0, 1.0, 2.0])
    with pytest.raises(ambient.ShapeError, match=r"at least 2 times, got shape \(0,\)"):
        _validate.time_grid("ts", np.zeros(0))
    with pytest.raises(ambient.ShapeError, match=r"at least 2 times, got shape \(1,\)"):
        _validate.time_grid("ts", [0.0])
    with pytest.raises(ambient.ArgumentError, match=r"ts\[2\] = 0.5 <= ts\[1\] = 1.0"):
        _validate.time_grid("ts", [0.0, 1.0, 0.5])
    with pytest.raises(ambient.NonFiniteError, match="ts must be finite"):
        _validate.time_grid("ts", [0.0, np.nan])


def test_fast_path_warning_is_an_ambient_warning():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ambient.enable_multi_output_fusion()  # JAX is running by now: it warns
    relevant = [w for w in caught if "too late" in str(w.message)]
    if relevant:  # the variable may already be set in this environment
        assert issubclass(relevant[0].category, ambient.FastPathWarning)
        assert issubclass(relevant[0].category, ambient.AmbientWarning)
