"""NumPy transcriptions of the paper's formulas, written from the paper and not from ambient,
shared by the tests as independent references."""

import numpy as np


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee_skew(a):
    """``Skew(a)^vee``."""
    return 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


def sym(a):
    return 0.5 * (a + a.T)


def R0(t):
    """The reference R0(t) of section "Tracking via Linearization"."""
    c, s = np.cos(t), np.sin(t)
    return np.array(
        [
            [c**2, -s, c * s],
            [s**2 + c**2 * s, c**2, c * s**2 - c * s],
            [c * s**2 - c * s, c * s, c**2 + s**3],
        ]
    )


def Omega0(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([c**2 - s, 1.0 - s, c * (1.0 + s)])


def u0(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([-2.0 * c * s - c, -c, -s * (1.0 + s) + c**2])
