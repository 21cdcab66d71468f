"""How the lean fixed-step path is compiled: ``eqx.filter_jit`` with XLA:CPU options per
compilation.

XLA:CPU's newer fusion emitters spend most of a closed loop's compilation generating code for
its large fused kernels: a first quadrotor ``simulate`` with Lee's controller (nested
forward-mode derivatives in every stage) took 61 s of XLA compilation with them and 25 s
without, on the loaded 2-core machine; the paper's PD chunk 7.6 s against 6.4 s (the same
results bit for bit there), and the fast path's chunk 22 s against 7 s (``benchmarks/README.md``). The options are given
to each compilation (``jax.jit(..., compiler_options=...)``), never process-wide, so a user's
own JAX code is untouched.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping

import equinox as eqx
import jax

#: XLA:CPU options of the lean fixed-step path's compilations. Not of ``diffeqsolve``'s: the
#: paper's adaptive figures stay bit for bit what they were (with these options the tracking
#: figure moves by 7e-15). Not of the fast path's either: there the emitters' kernels run 1.6x
#: faster (73 against 114 us per trajectory at N = 20,000) for 1 s more compilation, and the
#: fast path is chosen for long runs.
LEAN_COMPILER_OPTIONS: dict[str, bool | int] = {"xla_cpu_use_fusion_emitters": False}


def filter_jit(fn: Callable, options: Mapping[str, bool | int]) -> Callable:
    """``fn`` compiled like ``eqx.filter_jit`` (array leaves of the arguments traced, all else
    static and hashed) with the XLA options ``options``. ``fn`` returns a pytree of arrays."""

    def compiled(static, dynamic):
        return fn(*eqx.combine(dynamic, static))

    compiled.__name__ = compiled.__qualname__ = fn.__name__  # as JAX's compile log names it
    compiled = jax.jit(compiled, static_argnums=0, compiler_options=dict(options))

    @functools.wraps(fn)
    def call(*args):
        dynamic, static = eqx.partition(args, eqx.is_array)
        return compiled(static, dynamic)

    return call
