r"""Accuracy and consistency metrics: RMSE, NEES, NIS and their chi-square bounds.

* NEES (normalised estimation error squared) ``e' P^-1 e`` with ``e = x - x_hat``
  needs the truth; for a consistent filter it is chi-square with ``n = 5``
  degrees of freedom, its average over ``R`` runs is chi-square(``R n``) / ``R``.
* NIS (normalised innovation squared) ``nu' S^-1 nu`` needs no truth; chi-square
  with ``m = 2`` degrees of freedom (``m`` = the number of measurements).

The NIS kernel and the general quadratic form are :mod:`inscore.kalman.quadratic`'s (every
filter run computes its NIS) and are re-exported here with the other metrics.

References: Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, Wiley 2001, sec. 5.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..arrays import readonly
from ..kalman.quadratic import nis, quadratic_form
from ..model.errors import InscoreValueError

__all__ = ["Summary", "chi2_bounds", "fraction_inside", "nees", "nis", "quadratic_form", "rmse",
           "summarize"]


def rmse(x_true: np.ndarray, x_hat: np.ndarray, axis: int = 0) -> np.ndarray:
    """Root-mean-square error along ``axis`` (default: over time, one value per state)."""
    e = np.asarray(x_true) - np.asarray(x_hat)
    return np.sqrt(np.mean(e * e, axis=axis))


@njit(cache=True, nogil=True, error_model="numpy")
def _nees_blocks(e, P, out):  # pragma: no cover
    """``e' P^-1 e`` for the lab's block-diagonal ``P`` (blocks [0:3], [3:5]) by Cholesky.
    Returns False (and stops) at the first ``P`` with a non-zero entry outside the blocks."""
    for k in range(e.shape[0]):
        for a in range(3):
            for b in range(3, 5):
                if P[k, a, b] != 0.0 or P[k, b, a] != 0.0:
                    return False
        # 3x3 block: P = L L', then |L^-1 e|^2
        l00 = np.sqrt(P[k, 0, 0])
        l10 = P[k, 1, 0] / l00
        l20 = P[k, 2, 0] / l00
        l11 = np.sqrt(P[k, 1, 1] - l10 * l10)
        l21 = (P[k, 2, 1] - l20 * l10) / l11
        l22 = np.sqrt(P[k, 2, 2] - l20 * l20 - l21 * l21)
        z0 = e[k, 0] / l00
        z1 = (e[k, 1] - l10 * z0) / l11
        z2 = (e[k, 2] - l20 * z0 - l21 * z1) / l22
        # 2x2 block
        m00 = np.sqrt(P[k, 3, 3])
        m10 = P[k, 4, 3] / m00
        m11 = np.sqrt(P[k, 4, 4] - m10 * m10)
        w0 = e[k, 3] / m00
        w1 = (e[k, 4] - m10 * w0) / m11
        out[k] = z0 * z0 + z1 * z1 + z2 * z2 + w0 * w0 + w1 * w1
    return True


def nees(x_true: np.ndarray, x_hat: np.ndarray, P: np.ndarray) -> np.ndarray:
    """NEES ``e' P^-1 e`` per sample, ``e = x_true - x_hat``; ``(N,)`` or ``(R, N)``.

    For the lab's block-diagonal ``P (N, 5, 5)`` a compiled Cholesky loop (much faster than a
    batched solve, and no temporaries); any other shape or structure goes through
    :func:`~inscore.kalman.quadratic.quadratic_form` (:func:`numpy.linalg.solve`).
    """
    e = np.asarray(x_true, dtype=float) - np.asarray(x_hat, dtype=float)
    P = np.asarray(P, dtype=float)
    if e.ndim == 2 and e.shape[1] == 5 and P.shape == (e.shape[0], 5, 5):
        out = np.empty(e.shape[0])
        if _nees_blocks(readonly(e), readonly(P), out) and np.all(
                np.isfinite(out)):
            return out
    return quadratic_form(e, P)


def chi2_bounds(dof: int, runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided ``confidence`` band of the ``runs``-run average of a chi-square(``dof``)
    statistic: ``chi2.ppf([a/2, 1 - a/2], runs * dof) / runs``.

    Computed as scipy.stats computes ``chi2.ppf(p, k)`` (its ``chi2_gen._ppf``:
    ``2 * gammaincinv(k / 2, p)``, the same bits), from scipy.special: every dashboard page
    draws these bounds, and a server process then starts without importing scipy.stats, the
    slowest part of scipy to import. scipy.special itself is imported on the first call."""
    if not 0.0 < confidence < 1.0:
        raise InscoreValueError(f"confidence = {confidence!r} is not allowed: it must be between 0 and 1.",
                                "confidence")
    k = runs * dof
    if not k > 0:
        raise InscoreValueError(f"runs * dof = {runs!r} * {dof!r} is not allowed: it must be > 0.", "dof")
    from scipy.special import gammaincinv

    alpha = 1.0 - confidence
    lo, hi = 2.0 * gammaincinv(k / 2, np.array([alpha / 2, 1 - alpha / 2])) / runs
    return float(lo), float(hi)


def fraction_inside(values: np.ndarray, bounds: tuple[float, float]) -> float:
    """Fraction of ``values`` inside ``[lo, hi]`` (NaN for no values)."""
    values = np.asarray(values)
    if values.size == 0:
        return float("nan")
    return float(np.mean((values >= bounds[0]) & (values <= bounds[1])))


@dataclass(frozen=True)
class Summary:
    """Per-state RMSE and predicted sigma, and the NEES/NIS consistency of one run."""

    rmse: np.ndarray
    """(5,) RMSE per state."""
    sigma: np.ndarray
    """(5,) RMS of the predicted sigma per state, ``sqrt(mean(P_ii))``."""
    nees_inside: float
    """Fraction of samples with NEES inside its 95% chi-square(5) band."""
    nis_inside: float
    """Fraction of aiding epochs with NIS inside its 95% chi-square(2) band."""
    nees_mean: float
    """Time-average NEES (5 for a consistent filter)."""
    nis_mean: float
    """Time-average NIS (2 for a consistent filter)."""


def summarize(estimate, simulation, settle: float = 0.0) -> Summary:
    """:class:`Summary` of ``estimate`` against the truth of ``simulation``, skipping the
    first ``settle`` seconds."""
    keep = estimate.t >= settle
    x_true = simulation.x_true[keep]
    xh, P = estimate.x_hat[keep], estimate.P[keep]
    ne = nees(x_true, xh, P)
    ni = estimate.nis[estimate.t[estimate.aid_index] >= settle]
    return Summary(rmse=rmse(x_true, xh), sigma=np.sqrt(np.mean(np.einsum("kii->ki", P), axis=0)),
                   nees_inside=fraction_inside(ne, chi2_bounds(5)),
                   nis_inside=fraction_inside(ni, chi2_bounds(2)),
                   nees_mean=float(np.mean(ne)) if ne.size else float("nan"),
                   nis_mean=float(np.mean(ni)) if ni.size else float("nan"))
