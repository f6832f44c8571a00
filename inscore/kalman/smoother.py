r"""Fixed-interval Rauch-Tung-Striebel smoother for the lab's model, input included.

The filter (lab eq. 14-18) gives at every step ``k`` the estimate from the data up to
``k``: ``x_hat[k], P[k]`` (posterior at aiding epochs, prior elsewhere). The smoother
runs backwards over the whole interval and gives the estimate from *all* the data,
past and future. With the filter's one-step prediction

.. math::

    \bar x_{k+1} &= \Phi \hat x_k + \Delta u_k                          && (18a) \\
    \bar P_{k+1} &= \Phi \hat P_k \Phi^T + \Gamma Q_d \Gamma^T           && (18b)

the RTS recursion, from :math:`x^s_{N-1} = \hat x_{N-1}`, :math:`P^s_{N-1} = \hat P_{N-1}`:

.. math::

    C_k &= \hat P_k \Phi^T \bar P_{k+1}^{-1}                             \\
    x^s_k &= \hat x_k + C_k (x^s_{k+1} - \bar x_{k+1})                   \\
    P^s_k &= \hat P_k + C_k (P^s_{k+1} - \bar P_{k+1}) C_k^T

The input enters through :math:`\bar x_{k+1}`: the IMU reading drives this model's
state (``v' = a_m - b1``), so a smoother that predicts with ``Phi x`` alone (FilterPy's
``rts_smoother``, which has no input) compares ``x_s[k+1]`` with the wrong prediction
and is biased. Here ``x_bar[k+1]`` is the filter's own prior, recovered exactly from the
estimate -- ``x_hat[k+1]`` between epochs, ``x_hat[k+1] - K nu`` at an epoch (eq. 16) --
so the smoother needs neither the input nor the mode: the three filter modes give the
same smoothed result. (Passing ``u`` computes ``Phi x_hat[k] + Delta u[k]`` instead.)

Cost: ``C_k`` and ``P^s`` depend on the model only, like the filter's covariance sequence:
they are computed once per model (and the epochs) and cached. ``C_k`` depends only on
``P[k]``, which repeats bitwise in the filter's steady state (every aiding period, or
every second one), so ``C`` is stored as a small table of distinct gains and an index per
step, and ``P_s`` is neither recomputed nor written once it repeats too (those rows are
written when the whole ``P_s`` is first read; its diagonal is read without them). The
per-run work is one compiled backward pass over the means.

References
----------
H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear dynamic
systems", AIAA Journal 3(8), 1965. S. Sarkka, *Bayesian Filtering and Smoothing*,
Cambridge 2013, sec. 8.2.
"""

from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..arrays import readonly
from ..caches import ByteLRU
from ..model.errors import InscoreValueError
from ..model.values import STATE_NAMES
from .smoother_kernels import cov_pass, distinct_steps, gains_table, mean_pass, mean_pass_blocks

__all__ = ["Smoothed", "smooth"]


class _Backward:
    """The data-independent part of a smoother pass, shared by every run of a model
    (read-only arrays). ``P_s`` is completed when first read: the steps of a long steady
    state repeat a row computed some aiding periods later (``cov_pass``), and are written
    only then (as the filter's :class:`~inscore.kalman.sequence.CovarianceSequence`)."""

    def __init__(self, index: np.ndarray, gains: np.ndarray, P_s: np.ndarray, src: np.ndarray,
                 starts: np.ndarray, sizes: np.ndarray):
        self.index = index
        """(N-1,) int32: row of ``gains`` (and ``terms``) used at step ``k``."""
        self.gains = gains
        """(U, n, n) the distinct smoother gains ``C``."""
        self.starts = starts
        """(B,) first state of each diagonal block that holds every non-zero gain."""
        self.sizes = sizes
        """(B,) the blocks' sizes."""
        self._P_s = P_s
        self._src = src  # P_s[k] == P_s[src[k]]; rows with src[k] != k are not written yet
        self._complete = bool(np.all(src == np.arange(src.shape[0])))
        self._variance: np.ndarray | None = None
        self._sigma: np.ndarray | None = None
        self._lock = threading.Lock()

    @property
    def P_s(self) -> np.ndarray:
        """(N, n, n) smoothed covariances (completed on first read; thread-safe)."""
        if not self._complete:
            with self._lock:
                if not self._complete:
                    P_s, src = self._P_s, self._src
                    todo = np.flatnonzero(src != np.arange(src.shape[0]))
                    frozen = not P_s.flags.writeable
                    P_s.flags.writeable = True  # P_s owns its memory
                    P_s[todo] = P_s[src[todo]]  # every src row is a computed one
                    P_s.flags.writeable = not frozen
                    self._complete = True
        return self._P_s

    def variance(self) -> np.ndarray:
        """(N, n) the diagonal of ``P_s`` (read-only, once), without completing ``P_s``."""
        with self._lock:
            if self._variance is None:
                src = self._src
                own = np.flatnonzero(src == np.arange(src.shape[0]))  # the computed rows
                full = np.empty(self._P_s.shape[:2])
                full[own] = np.einsum("kii->ki", self._P_s[own])
                d = np.take(full, src, axis=0)  # whole rows: faster than gathering the strided diagonal
                d.flags.writeable = False
                self._variance = d
            return self._variance

    def sigma(self) -> np.ndarray:
        """(N, n) ``sqrt(diag P_s)`` (read-only, once)."""
        if self._sigma is None:
            s = np.sqrt(self.variance())
            s.flags.writeable = False
            self._sigma = s
        return self._sigma

    @property
    def nbytes(self) -> int:
        """Bytes held (``P_s`` counted whole, as once it is read)."""
        return self._P_s.nbytes + self.gains.nbytes + self.index.nbytes + self._src.nbytes

    def freeze(self) -> None:
        """Make the arrays read-only (the cached parts are shared)."""
        for arr in (self.index, self.gains, self._P_s, self._src):
            arr.flags.writeable = False


@dataclass(frozen=True, eq=False)
class Smoothed:
    """A fixed-interval smoothed run: named, time-first arrays (``N`` samples)."""

    mode: str
    """The filter mode the estimate came from (the result does not depend on it)."""
    t: np.ndarray
    """(N,) times (s)."""
    x_s: np.ndarray
    """(N, 5) smoothed states ``[x, v, b1, theta, b2]`` (all the data)."""
    gain_index: np.ndarray
    """(N-1,) row of :attr:`gain_table` that is ``C[k]`` (read-only)."""
    gain_table: np.ndarray
    """(U, 5, 5) the distinct smoother gains (``U`` is small in the steady state)."""
    _backward: _Backward = field(repr=False)

    @property
    def P_s(self) -> np.ndarray:
        """(N, 5, 5) the covariances of :attr:`x_s` (read-only, shared by every run of the
        model; written in full when first read)."""
        return self._backward.P_s

    @property
    def variance(self) -> np.ndarray:
        """(N, 5) ``diag P_s``, the smoothed variances (read-only, shared; it does not write
        the whole ``P_s``: 40 bytes a step instead of 200)."""
        return self._backward.variance()

    @cached_property
    def C(self) -> np.ndarray:
        """(N-1, 5, 5) the smoother gains ``C_k = P_k Phi' Pbar_{k+1}^-1`` (made on first use)."""
        return self.gain_table[self.gain_index]

    @property
    def sigma_s(self) -> np.ndarray:
        """(N, 5) one-sigma of each smoothed state, ``sqrt(diag P_s)`` (read-only, shared)."""
        return self._backward.sigma()

    def arrays(self) -> dict[str, np.ndarray]:
        """``{"x_s": (N, 5), "P_s": (N, 5, 5)}``: the keys an NPZ export adds (``inscore run --smooth``)."""
        return {"x_s": self.x_s, "P_s": np.asarray(self.P_s)}

    def columns(self) -> dict[str, np.ndarray]:
        """CSV columns ``xs_<state>`` and ``sigma_s_<state>`` per state (one row per sample)."""
        out = {f"xs_{s}": self.x_s[:, i] for i, s in enumerate(STATE_NAMES)}
        out.update({f"sigma_s_{s}": self.sigma_s[:, i] for i, s in enumerate(STATE_NAMES)})
        return out


# --------------------------------------------------------------------------- covariance part
def _distinct_rows(P: np.ndarray, src: np.ndarray, period: int) -> tuple[np.ndarray, np.ndarray]:
    """``(index, roots)``: ``C[k] = C(P[src[roots[index[k]]]])`` for every ``k < N - 1``."""
    index = np.empty(src.shape[0] - 1, dtype=np.int32)
    count = distinct_steps(P, src, period, index)
    first = np.full(count, -1, dtype=np.int64)
    is_new = np.empty(index.shape[0], dtype=bool)
    is_new[0] = True
    if index.shape[0] > 1:
        is_new[1:] = index[1:] > np.maximum.accumulate(index)[:-1]
    first[index[is_new]] = np.flatnonzero(is_new)
    return index, first


def _blocks(gains, terms, P_last) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal blocks that hold every non-zero of the gains, the terms and ``P[N-1]``:
    the lab's ``[x, v, b1]``, ``[theta, b2]`` when its model has that structure."""
    n = P_last.shape[0]
    nz = np.any(gains != 0, axis=0) | np.any(terms != 0, axis=0) | (P_last != 0)
    starts, o = [], 0
    while o < n:  # grow a block until nothing couples it to the rest
        e = o + 1
        while e < n and (np.any(nz[o:e, e:]) or np.any(nz[e:, o:e])):
            e += 1
        starts.append((o, e - o))
        o = e
    arr = np.array(starts, dtype=np.int64)
    return arr[:, 0].copy(), arr[:, 1].copy()


def _backward(model, P: np.ndarray, src: np.ndarray, aid_index: np.ndarray) -> _Backward:
    """The covariance part from the filter's covariances ``P[src[k]]`` (step ``k``)."""
    N, n = src.shape[0], P.shape[1]
    if N < 2:
        P_s = np.array(P[src], dtype=float)
        return _Backward(index=np.zeros(0, np.int32), gains=np.zeros((0, n, n)), P_s=P_s,
                         src=np.arange(N), starts=np.zeros(1, np.int64), sizes=np.full(1, n, np.int64))
    gaps = np.diff(aid_index)
    period = int(np.argmax(np.bincount(gaps))) if gaps.size else 0
    index, roots = _distinct_rows(P, src, period)
    if period and roots.shape[0] > N // 4:  # the Riccati recursion may end in a 2-cycle of last bits
        index2, roots2 = _distinct_rows(P, src, 2 * period)
        if roots2.shape[0] < roots.shape[0]:
            index, roots, period = index2, roots2, 2 * period
    gains = np.empty((roots.shape[0], n, n))
    terms = np.empty_like(gains)
    gains_table(readonly(P[src[roots]]), readonly(np.arange(roots.shape[0]), np.int64), model.Phi,
                readonly(model.process_cov), gains, terms)
    P_last = np.ascontiguousarray(P[src[N - 1]], dtype=float)
    starts, sizes = _blocks(gains, terms, P_last)
    P_s = np.empty((N, n, n))  # rows a steady state repeats stay untouched (see cov_pass)
    src_s = np.empty(N, dtype=np.int64)
    cov_pass(P_last, index, gains, terms, starts, sizes, period, P_s, src_s)
    return _Backward(index=index, gains=gains, P_s=P_s, src=src_s, starts=starts, sizes=sizes)


#: The backward passes by model and epochs: 512 MiB and 16 when the engine is used alone, a share
#: of the process's budget under one (:mod:`inscore.caches`).
_CACHE = ByteLRU(max_bytes=512 * 2**20, max_entries=16, name="smoother")


def _cache_key(model, N: int, aid_index: np.ndarray) -> bytes:
    hsh = hashlib.blake2b(digest_size=20)
    for arr in (model.Phi, model.process_cov, model.H, model.Rd, model.P0, aid_index):
        arr = np.ascontiguousarray(arr)
        hsh.update(arr.tobytes())
        hsh.update(str(arr.shape).encode())
    hsh.update(str(N).encode())
    return hsh.digest()


def _backward_cached(model, estimate, aid_index: np.ndarray) -> _Backward:
    key = _cache_key(model, estimate.x_hat.shape[0], aid_index)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    seq: Any = getattr(estimate, "covariance", None)
    if hasattr(seq, "stored"):  # the filter's rows as stored: its repeats are not written out
        P, src = seq.stored()
    else:
        P = np.ascontiguousarray(estimate.P, dtype=float)
        src = np.arange(P.shape[0])
    back = _backward(model, P, src, aid_index)
    back.freeze()
    _CACHE.put(key, back, back.nbytes)
    return back


# --------------------------------------------------------------------------- public
def smooth(estimate, u: np.ndarray | None = None) -> Smoothed:
    r"""Fixed-interval RTS smoother of a filter run (equations in the module docstring).

    .. math::

        C_k = \hat P_k \Phi^T \bar P_{k+1}^{-1}, \quad
        x^s_k = \hat x_k + C_k (x^s_{k+1} - \bar x_{k+1}), \quad
        P^s_k = \hat P_k + C_k (P^s_{k+1} - \bar P_{k+1}) C_k^T,

    with :math:`\bar x_{k+1} = \Phi \hat x_k + \Delta u_k` (lab eq. 18a: the input is in).

    Parameters
    ----------
    estimate : Estimate
        From :func:`inscore.run_filter`, any mode (they give the same result).
    u : (N, 2) array, optional
        The input to predict with, ``x_bar[k+1] = Phi x_hat[k] + Delta u[k]``. By default the
        filter's own prior is recovered from the estimate (the same numbers, to rounding,
        with the simulation's ``u``); pass zeros to see what a smoother without the input
        (FilterPy's ``rts_smoother``) would do.

    Returns
    -------
    Smoothed
        ``x_s (N, 5)``, ``P_s (N, 5, 5)``, ``sigma_s (N, 5)``, the gains ``C (N-1, 5, 5)``.
    """
    model = estimate.model
    x_hat = readonly(estimate.x_hat)  # (the kernels' inputs: one type, inscore.arrays)
    N, n = x_hat.shape
    m = model.H.shape[0]
    aid = readonly(estimate.aid_index, np.int64)
    back = _backward_cached(model, estimate, aid)
    explicit = u is not None
    if explicit:
        u = readonly(u)
        if u.shape != (N, model.Delta.shape[1]):
            raise InscoreValueError(
                f"u has shape {u.shape}: it must be ({N}, {model.Delta.shape[1]}), one input per "
                "sample of the estimate.", "u")
        S, innov = readonly(np.zeros((0, m, m))), readonly(np.zeros((0, m)))
    else:
        u = readonly(np.zeros((0, model.Delta.shape[1])))
        S = readonly(estimate.S)
        innov = readonly(estimate.innovation)
    x_s = np.empty_like(x_hat)
    K = getattr(getattr(estimate, "covariance", None), "K", None)
    blocks = (not explicit and K is not None and K.shape == (aid.shape[0], 5, 2)
              and back.starts.tolist() == [0, 3] and back.sizes.tolist() == [3, 2])
    if N > 1 and blocks:  # the lab's blocks, the filter's own gains (no P read)
        mean_pass_blocks(x_hat, back.index, back.gains, readonly(K), innov, aid, x_s)
    elif N > 1:
        mean_pass(x_hat, back.index, back.gains, back.starts, back.sizes, readonly(estimate.P), S, innov,
                  aid, model.Phi, model.Delta, readonly(model.process_cov), model.H, u, explicit, x_s)
    else:
        x_s[:] = x_hat
    return Smoothed(mode=estimate.mode, t=estimate.t, x_s=x_s, gain_index=back.index,
                    gain_table=back.gains, _backward=back)


def clear_cache() -> None:
    """Forget every cached smoother covariance part."""
    _CACHE.clear()
