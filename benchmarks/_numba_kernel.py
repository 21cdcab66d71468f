"""Hand-written numba RK4 for the paper's PD closed loop: the hardware yardstick (e).

Kept in ``benchmarks/`` only. It integrates ``(rigid:tilde:eq)`` with ``k_e`` under
``(linear:control:rigid)``, ``u = -K_P vee(Skew(R0^T R)) - K_D Omega``, with classical RK4 at
a fixed step, for a batch of trajectories in structure-of-arrays layout: ``x`` has shape
``(12, N)``, row ``i`` holding component ``i`` of the ambient state
``(R.reshape(9) row-major, Omega)`` of all ``N`` trajectories.

Trajectories are cut into blocks of ``BLOCK`` lanes (a compile-time constant). A block's state
and RK4 stages (6 x 12 x ``BLOCK`` doubles, 72 KiB) stay in L1/L2 cache for all steps, and the
inner loops run over contiguous lanes of fixed length, so that LLVM vectorizes them with few
alias checks (a runtime block length left them scalar, 2.5x slower). :func:`rk4_pd_soa` runs
blocks in parallel (``numba.prange``) on all cores; :func:`rk4_pd_soa_serial` on one. The last
block is padded with copies of a real state and the padding is dropped.

``R0``, ``K_P`` and ``K_D`` are general 3x3 matrices, as in ambient: no arithmetic is saved by
knowing that the paper's gains are multiples of the identity. Per vector-field evaluation the
kernel does 195 flops and per RK4 step 924 (see ``benchmarks/README.md``).
"""

from __future__ import annotations

import numba
import numpy as np

BLOCK = 128
# Only FMA contraction: no reassociation, so results match plain float64 arithmetic to rounding.
_FM = {"contract"}


@numba.njit(inline="always", fastmath=_FM, cache=True)
def _field(y, k, ke, R0, KP, KD):
    for j in range(BLOCK):
        r00 = y[0, j]
        r01 = y[1, j]
        r02 = y[2, j]
        r10 = y[3, j]
        r11 = y[4, j]
        r12 = y[5, j]
        r20 = y[6, j]
        r21 = y[7, j]
        r22 = y[8, j]
        w0 = y[9, j]
        w1 = y[10, j]
        w2 = y[11, j]
        # S = R^T R - I, symmetric
        s00 = r00 * r00 + r10 * r10 + r20 * r20 - 1.0
        s11 = r01 * r01 + r11 * r11 + r21 * r21 - 1.0
        s22 = r02 * r02 + r12 * r12 + r22 * r22 - 1.0
        s01 = r00 * r01 + r10 * r11 + r20 * r21
        s02 = r00 * r02 + r10 * r12 + r20 * r22
        s12 = r01 * r02 + r11 * r12 + r21 * r22
        # dR = R hat(W) - k_e R S   (rigid:tilde:eq)
        k[0, j] = (r01 * w2 - r02 * w1) - ke * (r00 * s00 + r01 * s01 + r02 * s02)
        k[1, j] = (r02 * w0 - r00 * w2) - ke * (r00 * s01 + r01 * s11 + r02 * s12)
        k[2, j] = (r00 * w1 - r01 * w0) - ke * (r00 * s02 + r01 * s12 + r02 * s22)
        k[3, j] = (r11 * w2 - r12 * w1) - ke * (r10 * s00 + r11 * s01 + r12 * s02)
        k[4, j] = (r12 * w0 - r10 * w2) - ke * (r10 * s01 + r11 * s11 + r12 * s12)
        k[5, j] = (r10 * w1 - r11 * w0) - ke * (r10 * s02 + r11 * s12 + r12 * s22)
        k[6, j] = (r21 * w2 - r22 * w1) - ke * (r20 * s00 + r21 * s01 + r22 * s02)
        k[7, j] = (r22 * w0 - r20 * w2) - ke * (r20 * s01 + r21 * s11 + r22 * s12)
        k[8, j] = (r20 * w1 - r21 * w0) - ke * (r20 * s02 + r21 * s12 + r22 * s22)
        # E = R0^T R: only the off-diagonal entries that vee(Skew(E)) needs
        e21 = R0[0, 2] * r01 + R0[1, 2] * r11 + R0[2, 2] * r21
        e12 = R0[0, 1] * r02 + R0[1, 1] * r12 + R0[2, 1] * r22
        e02 = R0[0, 0] * r02 + R0[1, 0] * r12 + R0[2, 0] * r22
        e20 = R0[0, 2] * r00 + R0[1, 2] * r10 + R0[2, 2] * r20
        e10 = R0[0, 1] * r00 + R0[1, 1] * r10 + R0[2, 1] * r20
        e01 = R0[0, 0] * r01 + R0[1, 0] * r11 + R0[2, 0] * r21
        z0 = 0.5 * (e21 - e12)
        z1 = 0.5 * (e02 - e20)
        z2 = 0.5 * (e10 - e01)
        # u = -K_P z - K_D W   (linear:control:rigid)
        k[9, j] = -(KP[0, 0] * z0 + KP[0, 1] * z1 + KP[0, 2] * z2) - (
            KD[0, 0] * w0 + KD[0, 1] * w1 + KD[0, 2] * w2
        )
        k[10, j] = -(KP[1, 0] * z0 + KP[1, 1] * z1 + KP[1, 2] * z2) - (
            KD[1, 0] * w0 + KD[1, 1] * w1 + KD[1, 2] * w2
        )
        k[11, j] = -(KP[2, 0] * z0 + KP[2, 1] * z1 + KP[2, 2] * z2) - (
            KD[2, 0] * w0 + KD[2, 1] * w1 + KD[2, 2] * w2
        )


@numba.njit(inline="always", fastmath=_FM, cache=True)
def _axpy(yt, y, h, k):
    for i in range(12):
        for j in range(BLOCK):
            yt[i, j] = y[i, j] + h * k[i, j]


@numba.njit(inline="always", fastmath=_FM, cache=True)
def _block(x0, out, a, dt, n_steps, ke, R0, KP, KD):
    # RK4 for lanes [a, a + BLOCK) of x0 (padded with lane n - 1), written into out.
    n = x0.shape[1]
    m = min(BLOCK, n - a)
    y = np.empty((12, BLOCK))
    yt = np.empty((12, BLOCK))
    k1 = np.empty((12, BLOCK))
    k2 = np.empty((12, BLOCK))
    k3 = np.empty((12, BLOCK))
    k4 = np.empty((12, BLOCK))
    for i in range(12):
        for j in range(BLOCK):
            y[i, j] = x0[i, a + min(j, m - 1)]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for _ in range(n_steps):
        _field(y, k1, ke, R0, KP, KD)
        _axpy(yt, y, h2, k1)
        _field(yt, k2, ke, R0, KP, KD)
        _axpy(yt, y, h2, k2)
        _field(yt, k3, ke, R0, KP, KD)
        _axpy(yt, y, dt, k3)
        _field(yt, k4, ke, R0, KP, KD)
        for i in range(12):
            for j in range(BLOCK):
                y[i, j] += h6 * (k1[i, j] + 2.0 * (k2[i, j] + k3[i, j]) + k4[i, j])
    for i in range(12):
        for j in range(m):
            out[i, a + j] = y[i, j]


@numba.njit(parallel=True, fastmath=_FM, cache=True)
def rk4_pd_soa(x0, dt, n_steps, ke, R0, KP, KD):
    """``n_steps`` classical RK4 steps of size ``dt`` from ``x0`` (shape ``(12, N)``, SoA),
    blocks in parallel on all cores. Returns the final states, shape ``(12, N)``."""
    out = np.empty_like(x0)
    n_blocks = (x0.shape[1] + BLOCK - 1) // BLOCK
    for ib in numba.prange(n_blocks):
        _block(x0, out, ib * BLOCK, dt, n_steps, ke, R0, KP, KD)
    return out


@numba.njit(fastmath=_FM, cache=True)
def rk4_pd_soa_serial(x0, dt, n_steps, ke, R0, KP, KD):
    """As :func:`rk4_pd_soa`, on one core (same arithmetic per lane, so the same results)."""
    out = np.empty_like(x0)
    n_blocks = (x0.shape[1] + BLOCK - 1) // BLOCK
    for ib in range(n_blocks):
        _block(x0, out, ib * BLOCK, dt, n_steps, ke, R0, KP, KD)
    return out


def final_states(x0s, dt, n_steps, k_e, R0, K_P, K_D, *, parallel=True):
    """Convenience wrapper in ambient's layout: ``x0s`` shape ``(N, 12)`` -> ``(N, 12)``."""
    x0 = np.ascontiguousarray(np.asarray(x0s, dtype=np.float64).T)
    mats = [np.ascontiguousarray(np.asarray(m, dtype=np.float64)) for m in (R0, K_P, K_D)]
    f = rk4_pd_soa if parallel else rk4_pd_soa_serial
    return f(x0, float(dt), int(n_steps), float(k_e), *mats).T
