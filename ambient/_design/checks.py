"""Validation of LQR weights."""

from __future__ import annotations

import numpy as np

from .._validate import (
    as_real_array,
    check_symmetric_positive_definite,
    concrete_matrix,
    is_concrete,
)


def weight_matrix(name: str, W, n: int, *, definite: bool) -> np.ndarray:
    """``W`` as a symmetric ``(n, n)`` matrix (a scalar means ``W * I``).

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for a complex or non-numeric
    ``W`` (its imaginary part is never dropped);
    [``GainConditionError``][ambient.GainConditionError] unless it is symmetric and positive
    semi-definite (``definite=False``) or positive definite (``definite=True``).
    """
    W = as_real_array(name, W)
    if W.ndim == 0 and is_concrete(W):
        W = float(W) * np.eye(n)
    arr = concrete_matrix(name, W, (n, n))
    check_symmetric_positive_definite(name, arr, semidefinite=not definite)
    return 0.5 * (arr + arr.T)
