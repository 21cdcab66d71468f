"""The fast batch path: the per-trajectory closed loop with every small array held as scalars.

Under ``jax.vmap`` a 3x3 matrix product of one trajectory becomes a batched ``dot_general``,
which XLA:CPU runs as many tiny matrix products outside any fusion, and a state of shape
``(n,)`` becomes an ``(N, n)`` array whose components are strided columns. Both cost several
times the arithmetic. ``scalarize`` removes them without a second batched code path: it
re-traces the user's single-trajectory function (its jaxpr) with every array replaced by a
NumPy object array of JAX scalars, so a matrix product becomes explicit sums of products and
``jax.vmap`` of the result emits one ``(N,)`` operation per scalar operation.
``scalarized_term`` then carries the solver state as a tuple of per-component scalars (one
``(N,)`` row each under ``vmap``); the solve core (``solve.py``) integrates it.

Every primitive is re-emitted with its own ``bind`` on scalars, so values are those of the
original function up to the order of the sums of a matrix product (products with a
structural zero, such as the zeros of ``hat(Omega)``, are dropped, as a sparse product does;
a non-finite state still propagates through the remaining terms and is flagged). Primitives
without a scalar rule (``lu``, ``custom_linear_solve``, ``custom_jvp_call``, loops, ...) and arrays
larger than ``MAX_SCALARIZED_SIZE`` elements raise
``Unsupported``; the solve core then warns once and runs the standard path instead, so the
result is never wrong.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import diffrax
import jax
import jax.extend as jex
import jax.numpy as jnp
import numpy as np
from jax import lax

from .._errors import FastPathWarning

#: XLA:CPU options of the fast path's compilations (per compilation, not process-wide).
#: Fast math lets LLVM contract multiply-adds and reassociate; NaN, infinity and division are
#: honoured, so ``isfinite`` still flags diverged rows.
FAST_COMPILER_OPTIONS = {
    "xla_cpu_enable_fast_math": True,
    "xla_cpu_fast_math_honor_nans": True,
    "xla_cpu_fast_math_honor_infs": True,
    "xla_cpu_fast_math_honor_division": True,
    "xla_cpu_fast_math_honor_functions": True,
    "xla_cpu_prefer_vector_width": 512,
}


_FUSION = "xla_cpu_use_multi_output_fusion"


def enable_multi_output_fusion(*, quiet: bool = False) -> bool:
    """Opt this whole process in to XLA:CPU's multi-output fusion (about 2x on the fast
    batch path here, and compilation 3-4x quicker).

    XLA fuses the per-component kernels of the scalarized closed loop into kernels with
    several outputs, so shared subexpressions (``R^T R``, ...) are computed once per step.
    This jaxlib exposes the option only process-wide, through the environment variable
    ``XLA_FLAGS=--xla_backend_extra_options=xla_cpu_use_multi_output_fusion``, read once when
    JAX starts its CPU backend. It then applies to *every* JAX computation of the process, and
    it is not a documented XLA option, so ambient never sets it on its own: call this
    function (or set the variable yourself) before the first JAX computation. The ``ambient``
    command sets it for its own process (``AMBIENT_XLA_FUSION=0`` turns that off).

    **Returns:** ``True`` if the option is (or will be) in effect; ``False`` if JAX's backend
    is already running without it (then it warns, unless ``quiet``).
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if _FUSION in flags:
        return True
    if _backend_started():
        if not quiet:
            warnings.warn(
                "enable_multi_output_fusion() came too late: JAX's CPU backend is already "
                "running. Call it before the first JAX computation, or start Python with "
                f"XLA_FLAGS=--xla_backend_extra_options={_FUSION}.",
                FastPathWarning,
                stacklevel=2,
            )
        return False
    key = "--xla_backend_extra_options="
    if key in flags:  # one comma-separated list of extra options
        flags = flags.replace(key, f"{key}{_FUSION},", 1)
    else:
        flags = f"{flags} {key}{_FUSION}".strip()
    os.environ["XLA_FLAGS"] = flags
    return True


def multi_output_fusion_enabled() -> bool:
    """Whether this process asked XLA for multi-output fusion (``XLA_FLAGS``)."""
    return _FUSION in os.environ.get("XLA_FLAGS", "")


#: The JAX release whose internals ``_backend_started`` reads (no public JAX API says whether
#: the backend has started); tests/test_fast.py fails when the installed JAX differs in that.
PROBED_JAX = "0.10.2"


def _backend_started() -> bool:
    """Whether JAX's backends are running: the one read of a JAX internal
    (``jax._src.xla_bridge.backends_are_initialized``, JAX ``PROBED_JAX``), guarded: a JAX
    without it counts as started, so ``enable_multi_output_fusion`` warns and changes nothing."""
    try:
        from jax._src import xla_bridge

        probe = xla_bridge.backends_are_initialized
    except (ImportError, AttributeError):  # pragma: no cover - another JAX
        return True
    return bool(probe())


class Unsupported(Exception):
    """A primitive of the traced function has no scalar rule here (internal)."""


# -- values: NumPy object arrays whose elements are JAX scalars (concrete or traced) -----------


def _is_const(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _const(value, dtype) -> jax.Array:
    """A concrete scalar, even inside a trace (so that constants fold)."""
    with jax.ensure_compile_time_eval():
        return jnp.asarray(np.asarray(value, dtype=dtype))


def _is_zero(x) -> bool:
    if not _is_const(x):
        return False
    a = np.asarray(x)
    return a.dtype != bool and bool(a == 0)


def _is_one(x) -> bool:
    if not _is_const(x):
        return False
    a = np.asarray(x)
    return a.dtype != bool and bool(a == 1)


def _obj(shape) -> np.ndarray:
    return np.empty(shape, dtype=object)


def explode(a) -> np.ndarray:
    """An array (concrete or traced) as an object array of its scalar elements."""
    shape = np.shape(a)
    out = _obj(shape)
    if _is_const(a):
        arr = np.asarray(a)
        for idx in np.ndindex(*shape):
            out[idx] = _const(arr[idx], arr.dtype)
    else:
        for idx in np.ndindex(*shape):
            out[idx] = a[idx]
    return out


def implode(v: np.ndarray, aval) -> jax.Array:
    """The object array ``v`` back as one array of ``aval``'s shape and dtype."""
    if v.ndim == 0:
        return jnp.asarray(v[()], dtype=aval.dtype)
    flat = [jnp.asarray(e, dtype=aval.dtype) for e in v.reshape(-1)]
    return jnp.stack(flat).reshape(v.shape) if flat else jnp.zeros(v.shape, aval.dtype)


def _map(fn, *arrays) -> np.ndarray:
    arrays = np.broadcast_arrays(*[np.asarray(a, dtype=object) for a in arrays])
    out = _obj(arrays[0].shape)
    for idx in np.ndindex(*out.shape):
        out[idx] = fn(*(a[idx] for a in arrays))
    return out


# -- rules --------------------------------------------------------------------------------

_ELEMENTWISE = {
    "neg", "sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "asinh",
    "acosh", "atanh", "exp", "exp2", "log", "log1p", "expm1", "sqrt", "rsqrt", "cbrt",
    "logistic", "abs", "sign", "floor", "ceil", "round", "is_finite", "not", "square",
    "integer_pow", "pow", "atan2", "rem", "max", "min", "nextafter", "div",
    "eq", "ne", "lt", "le", "gt", "ge", "and", "or", "xor", "select_n", "clamp",
    "convert_element_type", "stop_gradient", "erf", "erfc", "erf_inv", "lgamma", "digamma",
    "copy", "copy_p", "real", "imag", "reduce_precision",
}  # fmt: skip


def _add(a, b):
    if _is_const(a) and _is_const(b):
        with jax.ensure_compile_time_eval():
            return lax.add(a, b)
    if _is_zero(a) and not _is_const(b):
        return b
    if _is_zero(b) and not _is_const(a):
        return a
    return lax.add(a, b)


def _sub(a, b):
    if _is_const(a) and _is_const(b):
        with jax.ensure_compile_time_eval():
            return lax.sub(a, b)
    if _is_zero(b) and not _is_const(a):
        return a
    return lax.sub(a, b)


def _mul(a, b):
    # A structural zero (a concrete 0 of the traced program) drops the product.
    if _is_zero(a) or _is_zero(b):
        return _const(0, jnp.result_type(a, b))
    if _is_const(a) and _is_const(b):
        with jax.ensure_compile_time_eval():
            return lax.mul(a, b)
    if _is_one(a) and not _is_const(b):
        return b
    if _is_one(b) and not _is_const(a):
        return a
    return lax.mul(a, b)


def _sum(terms: Sequence, dtype):
    terms = [t for t in terms if not _is_zero(t)]
    if not terms:
        return _const(0, dtype)
    acc = terms[0]
    for t in terms[1:]:
        acc = lax.add(acc, t)
    return acc


def _dot_general(lhs, rhs, *, dimension_numbers, preferred_element_type=None, **_):
    (lc, rc), (lb, rb) = dimension_numbers
    lf = [d for d in range(lhs.ndim) if d not in lc and d not in lb]
    rf = [d for d in range(rhs.ndim) if d not in rc and d not in rb]
    A = np.transpose(lhs, [*lb, *lf, *lc])
    B = np.transpose(rhs, [*rb, *rf, *rc])
    bshape = A.shape[: len(lb)]
    fl, fr = A.shape[len(lb) : len(lb) + len(lf)], B.shape[len(rb) : len(rb) + len(rf)]
    kshape = A.shape[len(lb) + len(lf) :]
    out = _obj((*bshape, *fl, *fr))
    dtype = preferred_element_type
    for bi in np.ndindex(*bshape):
        for i in np.ndindex(*fl):
            for j in np.ndindex(*fr):
                prods = [_mul(A[(*bi, *i, *k)], B[(*bi, *j, *k)]) for k in np.ndindex(*kshape)]
                d = dtype or jnp.result_type(*prods) if prods else dtype or jnp.float64
                out[(*bi, *i, *j)] = _sum(prods, d)
    if dtype is not None:
        out = _map(lambda e: lax.convert_element_type(e, dtype), out)
    return out


def _reduce(combine):
    def rule(x, *, axes, **_):
        keep = [d for d in range(x.ndim) if d not in axes]
        xt = np.transpose(x, [*keep, *axes])
        kshape = xt.shape[: len(keep)]
        out = _obj(kshape)
        for i in np.ndindex(*kshape):
            items = list(xt[i].reshape(-1))
            acc = items[0]
            for e in items[1:]:
                acc = combine(acc, e)
            out[i] = acc
        return out

    return rule


def _broadcast_in_dim(x, *, shape, broadcast_dimensions, **_):
    expanded = [1] * len(shape)
    for src, dst in enumerate(broadcast_dimensions):
        expanded[dst] = x.shape[src]
    return np.array(np.broadcast_to(x.reshape(expanded), shape), dtype=object)


def _pad(x, pad_value, *, padding_config):
    pv = pad_value[()]
    for axis, (lo, hi, interior) in enumerate(padding_config):
        n = x.shape[axis]
        size = n + max(n - 1, 0) * interior
        body = _obj((*x.shape[:axis], size, *x.shape[axis + 1 :]))
        body[...] = pv
        idx = [slice(None)] * x.ndim
        idx[axis] = slice(0, size, interior + 1)
        body[tuple(idx)] = x
        parts = []
        if lo > 0:
            lo_part = _obj((*x.shape[:axis], lo, *x.shape[axis + 1 :]))
            lo_part[...] = pv
            parts.append(lo_part)
        parts.append(body)
        if hi > 0:
            hi_part = _obj((*x.shape[:axis], hi, *x.shape[axis + 1 :]))
            hi_part[...] = pv
            parts.append(hi_part)
        x = np.concatenate(parts, axis=axis)
        if lo < 0 or hi < 0:
            idx = [slice(None)] * x.ndim
            idx[axis] = slice(-lo if lo < 0 else 0, x.shape[axis] + hi if hi < 0 else None)
            x = x[tuple(idx)]
    return x


def _iota(*, dtype, shape, dimension, **_):
    base = np.arange(shape[dimension], dtype=dtype)
    expanded = [1] * len(shape)
    expanded[dimension] = shape[dimension]
    return explode(np.broadcast_to(base.reshape(expanded), shape))


def _slice(x, *, start_indices, limit_indices, strides):
    strides = strides or (1,) * x.ndim
    idx = tuple(
        slice(s, e, st) for s, e, st in zip(start_indices, limit_indices, strides, strict=True)
    )
    return np.array(x[idx], dtype=object)


def _split(x, *, sizes, axis):
    cuts = np.cumsum(sizes)[:-1]
    return [np.array(p, dtype=object) for p in np.split(x, cuts, axis=axis)]


def _elementwise(prim, params):
    def fn(*scalars):
        if prim.name == "mul":
            return _mul(*scalars)
        if prim.name in ("add", "add_any"):
            return _add(*scalars)
        if prim.name == "sub":
            return _sub(*scalars)
        if all(_is_const(x) for x in scalars):
            with jax.ensure_compile_time_eval():
                return prim.bind(*scalars, **params)
        return prim.bind(*scalars, **params)

    return fn


_STRUCTURAL: dict[str, Callable[..., Any]] = {
    "dot_general": _dot_general,
    "reduce_sum": _reduce(_add),
    "reduce_max": _reduce(lax.max),
    "reduce_min": _reduce(lax.min),
    "reduce_prod": _reduce(_mul),
    "broadcast_in_dim": _broadcast_in_dim,
    "reshape": lambda x, *, new_sizes, dimensions=None, **_: x.reshape(new_sizes).copy(),
    "transpose": lambda x, *, permutation: np.transpose(x, permutation).copy(),
    "squeeze": lambda x, *, dimensions: np.squeeze(x, axis=tuple(dimensions)).copy(),
    "expand_dims": lambda x, *, dimensions: np.expand_dims(x, tuple(dimensions)).copy(),
    "concatenate": lambda *xs, dimension: np.concatenate(xs, axis=dimension),
    # jnp.stack binds a primitive of its own in recent JAX (0.10 on).
    "stack": lambda *xs, axis: np.stack(xs, axis=axis),
    "slice": _slice,
    "pad": _pad,
    "rev": lambda x, *, dimensions: np.flip(x, axis=tuple(dimensions)).copy(),
}


#: Arrays larger than this are not scalarized (the closed loop then falls back): the
#: transform is for the small vectors and matrices of one state, and its trace grows with size.
MAX_SCALARIZED_SIZE = 1024


def _check_sizes(jaxpr) -> None:
    for v in (*jaxpr.constvars, *jaxpr.invars, *(o for e in jaxpr.eqns for o in e.outvars)):
        size = int(np.prod(getattr(v.aval, "shape", ())))
        if size > MAX_SCALARIZED_SIZE:
            raise Unsupported(f"an array of {size} elements (more than {MAX_SCALARIZED_SIZE})")


def _eval_jaxpr(jaxpr, consts, args) -> list:
    env: dict = {}
    _check_sizes(jaxpr)

    def read(v):
        if isinstance(v, jex.core.Literal):
            return explode(np.asarray(v.val, dtype=v.aval.dtype))
        return env[v]

    for v, c in zip(jaxpr.constvars, consts, strict=True):
        env[v] = c
    for v, a in zip(jaxpr.invars, args, strict=True):
        env[v] = a
    for eqn in jaxpr.eqns:
        name = eqn.primitive.name
        ins = [read(v) for v in eqn.invars]
        params = dict(eqn.params)
        if name in ("add", "add_any", "sub", "mul") or name in _ELEMENTWISE:
            if name == "select_n" or name == "clamp" or len(ins) > 1:
                outs = [_map(_elementwise(eqn.primitive, params), *ins)]
            else:
                outs = [_map(_elementwise(eqn.primitive, params), ins[0])]
        elif name in _STRUCTURAL:
            outs = [_STRUCTURAL[name](*ins, **params)]
        elif name == "split":
            outs = _split(*ins, **params)
        elif name == "iota":
            outs = [_iota(**params)]
        elif name in ("pjit", "jit", "closed_call", "core_call", "remat", "checkpoint"):
            sub = params.get("jaxpr") or params.get("call_jaxpr")
            if isinstance(sub, jex.core.ClosedJaxpr):
                outs = _eval_jaxpr(sub.jaxpr, [explode(c) for c in sub.consts], ins)
            else:
                outs = _eval_jaxpr(sub, [], ins)
        else:
            raise Unsupported(name)
        for v, o in zip(eqn.outvars, outs, strict=True):
            if o.shape != tuple(v.aval.shape):
                raise Unsupported(f"{name} (shape {o.shape} != {v.aval.shape})")
            env[v] = o
    return [read(v) for v in jaxpr.outvars]


def scalarize(fn: Callable, *example_args) -> Callable:
    """``fn`` (a JAX function of arrays) rewritten to take and return object arrays of
    scalars.

    **Arguments:** ``fn`` and example arguments fixing its shapes and dtypes.

    **Returns:** ``g(*object_arrays) -> list of object arrays``, with the outputs of ``fn``
    in the order of its flattened output. Arrays that ``fn`` closes over (traced or concrete)
    enter as constants, exploded once here.

    **Raises:** ``Unsupported`` naming the first primitive without a scalar rule.
    """
    closed = jax.make_jaxpr(fn)(*example_args)
    _check_sizes(closed.jaxpr)
    consts = [explode(c) for c in closed.consts]

    def g(*args):
        return _eval_jaxpr(closed.jaxpr, consts, list(args))

    def dry_run(*args):  # raises Unsupported now, not inside the solver's loop
        outs = g(*(explode(a) for a in args))
        return [implode(o, v.aval) for o, v in zip(outs, closed.jaxpr.outvars, strict=True)]

    jax.eval_shape(dry_run, *example_args)
    return g


def scalarized(fn: Callable) -> Callable:
    """``fn`` with the same signature and results, evaluated through ``scalarize``
    (every array of ``fn`` held as scalars). For tests and for checking that a function is
    supported: it raises ``Unsupported`` where the fast path would fall back."""

    def wrapped(*args):
        leaves, tree = jax.tree_util.tree_flatten(args)
        closed = jax.make_jaxpr(lambda *ls: fn(*jax.tree_util.tree_unflatten(tree, ls)))(*leaves)
        out_tree = jax.tree_util.tree_structure(
            jax.eval_shape(lambda *ls: fn(*jax.tree_util.tree_unflatten(tree, ls)), *leaves)
        )
        _check_sizes(closed.jaxpr)
        consts = [explode(c) for c in closed.consts]
        outs = _eval_jaxpr(closed.jaxpr, consts, [explode(a) for a in leaves])
        flat = [implode(o, v.aval) for o, v in zip(outs, closed.jaxpr.outvars, strict=True)]
        return jax.tree_util.tree_unflatten(out_tree, flat)

    return wrapped


# -- the closed loop on rows ------------------------------------------------------------------

_warned: set[str] = set()


def warn_fallback(reason: str) -> None:
    """Warn once per ``reason`` that a closed loop runs the standard path instead."""
    if reason not in _warned:
        _warned.add(reason)
        warnings.warn(
            f"ambient's fast batch path does not support the primitive {reason!r} in this "
            "closed loop; using the standard path (same results, slower).",
            FastPathWarning,
            stacklevel=4,
        )


def scalarized_term(field: Callable, y0: jax.Array, t_dtype) -> tuple[Any, tuple, Callable]:
    """The closed-loop ``field(t, y)`` of one trajectory (``y`` of shape ``(m,)``) as a diffrax
    term on a tuple of ``m`` scalars (one ``(N,)`` row each under ``vmap``).

    **Returns:** ``(term, y0 as a tuple, stack)``, where ``stack`` turns the saved tuple back
    into an array of shape ``(T, m)``.

    **Raises:** ``Unsupported`` (before anything is solved) for a field the transform lacks a
    rule for.
    """
    g = scalarize(field, jnp.zeros((), dtype=t_dtype), y0)
    m = y0.shape[0]
    dtype = y0.dtype

    def vf(t, y, args):
        ys = _obj((m,))
        for i, e in enumerate(y):
            ys[i] = e
        (out,) = g(explode(t), ys)
        return tuple(jnp.asarray(out[i], dtype=dtype) for i in range(m))

    def stack(ys):
        return jnp.stack(ys, axis=1)

    return diffrax.ODETerm(vf), tuple(y0[i] for i in range(m)), stack
