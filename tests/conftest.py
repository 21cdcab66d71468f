"""Shared test set-up: float64 (via ``import ambient``), hypothesis profiles, strategies.

Strategies build their values with NumPy and SciPy only, never with the code under test,
so they can serve as independent references.
"""

from __future__ import annotations

import os
from pathlib import Path

import hypothesis.strategies as st
import numpy as np
from hypothesis import HealthCheck, settings
from scipy.spatial.transform import Rotation

import ambient  # (enables float64 before any test builds an array)

# JAX's persistent compilation cache for the test run (issue 17): the two pytest-xdist workers
# share the programs they compile, and a second run loads them instead of compiling them again.
# The folder is in the checkout, so a fresh clone starts cold; AMBIENT_TEST_CACHE=0 runs
# without it. Results are bit for bit the same either way (tests/test_cache.py).
if os.environ.get("AMBIENT_TEST_CACHE", "1") != "0":
    ambient.enable_compilation_cache(
        Path(__file__).resolve().parent.parent / ".pytest_cache" / "ambient-jax",
        min_compile_time=0.1,
    )

# JIT compilation makes first examples slow, so no per-example deadline. "ci" is the
# default; "thorough" is for local runs: HYPOTHESIS_PROFILE=thorough pytest tests.
settings.register_profile(
    "ci",
    max_examples=50,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# XLA on the CPU flushes subnormals to zero, so they are left out.
_finite = {"allow_nan": False, "allow_infinity": False, "allow_subnormal": False}


def vectors(bound: float = 10.0) -> st.SearchStrategy[np.ndarray]:
    """Vectors of shape ``(3,)`` with entries in ``[-bound, bound]``."""
    return st.lists(st.floats(-bound, bound, **_finite), min_size=3, max_size=3).map(
        lambda v: np.array(v, dtype=np.float64)
    )


def matrices(bound: float = 5.0) -> st.SearchStrategy[np.ndarray]:
    """Arbitrary ``(3, 3)`` matrices with entries in ``[-bound, bound]``."""
    return st.lists(st.floats(-bound, bound, **_finite), min_size=9, max_size=9).map(
        lambda v: np.array(v, dtype=np.float64).reshape(3, 3)
    )


def rotations() -> st.SearchStrategy[np.ndarray]:
    """Rotation matrices drawn uniformly by SciPy from a hypothesis-chosen seed."""
    return st.integers(0, 2**32 - 1).map(
        lambda s: Rotation.random(rng=np.random.default_rng(s)).as_matrix()
    )


def unit_vectors() -> st.SearchStrategy[np.ndarray]:
    """Unit vectors of shape ``(3,)`` (uniform on the sphere, from a seed)."""

    def draw(seed: int) -> np.ndarray:
        v = np.random.default_rng(seed).normal(size=3)
        return v / np.linalg.norm(v)

    return st.integers(0, 2**32 - 1).map(draw)


def rotation_vectors(min_angle: float = 0.0, max_angle: float = np.pi - 1e-6):
    """Rotation vectors ``angle * axis`` with ``angle`` in ``[min_angle, max_angle]``."""
    return st.tuples(unit_vectors(), st.floats(min_angle, max_angle, **_finite)).map(
        lambda p: p[0] * p[1]
    )


def assert_close(actual, desired, *, atol: float = 1e-14, rtol: float = 0.0) -> None:
    """``assert_allclose`` with an absolute tolerance by default (NumPy's rtol=1e-7 hides
    errors in entries of size one)."""
    np.testing.assert_allclose(np.asarray(actual), np.asarray(desired), rtol=rtol, atol=atol)


class FlatSystem(ambient.AbstractUnboundedSystem):
    """A test model on R^n with nothing but its dynamics: unconstrained, the standard
    metrics. Subclasses give ``state_dim``, ``input_dim`` and ``dynamics``."""

    @property
    def layout(self):
        return ambient.StateLayout.flat(self.state_dim)

    @property
    def manifold(self):
        return ambient.Unconstrained()

    def metrics(self, x, x_ref):
        return self.standard_metrics(x, x_ref)
