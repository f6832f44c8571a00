"""The compiled loops of the Kalman filter (numba ``njit``, cached on disk).

Each loop is checked against the numpy reference (:mod:`inscore.kalman.reference`) in
``tests/test_filters.py``. The covariance loop :func:`cov_blocks` is the only one with
arithmetic of its own (the scalar Joseph update, the mirrored prediction and the bitwise
fixed-point shortcut): its docstring derives each from the lab's equations. The generic
state loops (eq. 16 and 18a line by line, any model) live in :mod:`inscore.kalman.generic`;
the ``*_block`` variants here unroll them for the lab's block model
(``[x, v, b1]``, ``[theta, b2]``; ``H`` picks ``x`` and ``theta``), doing the same arithmetic
in the same order without the multiplications by structural zeros (and, for forward Euler,
without those by the exact zeros and ones of ``I + hA``: :func:`_blk_predict`).

All loops take preallocated output arrays and return nothing (or a count), so a caller
controls every allocation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "cov_blocks",
    "direct_block",
    "feedback_block",
    "feedforward_block",
    "mc_direct_block",
    "state_loop_batch",
]


@njit(cache=True, nogil=True, error_model="numpy")
def cov_blocks(Phi, Q, Rd, P0, epochs, N, P_out, K_out, S_out, shortcut, runs):  # pragma: no cover
    r"""Covariance/gain recursion of the lab's block model (eq. 15, 17, 18b).

    Two independent blocks, ``[x, v, b1]`` (offset ``o = 0``, size 3) and ``[theta, b2]``
    (``o = 3``, size 2), each observed through its first state by a scalar measurement
    (diagonal ``Rd``). Writes ``P_out (N, 5, 5)``, ``K_out (M, 5, 2)``, ``S_out (M, 2, 2)``.

    **The scalar Joseph update (eq. 15, 17).** In a block, ``H = h'`` with ``h = e_o``
    (the unit vector of the block's first state) and ``Rd = r``, a scalar. Write
    ``p = P h = P[:, o]`` (the block's first column). Then

    .. math::

        s &= h' P h + r = P_{oo} + r                                  && (15) \\
        k &= P h\, s^{-1} = p / s                                     && (15) \\
        P^+ &= (I - k h') P (I - k h')' + k r k'                      && (17) \\
            &= P - k h' P - P h k' + k (h' P h) k' + r k k' \\
            &= P - k p' - p k' + s\, k k'

    (using ``h' P = p'`` and ``h' P h + r = s``), which the loop computes entry by entry:
    ``T[a, b] = P[a, b] - k[a] p[b] - p[a] k[b] + s k[a] k[b]``. No matrix inverse, and no
    ``I - K H`` product: 2 (3) divisions and ~4 n^2 flops per block instead of ~4 n^3.
    Algebraically it equals ``P - s k k'`` (since ``p = s k``); the four-term form is kept
    because it is the Joseph form's own arithmetic (symmetric by construction and robust to a
    gain that is not exactly optimal), and the reference filter is tested against it.

    **Mirroring the upper triangle (eq. 18b).** ``P^+ = Phi P Phi' + Gamma Qd Gamma'`` is
    symmetric when ``P`` and ``Gamma Qd Gamma'`` are. The loop forms ``T = Phi P``, computes
    ``(T Phi')[a, b] + Q[a, b]`` for ``b >= a`` only and writes it to both ``[a, b]`` and
    ``[b, a]``: half the dot products, and ``P`` stays *exactly* symmetric. Computing both
    triangles would sum the same terms in a different order and let ``P[a, b]`` and
    ``P[b, a]`` drift apart by rounding, step after step.

    **The bitwise fixed-point shortcut.** ``epochs`` are the sorted aiding indices. A
    segment (from one epoch to the next, ``gap`` steps) is a deterministic function of the
    prior at its epoch and of ``gap``: the model is time-invariant and the same
    floating-point operations run in the same order (numba without fastmath), so equal
    inputs give bitwise equal outputs. Hence if the prior at epoch ``j`` equals the prior
    at epoch ``j - 1`` *bitwise* and both segments have the same ``gap``, segment ``j``
    repeats segment ``j - 1`` exactly, its end (the prior at ``j + 1``) is that same prior
    again, and by induction every following segment of that length repeats too. With
    ``shortcut``, such a run of repeats is not computed: it is recorded in ``runs`` as
    ``(k0, k1, j0, j1)`` -- steps ``k0..k1-1`` repeat ``P_out[k0 - gap:k0]`` and epochs
    ``j0..j1-1`` repeat epoch ``j0 - 1``; the loop copies ``K`` and ``S`` of those epochs (a few
    numbers each), and the caller copies ``P`` (200 bytes a step) when it is first read.
    The lab's Riccati recursion reaches such a fixed point after about 120 epochs. The
    test ``test_periodic_shortcut_is_bitwise_the_full_recursion`` compares both paths
    bitwise. Returns the number of runs.
    """
    M = epochs.shape[0]
    P = P0.copy()
    T = np.zeros((5, 5))
    prior_prev = np.empty((5, 5))
    K = np.empty(3)
    prev_gap = -1
    nruns = 0
    j = 0
    k = 0
    while k < N:
        if j < M and k == epochs[j]:
            gap = (epochs[j + 1] if j + 1 < M else N) - k
            if shortcut and gap == prev_gap:
                same = True
                for a in range(5):
                    for b in range(5):
                        if P[a, b] != prior_prev[a, b]:
                            same = False
                if same:  # this and every following segment of this length repeat exactly
                    j1 = j + 1
                    while j1 < M and (epochs[j1 + 1] if j1 + 1 < M else N) - epochs[j1] == gap:
                        j1 += 1
                    k1 = epochs[j1] if j1 < M else N
                    runs[nruns, 0] = k
                    runs[nruns, 1] = k1
                    runs[nruns, 2] = j
                    runs[nruns, 3] = j1
                    nruns += 1
                    for jj in range(j, j1):  # the gains and S of the repeated epochs, here
                        for a in range(5):
                            K_out[jj, a, 0] = K_out[j - 1, a, 0]
                            K_out[jj, a, 1] = K_out[j - 1, a, 1]
                        for a in range(2):
                            S_out[jj, a, 0] = S_out[j - 1, a, 0]
                            S_out[jj, a, 1] = S_out[j - 1, a, 1]
                    k = k1
                    j = j1
                    continue  # P is still the prior of the epoch at k1
            prior_prev[:, :] = P
            prev_gap = gap
            for blk in range(2):  # the scalar Joseph update, derived in the docstring
                o = 3 * blk
                n = 3 - blk
                s_ = P[o, o] + Rd[blk, blk]  # (15) s = h' P h + r = P[o, o] + r
                for a in range(n):
                    K[a] = P[o + a, o] / s_  # (15) k = P h / s = P[:, o] / s
                for a in range(n):  # (17) P - k p' - p k' + s k k', p = P[:, o]
                    for b in range(n):
                        T[a, b] = (P[o + a, o + b] - K[a] * P[o + b, o] - P[o + a, o] * K[b]
                                   + s_ * K[a] * K[b])
                for a in range(n):
                    for b in range(n):
                        P[o + a, o + b] = T[a, b]
                    K_out[j, o + a, blk] = K[a]
                S_out[j, blk, blk] = s_
            j += 1
        P_out[k] = P
        for blk in range(2):  # (18b) P = Phi P Phi' + Gamma Qd Gamma', per block
            o = 3 * blk
            n = 3 - blk
            for a in range(n):  # T = Phi P
                for b in range(n):
                    acc = 0.0
                    for c in range(n):
                        acc += Phi[o + a, o + c] * P[o + c, o + b]
                    T[a, b] = acc
            for a in range(n):  # upper triangle of T Phi' + Q, mirrored (see the docstring)
                for b in range(a, n):
                    acc = Q[o + a, o + b]
                    for c in range(n):
                        acc += T[a, c] * Phi[o + b, o + c]
                    P[o + a, o + b] = acc
                    P[o + b, o + a] = acc
        k += 1
    return nruns



@njit(cache=True, inline="always")
def _blk_coeffs(Phi, Delta):  # pragma: no cover
    """The non-zero entries of the block model's ``Phi`` and ``Delta``, as scalars."""
    return (Phi[0, 0], Phi[0, 1], Phi[0, 2], Phi[1, 0], Phi[1, 1], Phi[1, 2],
            Phi[2, 0], Phi[2, 1], Phi[2, 2], Phi[3, 3], Phi[3, 4], Phi[4, 3], Phi[4, 4],
            Delta[0, 0], Delta[1, 0], Delta[2, 0], Delta[3, 1], Delta[4, 1])


@njit(cache=True, inline="always")
def _blk_update(K, j, n1, n2, x, v, b1, th, b2):  # pragma: no cover
    """(16) ``x + K (y - H x)`` on the blocks, from the innovations ``n1`` (x), ``n2`` (theta)."""
    return (x + K[j, 0, 0] * n1, v + K[j, 1, 0] * n1, b1 + K[j, 2, 0] * n1,
            th + K[j, 3, 1] * n2, b2 + K[j, 4, 1] * n2)


@njit(cache=True, inline="always")
def _blk_row(out, k, x, v, b1, th, b2):  # pragma: no cover
    """``out[k] = [x, v, b1, th, b2]``."""
    out[k, 0] = x
    out[k, 1] = v
    out[k, 2] = b1
    out[k, 3] = th
    out[k, 4] = b2


@njit(cache=True, inline="always")
def _blk_euler(c):  # pragma: no cover
    """True when the block model has forward Euler's pattern (lab eq. 11): ``Phi = I + hA``
    has ones on the diagonal of ``x, v, theta`` and zeros at ``[0, 2]``, ``[1, 0]``,
    ``[2, 0]``, ``[2, 1]``, ``[4, 3]``, and ``Delta = hB`` zeros at ``[0, 0]``, ``[2, 0]``,
    ``[4, 1]`` (``c`` from :func:`_blk_coeffs`)."""
    return (c[0] == 1.0 and c[2] == 0.0 and c[3] == 0.0 and c[4] == 1.0 and c[6] == 0.0
            and c[7] == 0.0 and c[9] == 1.0 and c[11] == 0.0 and c[13] == 0.0 and c[15] == 0.0
            and c[17] == 0.0)


@njit(cache=True, inline="always")
def _blk_predict(c, euler, x, v, b1, th, b2, a, w):  # pragma: no cover
    """(18a) ``Phi x + Delta u`` on the blocks (``c`` from :func:`_blk_coeffs`).

    With ``euler`` (:func:`_blk_euler`) the terms whose coefficient is exactly 0 or 1 are
    dropped: ``1 * x`` is ``x``, and adding ``0 * x`` (``+0.0`` for a finite ``x``) leaves a
    sum unchanged, so each row is the general row's sum, in the same order, bit for bit
    (tested). It halves the chain of dependent operations from one step to the next:
    ``v' = (v + c5 b1) + c14 a`` is two additions deep instead of a product and three
    additions. (The general row's ``0 * inf`` makes a NaN out of a diverged state: the
    sparse row keeps the ``inf``.)
    """
    if euler:
        return (x + c[1] * v,
                (v + c[5] * b1) + c[14] * a,
                c[8] * b1,
                (th + c[10] * b2) + c[16] * w,
                c[12] * b2)
    return (c[0] * x + c[1] * v + c[2] * b1 + c[13] * a,
            c[3] * x + c[4] * v + c[5] * b1 + c[14] * a,
            c[6] * x + c[7] * v + c[8] * b1 + c[15] * a,
            c[9] * th + c[10] * b2 + c[16] * w,
            c[11] * th + c[12] * b2 + c[17] * w)


@njit(cache=True, nogil=True, error_model="numpy")
def direct_block(Phi, Delta, K, x0, z0, u, y, epochs, x_out, z_out, innov_out, ins):  # pragma: no cover
    """:func:`~inscore.kalman.generic.state_loop` for the lab's block model (``H`` picks x and
    theta, ``Phi`` has the blocks ``[x, v, b1]``, ``[theta, b2]``), unrolled; with ``ins`` it
    also runs the free INS ``z`` (raw IMU, no aiding) in the same pass. Same arithmetic, in the
    same order, as the generic loop without its multiplications by structural zeros."""
    N = u.shape[0]
    M = epochs.shape[0]
    cf = _blk_coeffs(Phi, Delta)
    eu = _blk_euler(cf)
    x, v, b1, th, b2 = x0[0], x0[1], x0[2], x0[3], x0[4]
    zx, zv, zb1, zth, zb2 = z0[0], z0[1], z0[2], z0[3], z0[4]
    j = 0
    nxt = epochs[0] if M > 0 else -1
    for k in range(N):
        if k == nxt:
            n1 = y[j, 0] - x
            n2 = y[j, 1] - th
            innov_out[j, 0] = n1
            innov_out[j, 1] = n2
            x, v, b1, th, b2 = _blk_update(K, j, n1, n2, x, v, b1, th, b2)  # (16)
            j += 1
            nxt = epochs[j] if j < M else -1
        _blk_row(x_out, k, x, v, b1, th, b2)
        a = u[k, 0]
        w = u[k, 1]
        x, v, b1, th, b2 = _blk_predict(cf, eu, x, v, b1, th, b2, a, w)  # (18a)
        if ins:
            _blk_row(z_out, k, zx, zv, zb1, zth, zb2)
            zx, zv, zb1, zth, zb2 = _blk_predict(cf, eu, zx, zv, zb1, zth, zb2, a, w)


@njit(cache=True, nogil=True, error_model="numpy")
def feedforward_block(Phi, Delta, K, x0, z0, u, y, epochs, x_out, z_out, innov_out):  # pragma: no cover
    """Indirect filter, open loop, for the lab's block model in one pass: the free INS ``z``
    (raw IMU from ``z0``), the error state ``e = x - z`` estimated from ``dy = y - H z``
    (prior mean ``x0 - z0``, no input: ``e = Phi e``) and ``x_out = e + z``, ``z_out = z``.
    The same operations, in the same order, as the free INS, then :func:`direct_block` on
    ``dy`` with ``Delta = 0``, then ``e + z`` (tested bit for bit)."""
    N = u.shape[0]
    M = epochs.shape[0]
    cf = _blk_coeffs(Phi, Delta)
    eu = _blk_euler(cf)
    zx, zv, zb1, zth, zb2 = z0[0], z0[1], z0[2], z0[3], z0[4]
    ex, ev, eb1, eth, eb2 = x0[0] - zx, x0[1] - zv, x0[2] - zb1, x0[3] - zth, x0[4] - zb2
    j = 0
    nxt = epochs[0] if M > 0 else -1
    for k in range(N):
        if k == nxt:
            n1 = (y[j, 0] - zx) - ex  # innovation dy - H e, with dy = y - H z
            n2 = (y[j, 1] - zth) - eth
            innov_out[j, 0] = n1
            innov_out[j, 1] = n2
            ex, ev, eb1, eth, eb2 = _blk_update(K, j, n1, n2, ex, ev, eb1, eth, eb2)  # (16) on e
            j += 1
            nxt = epochs[j] if j < M else -1
        _blk_row(x_out, k, ex + zx, ev + zv, eb1 + zb1, eth + zth, eb2 + zb2)
        _blk_row(z_out, k, zx, zv, zb1, zth, zb2)
        ex, ev, eb1, eth, eb2 = _blk_predict(cf, eu, ex, ev, eb1, eth, eb2, 0.0, 0.0)  # e = Phi e
        zx, zv, zb1, zth, zb2 = _blk_predict(cf, eu, zx, zv, zb1, zth, zb2, u[k, 0], u[k, 1])


@njit(cache=True, nogil=True, error_model="numpy")
def mc_direct_block(Phi, Delta, K, x0, u, y, epochs, x_true, Pinv, Sinv,
                     nees_sum, se_sum, nis_sum):  # pragma: no cover
    """Monte Carlo over runs (block model): the direct filter's state recursion with the
    NEES, squared-error and NIS sums accumulated in the same pass, so no per-run
    estimate or error arrays are made. ``u, x_true (R, N, .)``, ``y (R, M, 2)``;
    ``Pinv (N, 5, 5)``, ``Sinv (M, 2, 2)`` are the (shared) inverse covariances."""
    R, N = u.shape[0], u.shape[1]
    M = epochs.shape[0]
    cf = _blk_coeffs(Phi, Delta)
    eu = _blk_euler(cf)
    e = np.empty(5)
    for r in range(R):
        x, v, b1, th, b2 = x0[0], x0[1], x0[2], x0[3], x0[4]
        j = 0
        nxt = epochs[0] if M > 0 else -1
        for k in range(N):
            if k == nxt:
                n1 = y[r, j, 0] - x
                n2 = y[r, j, 1] - th
                nis_sum[j] += (n1 * (Sinv[j, 0, 0] * n1 + Sinv[j, 0, 1] * n2)
                               + n2 * (Sinv[j, 1, 0] * n1 + Sinv[j, 1, 1] * n2))
                x, v, b1, th, b2 = _blk_update(K, j, n1, n2, x, v, b1, th, b2)  # (16)
                j += 1
                nxt = epochs[j] if j < M else -1
            e[0] = x_true[r, k, 0] - x
            e[1] = x_true[r, k, 1] - v
            e[2] = x_true[r, k, 2] - b1
            e[3] = x_true[r, k, 3] - th
            e[4] = x_true[r, k, 4] - b2
            q = 0.0
            for a in range(3):  # NEES, block [x, v, b1]
                acc = 0.0
                for c in range(3):
                    acc += Pinv[k, a, c] * e[c]
                q += e[a] * acc
            for a in range(3, 5):  # and block [theta, b2]
                acc = 0.0
                for c in range(3, 5):
                    acc += Pinv[k, a, c] * e[c]
                q += e[a] * acc
            nees_sum[k] += q
            for a in range(5):
                se_sum[k, a] += e[a] * e[a]
            a_ = u[r, k, 0]
            w = u[r, k, 1]
            x, v, b1, th, b2 = _blk_predict(cf, eu, x, v, b1, th, b2, a_, w)  # (18a)



@njit(cache=True, nogil=True, error_model="numpy")
def feedback_block(Phi, Delta, K, x0, u, y, epochs, x_out, innov_out):  # pragma: no cover
    """:func:`~inscore.kalman.generic.feedback_loop` for the lab's block model, unrolled: the INS
    ``z`` (IMU compensated by its bias estimates) and the error state ``e``, injected into ``z``
    after each update and reset to 0. Same arithmetic, in the same order, as the generic loop without its
    multiplications by structural zeros."""
    N = u.shape[0]
    M = epochs.shape[0]
    cf = _blk_coeffs(Phi, Delta)
    eu = _blk_euler(cf)
    zx, zv, zb1, zth, zb2 = x0[0], x0[1], x0[2], x0[3], x0[4]  # INS, from the prior mean
    ex, ev, eb1, eth, eb2 = 0.0, 0.0, 0.0, 0.0, 0.0  # error state dx = x - z, prior mean 0
    j = 0
    nxt = epochs[0] if M > 0 else -1
    for k in range(N):
        if k == nxt:
            n1 = y[j, 0] - (zx + ex)  # innovation dy - H e, with dy = y - H z
            n2 = y[j, 1] - (zth + eth)
            innov_out[j, 0] = n1
            innov_out[j, 1] = n2
            ex, ev, eb1, eth, eb2 = _blk_update(K, j, n1, n2, ex, ev, eb1, eth, eb2)  # (16) on e
            zx, zv, zb1, zth, zb2 = zx + ex, zv + ev, zb1 + eb1, zth + eth, zb2 + eb2  # inject
            ex, ev, eb1, eth, eb2 = 0.0, 0.0, 0.0, 0.0, 0.0  # and reset
            j += 1
            nxt = epochs[j] if j < M else -1
        _blk_row(x_out, k, zx + ex, zv + ev, zb1 + eb1, zth + eth, zb2 + eb2)
        a = u[k, 0]
        w = u[k, 1]
        zx, zv, zb1, zth, zb2 = _blk_predict(cf, eu, zx, zv, zb1, zth, zb2, a, w)  # INS mechanisation
        ex, ev, eb1, eth, eb2 = _blk_predict(cf, eu, ex, ev, eb1, eth, eb2, 0.0, 0.0)  # e = Phi e


@njit(cache=True, nogil=True, error_model="numpy")
def state_loop_batch(Phi, Delta, K, x0, u, y, epochs, x_out, innov_out):  # pragma: no cover
    """:func:`direct_block` over runs (block model): ``u (R, N, 2)``, ``y (R, M, 2)``,
    ``x_out (R, N, 5)``, ``innov_out (R, M, 2)``."""
    dummy = np.empty((0, 5))
    for r in range(u.shape[0]):
        direct_block(Phi, Delta, K, x0, x0, u[r], y[r], epochs, x_out[r], dummy,
                      innov_out[r], False)
