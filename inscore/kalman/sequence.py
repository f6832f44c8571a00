"""The covariance and gain sequence of a model, computed once and shared (eq. 15, 17, 18b).

The covariance recursion does not depend on the data (``u``, ``y``), only on the model and
the aiding epochs, so it is computed on its own and cached: the three filter modes, a new
seed and every Monte Carlo run of the same model reuse one sequence. The cache is
single-flight: a second caller asking for a key being computed waits for that result.
"""

from __future__ import annotations

import hashlib
import threading

import numpy as np

from ..arrays import readonly
from ..caches import ByteLRU
from .kernels import cov_blocks
from .reference import reference_sequence

__all__ = [
    "BLOCKS",
    "CovarianceSequence",
    "clear_cache",
    "compute_sequence",
    "covariance_sequence",
    "is_block_model",
]

#: The lab model's blocks and the state each block's measurement observes (its first).
BLOCKS = (np.array([0, 1, 2]), np.array([3, 4]))


class CovarianceSequence:
    """The data-independent part of a filter run (read-only arrays ``P``, ``K``, ``S``).

    ``P`` is completed when first read. Once the Riccati recursion is at a bitwise fixed
    point (:func:`~inscore.kalman.kernels.cov_blocks`), the rest of ``P`` is copies of one
    segment: those copies (200 bytes a step, most of a run's memory traffic) are made by the
    first reader of :attr:`P`, not by every :func:`covariance_sequence`, so a run whose
    ``P`` nobody reads never writes them (the free INS is lazy for the same reason).
    ``K`` and ``S`` (one entry per aiding epoch) are complete from the start.
    """

    def __init__(self, P: np.ndarray, K: np.ndarray, S: np.ndarray, repeats=()):
        self._P = P
        self.K = K
        """(M, n, m) gains at the aiding epochs."""
        self.S = S
        """(M, m, m) innovation covariances at the aiding epochs."""
        self._repeats = tuple(repeats)  # (k0, k1, gap): P[k0:k1] repeats P[k0 - gap:k0]
        self._lock = threading.Lock()
        self._diagonal: np.ndarray | None = None

    @property
    def P(self) -> np.ndarray:
        """(N, n, n) covariance: posterior at aiding epochs, prior elsewhere (completed when
        first read; thread-safe)."""
        if self._repeats:
            with self._lock:
                if self._repeats:
                    P = self._P
                    frozen = not P.flags.writeable
                    P.flags.writeable = True  # P owns its memory: it may be made writable again
                    _fill_repeats(P, self._repeats)
                    P.flags.writeable = not frozen
                    self._repeats = ()
        return self._P

    def source_rows(self, index) -> np.ndarray:
        """The rows of ``P`` already written that hold the covariances of rows ``index``: each
        row inside a repeated run maps to its copy's original (the same index where ``P``
        is written)."""
        src = np.array(index, dtype=np.int64)
        for k0, k1, gap in self._repeats:
            inside = (src >= k0) & (src < k1)
            src[inside] = k0 - gap + (src[inside] - k0) % gap
        return src

    def stored(self) -> tuple[np.ndarray, np.ndarray]:
        """``(P_rows, src)`` without completing ``P``: the array that holds the rows written
        so far, and for every step ``k`` the row of it that holds ``P[k]``
        (``P[k] == P_rows[src[k]]`` bitwise). Rows of ``P_rows`` that ``src`` never names may
        be unwritten: read it only through ``src`` (the smoother's covariance part does)."""
        with self._lock:
            src = np.arange(self._P.shape[0])
            # source_rows on every row, as broadcast copies: a repeated run names the gap
            # written rows before it over and over (one copy per run, no mask over every row)
            _fill_repeats(src, self._repeats)
            return self._P, src

    def rows(self, index) -> np.ndarray:
        """``P[index]`` (a new array; ``index``: anything that indexes the rows, a slice
        included), without completing ``P``: e.g. NEES on a subsample."""
        idx = np.arange(self._P.shape[0])[index]
        with self._lock:
            return self._P[self.source_rows(idx) if self._repeats else idx]

    def diagonal(self) -> np.ndarray:
        """(N, n) the diagonal of ``P``, the variances (read-only, computed once).

        It does not complete ``P``: it gathers the diagonal of the written rows (40 bytes a
        step, where completing ``P`` writes 200 to pages never touched before, whose first
        touch costs more than the copy itself)."""
        with self._lock:
            if self._diagonal is None:
                diag = np.einsum("kii->ki", self._P)  # a strided view
                d = np.empty(diag.shape)
                start = 0
                for k0, k1, _gap in self._repeats:  # the written rows, then P's copies on 5 numbers a step
                    d[start:k0] = diag[start:k0]
                    start = k1
                d[start:] = diag[start:]
                _fill_repeats(d, self._repeats)
                d.flags.writeable = False
                self._diagonal = d
            return self._diagonal

    @property
    def complete(self) -> bool:
        """True once every row of ``P`` is written (after the first read of :attr:`P`)."""
        return not self._repeats

    @property
    def nbytes(self) -> int:
        """Bytes of ``P``, ``K``, ``S`` and, once made, the diagonal (without completing ``P``)."""
        diag = 0 if self._diagonal is None else self._diagonal.nbytes
        return self._P.nbytes + self.K.nbytes + self.S.nbytes + diag

    def freeze(self) -> None:
        """Make the arrays read-only (the cached sequences are shared)."""
        for arr in (self._P, self.K, self.S):
            arr.flags.writeable = False


def _fill_repeats(arr: np.ndarray, repeats) -> None:
    """Write the repeated runs of a per-step array (``arr[k0:k1]`` repeats ``arr[k0 - gap:k0]``)
    as broadcast copies, at memory speed."""
    for k0, k1, gap in repeats:
        whole = (k1 - k0) // gap
        arr[k0:k0 + whole * gap].reshape(whole, gap, *arr.shape[1:])[:] = arr[k0 - gap:k0]
        arr[k0 + whole * gap:k1] = arr[k0 - gap:k0 - gap + (k1 - k0 - whole * gap)]


def _off_blocks() -> np.ndarray:
    mask = np.ones((5, 5), dtype=bool)
    for b in BLOCKS:
        mask[np.ix_(b, b)] = False
    return mask


_OFF_BLOCKS = _off_blocks()  # True outside the blocks
_H_BLOCKS = np.array([[1, 0, 0, 0, 0], [0, 0, 0, 1, 0]], dtype=float)


def is_block_model(model) -> bool:
    """True when ``model`` has the lab's structure that the fast loops exploit: blocks
    ``[x, v, b1]`` and ``[theta, b2]`` in ``Phi``, ``Gamma Qd Gamma'`` and ``P0``, ``H``
    picking ``x`` and ``theta``, diagonal ``Rd``."""
    if model.Phi.shape != (5, 5) or model.H.shape != (2, 5) or model.P0.shape != (5, 5):
        return False
    return bool(np.array_equal(model.H, _H_BLOCKS) and not model.Phi[_OFF_BLOCKS].any()
                and not model.process_cov[_OFF_BLOCKS].any() and not model.P0[_OFF_BLOCKS].any()
                and model.Rd[0, 1] == 0 and model.Rd[1, 0] == 0)


#: The sequences by model and epochs: 512 MiB and 16 sequences when the engine is used alone,
#: a share of the process's budget under one (:mod:`inscore.caches`). ``_CACHE_LOCK`` guards the
#: look-up together with the computations in flight.
_CACHE = ByteLRU(max_bytes=512 * 2**20, max_entries=16, name="covariance")
_CACHE_LOCK = threading.Lock()


def _key(model, N, aid_index, gaps) -> bytes:
    """Digest of the model's matrices, ``N`` and the epochs. The epochs enter in run-length
    form (the first epoch, then where the gap between epochs changes and to what): the
    same information as the array, a few numbers instead of 8 bytes an epoch to hash."""
    hsh = hashlib.blake2b(digest_size=20)
    for arr in (model.Phi, model.process_cov, model.H, model.Rd, model.P0):
        hsh.update(np.ascontiguousarray(arr).tobytes())
        hsh.update(str(arr.shape).encode())
    change = np.flatnonzero(gaps[1:] != gaps[:-1]) + 1  # gaps[change[i]] starts a new run
    first = aid_index[:1]
    for arr in (first, gaps[:1], change, gaps[change]):
        hsh.update(np.ascontiguousarray(arr, dtype=np.int64).tobytes())
        hsh.update(str(arr.shape).encode())
    hsh.update(f"{N} {aid_index.shape[0]}".encode())
    return hsh.digest()


def compute_sequence(model, N: int, aid_index, shortcut: bool = True) -> CovarianceSequence:
    """The covariance/gain sequence of :func:`covariance_sequence`, computed now (no cache).

    ``shortcut=False`` runs every step of the recursion (the fixed-point shortcut off),
    for tests that compare the two bitwise. The cached function calls this one by its
    module-global name, so a test may wrap it to count computations.
    """
    aid_index = readonly(aid_index, np.int64)  # (one type for the kernel: inscore.arrays)
    M = aid_index.shape[0]
    if not is_block_model(model):
        ref = reference_sequence(model, N, aid_index)
        return CovarianceSequence(ref["P"], ref["K"], ref["S"])
    P_out = np.empty((N, 5, 5))  # every row is written by the kernel or by CovarianceSequence.P
    K_out = np.zeros((M, 5, 2))
    S_out = np.zeros((M, 2, 2))
    runs = np.empty((max(M, 1), 4), dtype=np.int64)
    nruns = cov_blocks(model.Phi, readonly(model.process_cov), model.Rd, model.P0,
                        aid_index, N, P_out, K_out, S_out, shortcut, runs)
    repeats = []
    for k0, k1, j0, _j1 in runs[:nruns]:  # K and S are complete; P's copies when P is first read
        gap = int(aid_index[j0 + 1] - aid_index[j0]) if j0 + 1 < M else int(k1 - k0)
        repeats.append((int(k0), int(k1), gap))
    return CovarianceSequence(P_out, K_out, S_out, repeats)


class _Flight:
    """One computation of a key in progress: later callers wait on ``done``."""

    def __init__(self) -> None:
        self.done = threading.Event()
        self.result: CovarianceSequence | None = None
        self.error: BaseException | None = None


_INFLIGHT: dict[bytes, _Flight] = {}


def covariance_sequence(model, N: int, aid_index) -> CovarianceSequence:
    """Covariances ``P (N, 5, 5)``, gains ``K (M, 5, 2)`` and ``S (M, 2, 2)`` of ``model``
    for ``N`` steps with updates at ``aid_index``.

    Cached by the model's matrices and the epochs (used alone: up to 512 MiB in all, 256 MiB
    or 1.3e6 steps per sequence; under a memory budget, :mod:`inscore.caches`, a share of
    it): a new seed, another filter mode or another Monte Carlo run
    reuses it. Single-flight:
    while one thread computes a key, another asking for the same key waits for that
    result instead of computing it again (different keys compute in parallel; the
    compiled loop releases the GIL). The arrays are read-only; copy them to modify.
    """
    aid_index = np.ascontiguousarray(aid_index, dtype=np.int64)
    gaps = np.diff(aid_index)
    if aid_index.size and (aid_index[0] < 0 or aid_index[-1] >= N or (gaps.size and gaps.min() <= 0)):
        raise ValueError("aid_index must be strictly increasing indices in [0, N)")
    key = _key(model, N, aid_index, gaps)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            return hit
        waiting = _INFLIGHT.get(key)
        if waiting is None:
            flight = _INFLIGHT[key] = _Flight()
    if waiting is not None:
        waiting.done.wait()
        if waiting.error is not None:
            raise waiting.error
        assert waiting.result is not None  # the leader sets a result or an error
        return waiting.result
    try:
        seq = compute_sequence(model, N, aid_index)
        seq.freeze()
        flight.result = seq
    except BaseException as exc:
        flight.error = exc
        raise
    finally:
        with _CACHE_LOCK:
            if flight.result is not None:
                _store(key, flight.result)
            del _INFLIGHT[key]
        flight.done.set()
    return seq


def _store(key: bytes, seq: CovarianceSequence) -> None:
    """Cache ``seq`` (the caller holds the lock); the oldest entries go first. Used alone, up
    to 256 MiB a sequence: a 1e6-step run (200 MB) is kept, so a new seed or mode does not
    fault in and recompute 200 MB (benchmarks/engine.py)."""
    _CACHE.put(key, seq, seq.nbytes)


def clear_cache() -> None:
    """Forget every cached covariance sequence."""
    with _CACHE_LOCK:
        _CACHE.clear()
