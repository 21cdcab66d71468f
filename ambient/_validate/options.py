"""Options: types, booleans, choices among names, dictionary keys and optional packages."""

from __future__ import annotations

import importlib
import types

import numpy as np

from .._errors import ArgumentError, ArgumentTypeError, MissingDependencyError, UnknownKeyError
from .arrays import describe


def require(module: str, extra: str, *, by: str, name: str | None = None) -> types.ModuleType:
    """The optional dependency ``module``, imported now (``"ahrs"``, ``"dask.distributed"``).

    **Arguments:** ``extra``, the extra of ``ambient-control`` that installs it; ``by``, what
    needs it, for the message (``"ambient.interop.ahrs"``); ``name``, how the message names
    the package (default ``module``).

    **Raises:** [``MissingDependencyError``][ambient.MissingDependencyError] (an
    ``ImportError``) naming the extra to install, when it cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingDependencyError(
            f'{by} needs {name or module}: pip install "ambient-control[{extra}]".'
        ) from e


def check_instance(name: str, value, kind: type, *, hint: str = ""):
    """``value`` if it is a ``kind`` (a contract's base class, never a model's type); an
    [``ArgumentTypeError``][ambient.ArgumentTypeError] naming ``name`` otherwise."""
    if not isinstance(value, kind):
        extra = f" {hint}" if hint else ""
        raise ArgumentTypeError(
            f"{name} must be an ambient.{kind.__name__}, got {describe(value)}.{extra}"
        )
    return value


def check_bool(name: str, value) -> bool:
    """``value`` if it is a ``bool`` (or a NumPy bool); an
    [``ArgumentTypeError``][ambient.ArgumentTypeError] otherwise, so ``"yes"`` or ``1`` is not
    read as true."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ArgumentTypeError(f"{name} must be True or False, got {describe(value)}.")


def check_optional_bool(name: str, value) -> bool | None:
    """``None`` or [``check_bool``][]."""
    if value is None:
        return None
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ArgumentTypeError(f"{name} must be True, False or None, got {describe(value)}.")


def check_choice(name: str, value, choices, *, hint: str = ""):
    """``value`` if it is one of ``choices``; [``ArgumentError``][ambient.ArgumentError] listing
    them otherwise."""
    choices = list(choices)
    try:
        ok = value in choices
    except TypeError:  # an unhashable value among hashable choices
        ok = False
    if isinstance(value, bool | np.bool_) and not any(isinstance(c, bool) for c in choices):
        ok = False  # True == 1: a flag is not a number
    if not ok:
        extra = f" {hint}" if hint else ""
        raise ArgumentError(f"{name} must be one of {choices}, got {value!r}.{extra}")
    return value


def lookup(what: str, mapping, key, *, hint: str = ""):
    """``mapping[key]``; an [``UnknownKeyError``][ambient.UnknownKeyError] (also a ``KeyError``)
    naming ``what`` and the known keys otherwise."""
    try:
        return mapping[key]
    except (KeyError, TypeError):
        extra = f" {hint}" if hint else ""
        raise UnknownKeyError(
            f"Unknown {what} {key!r}; choose from {list(mapping)}.{extra}"
        ) from None
