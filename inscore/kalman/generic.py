"""The generic compiled loops of the Kalman filter (numba): any ``Phi``, ``Delta``, ``H``.

The state recursion (eq. 16, 18a) line by line, with a precomputed gain sequence; the
block kernels of :mod:`inscore.kalman.kernels` are these loops unrolled for the lab's
model, and are tested bit for bit against them (``tests/test_filters.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["feedback_loop", "state_loop"]


@njit(cache=True, nogil=True, error_model="numpy")
def state_loop(Phi, Delta, H, K, x0, u, y, aid_mask, x_out, innov_out):  # pragma: no cover
    """State recursion (eq. 16, 18a) with a precomputed gain sequence ``K (M, n, m)``."""
    N = aid_mask.shape[0]
    n, m = Delta.shape
    x = x0.copy()
    xn = np.empty(n)
    nu = np.empty(m)
    j = 0
    for k in range(N):
        if aid_mask[k]:
            for i in range(m):
                acc = y[j, i]
                for c in range(n):
                    acc -= H[i, c] * x[c]
                nu[i] = acc
                innov_out[j, i] = acc
            for a in range(n):  # (16) x = x + K (y - H x)
                acc = x[a]
                for i in range(m):
                    acc += K[j, a, i] * nu[i]
                x[a] = acc
            j += 1
        for a in range(n):
            x_out[k, a] = x[a]
        for a in range(n):  # (18a) x = Phi x + Delta u
            acc = 0.0
            for c in range(n):
                acc += Phi[a, c] * x[c]
            for i in range(m):
                acc += Delta[a, i] * u[k, i]
            xn[a] = acc
        for a in range(n):
            x[a] = xn[a]


@njit(cache=True, nogil=True, error_model="numpy")
def feedback_loop(Phi, Delta, H, K, x0, u, y, aid_mask, x_out, innov_out):  # pragma: no cover
    """Indirect filter, closed loop: an INS ``z`` compensated by its bias estimates and an
    error state ``e`` that is injected into the INS after each update and reset to 0."""
    N = aid_mask.shape[0]
    n, m = Delta.shape
    z = x0.copy()  # INS: [x, v, b1_hat, theta, b2_hat]; starts at the prior mean
    e = np.zeros(n)  # error state dx = x - z, prior mean 0
    zn = np.empty(n)
    en = np.empty(n)
    nu = np.empty(m)
    j = 0
    for k in range(N):
        if aid_mask[k]:
            for i in range(m):  # dy = y - H z, innovation dy - H e
                acc = y[j, i]
                for c in range(n):
                    acc -= H[i, c] * (z[c] + e[c])
                nu[i] = acc
                innov_out[j, i] = acc
            for a in range(n):  # (16) on the error state
                acc = e[a]
                for i in range(m):
                    acc += K[j, a, i] * nu[i]
                e[a] = acc
            for a in range(n):  # inject into the INS, reset the error state
                z[a] += e[a]
                e[a] = 0.0
            j += 1
        for a in range(n):
            x_out[k, a] = z[a] + e[a]
        for a in range(n):  # INS mechanisation with compensated IMU; error propagation
            acc = 0.0
            acc_e = 0.0
            for c in range(n):
                acc += Phi[a, c] * z[c]
                acc_e += Phi[a, c] * e[c]
            for i in range(m):
                acc += Delta[a, i] * u[k, i]
            zn[a] = acc
            en[a] = acc_e
        for a in range(n):
            z[a] = zn[a]
            e[a] = en[a]
