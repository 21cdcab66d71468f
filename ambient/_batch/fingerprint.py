"""The resume fingerprint of a sweep: a stable digest (the same in every process) of a system,
a controller or any value, covering what ``FINGERPRINT_SCOPE`` says, with notes on the parts
it cannot see into."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import types

import jax
import numpy as np

#: What the resume fingerprint of a system or controller covers, recorded in the manifest.
FINGERPRINT_SCOPE = (
    "array values, numbers, strings and structure of the system and controller (static "
    "fields included); for every function reached (fields, closures, methods of classes "
    "defined outside ambient, jax, numpy, equinox and diffrax): its code, constants, "
    "defaults, closed-over values and the module globals it names, followed into functions, "
    "numbers, strings, arrays, tuples, lists and dicts. Not covered: attributes of imported "
    "modules (physics.G), the state of other objects, files and environment variables; give "
    "those as metadata= so a change is noticed on resume."
)


def digest(arr) -> str:
    arr = np.ascontiguousarray(np.asarray(arr))
    h = hashlib.sha256(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.tobytes())
    return h.hexdigest()[:16]


def fingerprint(obj, notes: list[str] | None = None, where: str = "") -> str:
    """A stable digest (the same in every process) of a system, a controller or any value:
    see ``FINGERPRINT_SCOPE`` for what it covers. Parts it cannot see into are appended
    to ``notes`` as ``"where: why"``."""
    h = hashlib.sha256()
    _Feeder(h, notes if notes is not None else [], where or type(obj).__name__).feed(obj, 0)
    return h.hexdigest()[:16]


# Classes from these packages are fingerprinted by name: their code is the library's.
_LIBRARIES = ("ambient", "jax", "jaxlib", "numpy", "equinox", "diffrax", "builtins", "lineax",
              "optimistix", "functools", "collections", "typing", "abc")  # fmt: skip


def _is_library(module: str | None) -> bool:
    return (module or "").split(".")[0] in _LIBRARIES


class _Feeder:
    def __init__(self, h, notes: list[str], root: str):
        self.h, self.notes, self.root = h, notes, root
        self.seen: set[int] = set()

    def put(self, *parts) -> None:
        for p in parts:
            self.h.update(str(p).encode())
            self.h.update(b"\x00")

    def feed(self, obj, depth: int, where: str = "") -> None:
        where = where or self.root
        if depth > 30:
            self.put("<deep>")
            return
        if obj is None or isinstance(obj, bool | int | float | complex | str | bytes):
            self.put(type(obj).__name__, repr(obj))
            return
        if isinstance(obj, np.ndarray | jax.Array | np.generic):
            self.put("array", digest(obj))
            return
        if isinstance(obj, types.ModuleType):
            self.put("module", obj.__name__)
            return
        if isinstance(obj, types.BuiltinFunctionType | np.ufunc):
            self.put("builtin", getattr(obj, "__module__", ""), getattr(obj, "__name__", ""))
            return
        if id(obj) in self.seen:
            self.put("<seen>", type(obj).__qualname__)
            return
        self.seen.add(id(obj))
        if isinstance(obj, types.FunctionType):
            self._function(obj, depth, where)
        elif isinstance(obj, types.MethodType):
            self.feed(obj.__func__, depth + 1, where)
            self.feed(obj.__self__, depth + 1, where)
        elif isinstance(obj, functools.partial | jax.tree_util.Partial):
            self.put("partial")
            self.feed(obj.func, depth + 1, where)
            self.feed(tuple(obj.args), depth + 1, where)
            self.feed(dict(obj.keywords), depth + 1, where)
        elif isinstance(obj, type):
            self._type(obj, depth, where)
        elif isinstance(obj, dict):
            self.put("dict", len(obj))
            for k in sorted(obj, key=repr):
                self.put(repr(k))
                self.feed(obj[k], depth + 1, f"{where}[{k!r}]")
        elif isinstance(obj, list | tuple):
            self.put(type(obj).__name__, len(obj))
            for i, v in enumerate(obj):
                self.feed(v, depth + 1, f"{where}[{i}]")
        elif dataclasses.is_dataclass(obj):  # equinox modules, layouts, ...
            self._type(type(obj), depth, where)
            for f in dataclasses.fields(obj):
                self.put(f.name)
                self.feed(getattr(obj, f.name, None), depth + 1, f"{where}.{f.name}")
        elif hasattr(obj, "__wrapped__"):  # jax.jit and functools.wraps wrappers
            self.put("wrapped")
            self.feed(obj.__wrapped__, depth + 1, where)
        else:
            leaves, treedef = jax.tree_util.tree_flatten(obj)
            if len(leaves) == 1 and leaves[0] is obj:  # opaque: only its type is known
                self._type(type(obj), depth, where)
                self.notes.append(f"{where}: a {type(obj).__qualname__} (only its type)")
            else:
                self.put("pytree", type(obj).__qualname__, len(leaves))
                for i, leaf in enumerate(leaves):
                    self.feed(leaf, depth + 1, f"{where}<{i}>")

    def _type(self, cls: type, depth: int, where: str) -> None:
        self.put("type", cls.__module__, cls.__qualname__)
        if _is_library(cls.__module__):
            return
        for klass in cls.__mro__:  # the user's classes: their methods' code
            if _is_library(klass.__module__):
                continue
            for name in sorted(vars(klass)):
                value = vars(klass)[name]
                fn = getattr(value, "fget", None) or getattr(value, "__func__", None) or value
                if isinstance(fn, types.FunctionType):
                    self.put(name)
                    self.feed(fn, depth + 1, f"{where}.{name}")

    def _function(self, fn: types.FunctionType, depth: int, where: str) -> None:
        code = fn.__code__
        self.put("fn", fn.__module__, fn.__qualname__)
        self._code(code)
        self.feed(fn.__defaults__, depth + 1, where)
        self.feed(fn.__kwdefaults__, depth + 1, where)
        for cell in fn.__closure__ or ():
            try:
                value = cell.cell_contents
            except ValueError:  # an empty cell
                continue
            self.feed(value, depth + 1, where)
        if _is_library(fn.__module__):
            return  # the library's own functions: code and closures suffice
        g = fn.__globals__
        for name in sorted(_global_names(code)):
            if name in g:
                self.put("global", name)
                self.feed(g[name], depth + 1, f"{where} (global {name})")

    def _code(self, code: types.CodeType) -> None:
        self.put(code.co_code.hex(), code.co_names)
        for const in code.co_consts:
            if isinstance(const, types.CodeType):
                self._code(const)
            else:
                self.put(repr(const))


def _global_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names
