"""The smoother's compiled loops (numba, ``cache=True``): the backward passes over the means
and the covariances, the table of distinct gains, and the steps whose filter covariance
repeats. The equations are in :mod:`inscore.kalman.smoother`; these only evaluate them fast."""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["CYCLE_MAX", "cov_pass", "distinct_steps", "gain_times_innovation", "gains_table", "mean_pass",
           "mean_pass_blocks"]

#: The longest cycle (in aiding periods) in which :func:`cov_pass` looks for the smoothed
#: covariances' bitwise steady state (the search stops at the first differing number, so
#: trying many strides costs little while the recursion is still converging).
CYCLE_MAX = 64


@njit(cache=True, nogil=True, error_model="numpy")
def gain_times_innovation(P_before, Phi, GQG, H, S, nu, out):  # pragma: no cover
    """``K nu = Pbar H' S^-1 nu`` (15) with ``Pbar = Phi P_before Phi' + GQG`` (18b): the update's
    correction ``x_hat - x_bar``, from the stored covariances (``S^-1 nu`` by elimination)."""
    n, m = Phi.shape[0], H.shape[0]
    T = np.empty((n, n))
    Pb = np.empty((n, n))
    for a in range(n):
        for b in range(n):
            acc = 0.0
            for c in range(n):
                acc += Phi[a, c] * P_before[c, b]
            T[a, b] = acc
    for a in range(n):
        for b in range(n):
            acc = GQG[a, b]
            for c in range(n):
                acc += T[a, c] * Phi[b, c]
            Pb[a, b] = acc
    A = S.copy()  # solve S z = nu, Gauss-Jordan with partial pivoting (m is 2)
    z = nu.copy()
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        for q in range(m):
            A[c, q], A[p, q] = A[p, q], A[c, q]
        z[c], z[p] = z[p], z[c]
        for r in range(m):
            if r != c:
                f = A[r, c] / A[c, c]
                for q in range(m):
                    A[r, q] -= f * A[c, q]
                z[r] -= f * z[c]
    for c in range(m):
        z[c] /= A[c, c]
    for a in range(n):  # Pbar H' z
        acc = 0.0
        for i in range(m):
            hz = 0.0
            for c in range(n):
                hz += Pb[a, c] * H[i, c]
            acc += hz * z[i]
        out[a] = acc


@njit(cache=True, nogil=True, error_model="numpy")
def mean_pass(x_hat, index, gains, starts, sizes, P, S, innov, epochs, Phi, Delta, GQG, H, u,
              explicit, x_s):  # pragma: no cover
    """Backward RTS pass over the means: ``x_s[k] = x_hat[k] + C_k (x_s[k+1] - x_bar[k+1])``.

    ``x_bar[k+1]`` is ``Phi x_hat[k] + Delta u[k]`` (18a) with ``explicit``, else the
    filter's prior recovered from the estimate: ``x_hat[k+1] - K_j nu_j`` (16) at the
    epoch ``j`` at ``k+1``, ``x_hat[k+1]`` elsewhere. ``C`` is non-zero only on the diagonal
    blocks ``starts[b]:starts[b] + sizes[b]``."""
    N, n = x_hat.shape
    m = Delta.shape[1]
    r = np.empty(n)
    corr = np.empty(n)
    j = epochs.shape[0] - 1
    for a in range(n):
        x_s[N - 1, a] = x_hat[N - 1, a]
    for k in range(N - 2, -1, -1):
        if explicit:
            for a in range(n):  # (18a) x_bar = Phi x_hat + Delta u
                acc = 0.0
                for c in range(n):
                    acc += Phi[a, c] * x_hat[k, c]
                for i in range(m):
                    acc += Delta[a, i] * u[k, i]
                r[a] = x_s[k + 1, a] - acc
        else:
            for a in range(n):
                r[a] = x_s[k + 1, a] - x_hat[k + 1, a]
            while j >= 0 and epochs[j] > k + 1:
                j -= 1
            if j >= 0 and epochs[j] == k + 1:  # (16) x_bar = x_hat - K nu
                gain_times_innovation(P[k], Phi, GQG, H, S[j], innov[j], corr)
                for a in range(n):
                    r[a] += corr[a]
        g = index[k]
        for blk in range(starts.shape[0]):  # x_s = x_hat + C (x_s+ - x_bar+), C block-diagonal
            o = starts[blk]
            w = sizes[blk]
            for a in range(o, o + w):
                acc = x_hat[k, a]
                for c in range(o, o + w):
                    acc += gains[g, a, c] * r[c]
                x_s[k, a] = acc


@njit(cache=True, nogil=True, error_model="numpy")
def cov_pass(P_last, index, gains, terms, starts, sizes, period, P_s, src):  # pragma: no cover
    """Backward RTS pass over the covariances: ``P_s[k] = (P_k - C_k Pbar_{k+1} C_k') +
    C_k P_s[k+1] C_k'``, the bracket precomputed per distinct gain (``terms``), on the
    diagonal blocks ``starts[b]:starts[b] + sizes[b]`` (everything else is zero).

    Once ``P_s[k]`` equals ``P_s[k + M]`` bitwise for a stride ``M`` of one to
    :data:`CYCLE_MAX` aiding periods (the backward recursion's steady state; in its last bits
    it may cycle: 1e6 steps at h = 1 ms repeat every 3, 21 or 42 periods for T1 = 0.5, 0.6
    and 0.8 s), every earlier step whose gain repeats the one ``M`` later repeats its ``P_s``
    too (the same arithmetic on the same numbers, by induction): it is not recomputed and not
    even written. ``src[k]`` is the row
    of ``P_s`` that holds step ``k``'s value (``k`` itself where it was computed), so the 200
    bytes a step of a long steady state touch no fresh memory until someone reads the whole
    ``P_s``. Returns the number of such steps."""
    N, n = P_s.shape[0], P_s.shape[1]
    T = np.empty((n, n))
    P_s[N - 1] = P_last
    src[N - 1] = N - 1
    copied = 0
    repeating = False
    stride = period
    for k in range(N - 2, -1, -1):
        g = index[k]
        if repeating and index[k + stride] == g:
            src[k] = src[k + stride]
            copied += 1
            continue
        repeating = False
        src[k] = k
        nxt = src[k + 1]
        P_s[k] = 0.0
        for blk in range(starts.shape[0]):
            o = starts[blk]
            w = sizes[blk]
            for a in range(o, o + w):
                for b in range(o, o + w):
                    acc = 0.0
                    for c in range(o, o + w):
                        acc += gains[g, a, c] * P_s[nxt, c, b]
                    T[a, b] = acc
            for a in range(o, o + w):
                for b in range(a, o + w):
                    acc = terms[g, a, b]
                    for c in range(o, o + w):
                        acc += T[a, c] * gains[g, b, c]
                    P_s[k, a, b] = acc
                    P_s[k, b, a] = acc
        if period == 0 or k + period >= N - 1:
            continue
        # Look for a cycle only once P_s is within rounding of its value a period later.
        q = src[k + period]
        big, diff = 0.0, 0.0
        for a in range(n):
            for b in range(n):
                big = max(big, abs(P_s[k, a, b]))
                diff = max(diff, abs(P_s[k, a, b] - P_s[q, a, b]))
        if diff > 1e-12 * big:
            continue
        for m in range(1, CYCLE_MAX + 1):
            stride = m * period
            if k + stride >= N - 1:
                break
            if index[k + stride] != g:
                continue
            repeating = True
            q = src[k + stride]
            for a in range(n):
                for b in range(n):
                    if P_s[k, a, b] != P_s[q, a, b]:
                        repeating = False
                        break
                if not repeating:
                    break
            if repeating:
                break
    return copied


@njit(cache=True, nogil=True)
def distinct_steps(P, src, period, index):  # pragma: no cover
    """``index[k]`` numbers the distinct ``P[k]`` (``k < N-1``) along chains ``k, k - period``:
    a step whose ``P`` equals bitwise the one ``period`` before reuses its number (``C_k``
    depends on ``P[k]`` alone). Step ``k``'s covariance is row ``src[k]`` of ``P``
    (:meth:`~inscore.kalman.sequence.CovarianceSequence.stored`: the filter's repeated rows
    need not be written). Returns the number of distinct entries; ``index`` also tells the
    first step of each."""
    n_k = index.shape[0]
    n = P.shape[1]
    count = 0
    for k in range(n_k):
        same = period > 0 and k >= period
        if same:
            i, j = src[k], src[k - period]
            # i == j: the filter stored one row for both steps (its own repeat), so they are
            # equal without reading P (a long steady state reads no memory here)
            for a in range(n if i != j else 0):
                for b in range(n):
                    if P[i, a, b] != P[j, a, b]:
                        same = False
                        break
                if not same:
                    break
        if same:
            index[k] = index[k - period]
        else:
            index[k] = count
            count += 1
    return count


@njit(cache=True, nogil=True, error_model="numpy")
def gains_table(P, roots, Phi, GQG, gains, terms):  # pragma: no cover
    """For each distinct step ``k = roots[g]``: ``C = P_k Phi' Pbar^-1`` with
    ``Pbar = Phi P_k Phi' + GQG`` (18b), by solving ``Pbar C' = Phi P_k`` (Gauss-Jordan,
    partial pivoting), and ``terms = P_k - C Pbar C'``."""
    n = Phi.shape[0]
    B = np.empty((n, n))
    Pb = np.empty((n, n))
    A = np.empty((n, n))
    for g in range(roots.shape[0]):
        k = roots[g]
        for a in range(n):  # B = Phi P
            for b in range(n):
                acc = 0.0
                for c in range(n):
                    acc += Phi[a, c] * P[k, c, b]
                B[a, b] = acc
        for a in range(n):  # Pbar = B Phi' + GQG
            for b in range(n):
                acc = GQG[a, b]
                for c in range(n):
                    acc += B[a, c] * Phi[b, c]
                Pb[a, b] = acc
                A[a, b] = acc
        for c in range(n):  # A X = B, X = C'
            p = c
            for r in range(c + 1, n):
                if abs(A[r, c]) > abs(A[p, c]):
                    p = r
            if p != c:
                for q in range(n):
                    A[c, q], A[p, q] = A[p, q], A[c, q]
                    B[c, q], B[p, q] = B[p, q], B[c, q]
            piv = A[c, c]
            for r in range(n):
                if r != c and A[r, c] != 0.0:
                    f = A[r, c] / piv
                    for q in range(n):
                        A[r, q] -= f * A[c, q]
                        B[r, q] -= f * B[c, q]
        for a in range(n):
            for b in range(n):
                gains[g, b, a] = B[a, b] / A[a, a]
        for a in range(n):  # terms = P - C Pbar C'
            for b in range(n):
                acc = 0.0
                for c in range(n):
                    acc += gains[g, a, c] * Pb[c, b]
                A[a, b] = acc
        for a in range(n):
            for b in range(a, n):
                acc = P[k, a, b]
                for c in range(n):
                    acc -= A[a, c] * gains[g, b, c]
                terms[g, a, b] = acc
                terms[g, b, a] = acc


@njit(cache=True, nogil=True, error_model="numpy")
def mean_pass_blocks(x_hat, index, gains, K, innov, epochs, x_s):  # pragma: no cover
    """:func:`mean_pass` for the lab's block model (``C`` on ``[x, v, b1]``, ``[theta, b2]``)
    with the filter's prior recovered from the filter's own gains: ``x_bar = x_hat - K nu``
    (16), ``K (M, 5, 2)`` as the filter used it, instead of recomputing ``K nu`` from ``P``.
    Unrolled; the previous smoothed row is kept in registers."""
    N = x_hat.shape[0]
    j = epochs.shape[0] - 1
    s0, s1, s2, s3, s4 = x_hat[N - 1, 0], x_hat[N - 1, 1], x_hat[N - 1, 2], x_hat[N - 1, 3], x_hat[N - 1, 4]
    x_s[N - 1, 0], x_s[N - 1, 1], x_s[N - 1, 2], x_s[N - 1, 3], x_s[N - 1, 4] = s0, s1, s2, s3, s4
    h0, h1, h2, h3, h4 = s0, s1, s2, s3, s4  # x_hat[k + 1]
    for k in range(N - 2, -1, -1):
        r0, r1, r2, r3, r4 = s0 - h0, s1 - h1, s2 - h2, s3 - h3, s4 - h4
        while j >= 0 and epochs[j] > k + 1:
            j -= 1
        if j >= 0 and epochs[j] == k + 1:  # (16) x_bar = x_hat - K nu: r = x_s - x_hat + K nu
            n1, n2 = innov[j, 0], innov[j, 1]
            r0 += K[j, 0, 0] * n1 + K[j, 0, 1] * n2
            r1 += K[j, 1, 0] * n1 + K[j, 1, 1] * n2
            r2 += K[j, 2, 0] * n1 + K[j, 2, 1] * n2
            r3 += K[j, 3, 0] * n1 + K[j, 3, 1] * n2
            r4 += K[j, 4, 0] * n1 + K[j, 4, 1] * n2
        g = index[k]
        h0, h1, h2, h3, h4 = x_hat[k, 0], x_hat[k, 1], x_hat[k, 2], x_hat[k, 3], x_hat[k, 4]
        s0 = h0 + gains[g, 0, 0] * r0 + gains[g, 0, 1] * r1 + gains[g, 0, 2] * r2
        s1 = h1 + gains[g, 1, 0] * r0 + gains[g, 1, 1] * r1 + gains[g, 1, 2] * r2
        s2 = h2 + gains[g, 2, 0] * r0 + gains[g, 2, 1] * r1 + gains[g, 2, 2] * r2
        s3 = h3 + gains[g, 3, 3] * r3 + gains[g, 3, 4] * r4
        s4 = h4 + gains[g, 4, 3] * r3 + gains[g, 4, 4] * r4
        x_s[k, 0], x_s[k, 1], x_s[k, 2], x_s[k, 3], x_s[k, 4] = s0, s1, s2, s3, s4
