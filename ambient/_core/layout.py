"""State layouts: the named components of a flat ambient state and how to measure them.

A state of an ambient system is one flat array of shape ``(n,)``. Its layout names the pieces
(``R`` of shape ``(3, 3)`` and ``Omega`` of shape ``(3,)`` for the rigid body), says where each
lives in the flat array (row-major), and how to measure the distance between two values of a
piece on its manifold. Plots, CSV headers, reports and the default distance of a system read
the layout; nothing in generic code slices a state by hand.

The layout knows no manifold: a component carries its distance, and the manifolds' modules
build the components that live on them ([``so3.component``][ambient.so3.component],
[``sphere.component``][ambient.sphere.component]).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp

from .._errors import ArgumentError, ArgumentTypeError, ShapeError, UnknownKeyError
from .._validate import check_shape, shape_str


def safe_norm(v) -> jax.Array:
    """``||v||`` (Frobenius) with gradient 0, not NaN, at ``v = 0``; NaN stays NaN."""
    n2 = jnp.sum(v * v)
    zero = n2 == 0
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, n2)))


def _euclidean(a, b) -> jax.Array:
    return safe_norm(a - b)


@dataclasses.dataclass(frozen=True)
class Component:
    """One named piece of a state.

    **Arguments:**

    - ``name``: a Python identifier (``"R"``, ``"Omega"``).
    - ``shape``: the piece's shape; it fills ``prod(shape)`` consecutive entries of the flat
      state, in row-major order.
    - ``distance``: a JAX function of two values of the piece returning a scalar, the
      distance on the piece's manifold (default: Euclidean, with gradient 0 at 0).
    - ``unit``: what the distance measures, for labels (``"rad"`` for angles).

    Use [``euclidean``][ambient.Component.euclidean] for a Euclidean piece, and the manifold's
    own for a piece on it: [``so3.component``][ambient.so3.component] (a rotation matrix),
    [``sphere.component``][ambient.sphere.component] (a unit vector).
    """

    name: str
    shape: tuple[int, ...]
    distance: Callable = _euclidean
    unit: str = ""

    def __post_init__(self):
        if not self.name.isidentifier():
            raise ArgumentError(f"A component name must be an identifier, got {self.name!r}.")
        shape = tuple(int(s) for s in self.shape)
        if any(s < 1 for s in shape):
            raise ShapeError(
                f"Component {self.name!r} needs a shape of positive sizes, got {shape}."
            )
        object.__setattr__(self, "shape", shape)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def is_euclidean(self) -> bool:
        """Whether the distance is the plain Euclidean one (no manifold structure)."""
        return self.distance is _euclidean

    @classmethod
    def euclidean(cls, name: str, shape: int | Sequence[int]) -> Component:
        """A piece in a Euclidean space (velocities, positions)."""
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        return cls(name, shape)

    def columns(self) -> list[str]:
        """CSV column names of the entries, row-major: ``R_11, R_12, ...`` (1-based)."""
        if self.shape == (1,):
            return [self.name]
        import itertools

        idx = itertools.product(*(range(1, s + 1) for s in self.shape))
        return [f"{self.name}_{''.join(str(i) for i in ix)}" for ix in idx]


@dataclasses.dataclass(frozen=True)
class StateLayout:
    """The components of a flat state, in order.

    **Arguments:** ``components``, a sequence of [``Component``][ambient.Component] with distinct
    names.

    Functions here take one state of shape ``(n,)``; [``unpack``][ambient.StateLayout.unpack] also
    accepts leading axes (a trajectory of shape ``(T, n)`` unpacks to pieces of shape
    ``(T, *shape)``).
    """

    components: tuple[Component, ...]

    def __post_init__(self):
        comps = tuple(self.components)
        if not comps:
            raise ArgumentError("A state layout needs at least one component.")
        names = [c.name for c in comps]
        if len(set(names)) != len(names):
            raise ArgumentError(f"Component names must be distinct, got {names}.")
        object.__setattr__(self, "components", comps)

    @classmethod
    def flat(cls, n: int, name: str = "x") -> StateLayout:
        """One Euclidean component of shape ``(n,)``: a state with no named structure."""
        return cls((Component.euclidean(name, int(n)),))

    @property
    def size(self) -> int:
        """``n``, the length of the flat state."""
        return sum(c.size for c in self.components)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.components)

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise UnknownKeyError(f"No component {name!r}; the state has {list(self.names)}.")

    def slice(self, name: str) -> slice:
        """Where component ``name`` sits in the flat state."""
        start = 0
        for c in self.components:
            if c.name == name:
                return slice(start, start + c.size)
            start += c.size
        raise UnknownKeyError(f"No component {name!r}; the state has {list(self.names)}.")

    def describe(self) -> str:
        """``"(R (3, 3), Omega (3,))"``: the order and shapes, for error messages."""
        parts = ", ".join(f"{c.name} {shape_str(c.shape)}" for c in self.components)
        return f"A state is ({parts}), flattened row-major into shape ({self.size},)."

    def unpack(self, x) -> dict[str, jax.Array]:
        """The components of ``x`` (shape ``(..., n)``) by name, each ``(..., *shape)``."""
        x = jnp.asarray(x)
        if x.ndim < 1 or x.shape[-1] != self.size:
            raise ShapeError(
                f"x must have shape (..., {self.size}), got shape {shape_str(x.shape)}. "
                f"{self.describe()}"
            )
        lead = x.shape[:-1]
        out, start = {}, 0
        for c in self.components:
            out[c.name] = x[..., start : start + c.size].reshape(lead + c.shape)
            start += c.size
        return out

    def pack(self, *parts, **named) -> jax.Array:
        """The flat state, shape ``(n,)``, from the components in order or by name."""
        if parts and named:
            raise ArgumentTypeError("Give the components either in order or by name, not both.")
        if named:
            unknown = sorted(set(named) - set(self.names))
            missing = [n for n in self.names if n not in named]
            if unknown or missing:
                raise ArgumentTypeError(
                    f"pack needs exactly the components {list(self.names)}; "
                    f"missing {missing}, unknown {unknown}."
                )
            parts = tuple(named[n] for n in self.names)
        if len(parts) != len(self.components):
            raise ArgumentTypeError(
                f"pack needs {len(self.components)} components {list(self.names)}, got "
                f"{len(parts)}."
            )
        flat = [
            check_shape(c.name, p, c.shape).reshape(c.size)
            for c, p in zip(self.components, parts, strict=True)
        ]
        return jnp.concatenate(flat)

    def distances(self, x, y) -> dict[str, jax.Array]:
        """The distance of each component between states ``x`` and ``y`` (shape ``(n,)``)."""
        px, py = self.unpack(x), self.unpack(y)
        return {c.name: c.distance(px[c.name], py[c.name]) for c in self.components}

    def distance(self, x, y) -> jax.Array:
        """``sqrt(sum_i d_i(x, y)^2)`` over the components: a distance on their product."""
        d = jnp.stack(list(self.distances(x, y).values()))
        return safe_norm(d)

    def columns(self) -> list[str]:
        """CSV column names of every entry of the flat state, in order."""
        return [name for c in self.components for name in c.columns()]

    def primary(self) -> Component | None:
        """The first component with a manifold distance (an attitude, say), or ``None``.

        Reports plot final errors against its initial distance.
        """
        for c in self.components:
            if not c.is_euclidean:
                return c
        return None
