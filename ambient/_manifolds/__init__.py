"""Manifolds embedded in Euclidean space, one module each."""

from . import so3 as so3
from . import sphere as sphere
