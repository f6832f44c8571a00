r"""Is the filter right? Innovation whiteness of one run, and the Monte Carlo series.

Whiteness (Mehra 1970; Bar-Shalom et al. 2001, sec. 5.4.2): the innovations of the
optimal filter are white, with covariance ``S``. Each innovation is normalised,
``e_j = nu_j / sqrt(S_j)``, and its sample autocorrelation

.. math::

    \rho(l) = \frac{\sum_{j=0}^{M-1-l} e_j e_{j+l}}{\sum_{j=0}^{M-1} e_j^2}, \qquad l = 0 \dots L,

is, for a white sequence, about normal with standard deviation ``1/sqrt(M)``: 95 % of the lags
fall inside ``+-1.96 / sqrt(M)``. The verdict uses the Ljung-Box statistic
``Q = M (M + 2) sum_l rho(l)^2 / (M - l)``, chi-square(``L``) when white: a mistuned ``Q``
or ``R`` makes the innovations coloured (too small a gain: positive correlation; too
large: negative at lag 1).

Monte Carlo (:func:`monte_carlo_series`): the time series of
:func:`inscore.run_monte_carlo`, with the ``N``-run bands ``chi2(N n) / N``, as named columns
(for the dashboard and for a CSV).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.errors import InscoreValueError
from ..model.values import STATE_NAMES

__all__ = ["Whiteness", "monte_carlo_series", "whiteness"]

MEASUREMENTS = ("position", "angle")


@dataclass(frozen=True, eq=False)
class Whiteness:
    """Autocorrelation of the normalised innovations and the verdict."""

    lags: np.ndarray
    """(L+1,) lags 0..L (in aiding epochs)."""
    acf: np.ndarray
    """(L+1, m) normalised autocorrelation per measurement (``acf[0] = 1``)."""
    bound: float
    """95 % whiteness bound ``1.96 / sqrt(M)``."""
    outside: np.ndarray
    """(m,) number of lags 1..L outside the bound."""
    q_stat: np.ndarray
    """(m,) Ljung-Box statistic."""
    p_value: np.ndarray
    """(m,) its p-value (chi-square with L degrees of freedom)."""
    alpha: float
    """Significance level of the verdict."""

    @property
    def white(self) -> bool:
        """True when no measurement's innovations are coloured at level :attr:`alpha`."""
        return bool(np.all(self.p_value >= self.alpha))

    @property
    def verdict(self) -> str:
        """One line: white or coloured, with the numbers."""
        L = self.lags.shape[0] - 1
        parts = [f"{name} {int(o)}/{L} lags outside, p = {p:.2g}"
                 for name, o, p in zip(MEASUREMENTS, self.outside, self.p_value, strict=False)]
        if self.white:
            return "White: " + "; ".join(parts) + " (a matched filter's innovations are white)."
        return "Coloured: " + "; ".join(parts) + " -- Q or R does not match the data."


def whiteness(innovation: np.ndarray, S: np.ndarray, max_lag: int = 50,
              alpha: float = 0.01) -> Whiteness:
    """Normalised autocorrelation of the innovations up to ``max_lag`` with the ``+-1.96/sqrt(M)``
    bounds and a Ljung-Box verdict at level ``alpha``.

    Parameters
    ----------
    innovation : (M, m) array
        ``Estimate.innovation``.
    S : (M, m, m) array
        ``Estimate.S``.
    max_lag : int
        Largest lag ``L``, ``1 <= L < M``; larger values are cut to ``M - 1``.
    alpha : float
        Significance level, ``0 < alpha < 1``.

    Returns
    -------
    Whiteness
    """
    nu = np.asarray(innovation, dtype=float)
    M = nu.shape[0]
    if M < 3:
        raise InscoreValueError(f"the run has {M} aiding epochs: whiteness needs at least 3.",
                                "innovation")
    if not 0.0 < alpha < 1.0:
        raise InscoreValueError(f"alpha = {alpha!r} is not allowed: it must be between 0 and 1.",
                                "alpha")
    L = int(max_lag)
    if L < 1:
        raise InscoreValueError(f"max_lag = {max_lag!r} is not allowed: it must be >= 1.", "max_lag")
    L = min(L, M - 1)
    e = nu / np.sqrt(np.einsum("jii->ji", np.asarray(S, dtype=float)))
    n_fft = 1 << int(np.ceil(np.log2(2 * M)))
    F = np.fft.rfft(e, n=n_fft, axis=0)
    r = np.fft.irfft(F * np.conj(F), n=n_fft, axis=0)[:L + 1]
    acf = r / r[0]
    lags = np.arange(L + 1)
    bound = 1.96 / np.sqrt(M)
    outside = np.sum(np.abs(acf[1:]) > bound, axis=0)
    q = M * (M + 2) * np.sum(acf[1:] ** 2 / (M - lags[1:, None]), axis=0)
    from scipy.special import chdtrc  # chi2.sf(q, L), as scipy.stats computes it (chi2_gen._sf)

    return Whiteness(lags=lags, acf=acf, bound=float(bound), outside=outside, q_stat=q,
                     p_value=chdtrc(L, q), alpha=alpha)


def monte_carlo_series(mc) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The time series of a :class:`inscore.MonteCarloResult` as named columns.

    Returns ``(per_sample, per_epoch)``: ``per_sample`` has ``t``, ``nees``, ``nees_lo``,
    ``nees_hi`` (the ``runs``-run band ``chi2(5 runs) / runs``) and ``rmse_<state>``,
    ``sigma_<state>`` for each state; ``per_epoch`` has ``t``, ``nis``, ``nis_lo``, ``nis_hi``
    (``chi2(2 runs) / runs``). Each dict's columns have one length (a CSV each).
    """
    N, M = mc.t.shape[0], mc.t_aid.shape[0]
    per_sample = {"t": mc.t, "nees": mc.nees, "nees_lo": np.full(N, mc.nees_bounds[0]),
                  "nees_hi": np.full(N, mc.nees_bounds[1])}
    for i, s in enumerate(STATE_NAMES):
        per_sample[f"rmse_{s}"] = mc.rmse_t[:, i]
        per_sample[f"sigma_{s}"] = mc.sigma_t[:, i]
    per_epoch = {"t": mc.t_aid, "nis": mc.nis, "nis_lo": np.full(M, mc.nis_bounds[0]),
                 "nis_hi": np.full(M, mc.nis_bounds[1])}
    return per_sample, per_epoch
