"""Quadratic forms ``v' C^-1 v``: the normalised innovation squared (NIS) every filter run
carries, and the batched general path that :func:`inscore.nees` shares.

They live with the filters because :func:`inscore.run_filter` computes the NIS of each run;
:mod:`inscore.evaluate.metrics` re-exports both with the other metrics.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..arrays import readonly

__all__ = ["nis", "quadratic_form"]


def quadratic_form(v: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``v' C^-1 v`` for stacks ``v (..., n)``, ``C (..., n, n)`` (a batched solve).

    The general path of :func:`inscore.nees` and :func:`nis`; a singular ``C`` falls back to
    the pseudo-inverse instead of raising.

    Parameters
    ----------
    v : ndarray, shape (..., n)
    C : ndarray, shape (..., n, n)

    Returns
    -------
    ndarray, shape (...)
    """
    try:
        sol = np.linalg.solve(C, v[..., None])[..., 0]
    except np.linalg.LinAlgError:
        sol = np.einsum("...ij,...j->...i", np.linalg.pinv(C), v)
    return np.einsum("...i,...i->...", v, sol)


@njit(cache=True, nogil=True, error_model="numpy")
def _nis_2x2(nu, S, out):  # pragma: no cover
    """``nu' S^-1 nu`` with the closed-form 2x2 inverse, the same expression as numpy's
    (a diverged run gives inf/nan, silently)."""
    for j in range(nu.shape[0]):
        a, b, c, d = S[j, 0, 0], S[j, 0, 1], S[j, 1, 0], S[j, 1, 1]
        n1, n2 = nu[j, 0], nu[j, 1]
        out[j] = (d * n1 * n1 - (b + c) * n1 * n2 + a * n2 * n2) / (a * d - b * c)


def nis(innovation: np.ndarray, S: np.ndarray) -> np.ndarray:
    """NIS ``nu' S^-1 nu`` per aiding epoch; ``(M,)``.

    For ``S (M, 2, 2)`` the closed-form 2x2 inverse in a compiled loop (no temporaries, and
    much faster than a batched solve); any other shape goes through :func:`quadratic_form`.
    """
    nu, S = np.asarray(innovation), np.asarray(S)
    if nu.shape[0] == 0:
        return np.zeros(0)
    if S.shape[-2:] == (2, 2) and S.ndim == 3 and nu.shape == (S.shape[0], 2):
        out = np.empty(nu.shape[0])
        _nis_2x2(readonly(nu), readonly(S), out)
        return out
    return quadratic_form(nu, S)
