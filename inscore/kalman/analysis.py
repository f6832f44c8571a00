r"""The filter's mathematics with numbers: one step (eq. 15-18), the gain and covariance
history, and the steady state from the discrete algebraic Riccati equation.

* :func:`filter_step` re-evaluates the lab's reference equations at one aiding epoch
  from the stored estimate: the prior, ``S``, ``K``, the innovation, the posterior and
  the propagated prior, as plain arrays to show as matrices.
* :func:`gain_history` is ``K(t)`` at the aiding epochs, ``sqrt(diag P)`` before and after
  each update, the steady state and the epoch after which the gain has settled.
* :func:`steady_state` solves the Riccati equation of the aiding period: from one epoch's
  prior to the next, ``m = aid_interval / h`` steps,

  .. math::

      \Phi_m = \Phi^m, \qquad Q_m = \sum_{i=0}^{m-1} \Phi^i \Gamma Q_d \Gamma^T \Phi^{iT},
      \qquad \bar P = \Phi_m (\bar P - \bar P H^T (H \bar P H^T + R_d)^{-1} H \bar P)
      \Phi_m^T + Q_m,

  which is :func:`scipy.linalg.solve_discrete_are` with ``a = Phi_m'``, ``b = H'``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from ..model.errors import InscoreValueError
from .reference import predict, update
from .sequence import covariance_sequence

__all__ = ["FilterStep", "GainHistory", "SteadyState", "filter_step", "gain_history", "steady_state"]


@dataclass(frozen=True, eq=False)
class FilterStep:
    """One step of the filter at aiding epoch ``j`` (sample ``k``), lab eq. 15-18."""

    j: int
    """Aiding epoch number (index into ``Estimate.aid_index``)."""
    k: int
    """Sample index of the epoch."""
    t: float
    """Its time (s)."""
    x_prior: np.ndarray
    """(5,) prior ``x_bar(k)`` (eq. 14 at k = 0, eq. 18a from ``k - 1`` otherwise)."""
    P_prior: np.ndarray
    """(5, 5) its covariance ``P_bar(k)`` (eq. 14b / 18b)."""
    y: np.ndarray
    """(2,) the aiding measurement ``y(k)``."""
    S: np.ndarray
    """(2, 2) innovation covariance ``H P_bar H' + Rd``."""
    K: np.ndarray
    """(5, 2) the gain, eq. 15."""
    innovation: np.ndarray
    """(2,) ``y - H x_bar``."""
    x_post: np.ndarray
    """(5,) posterior ``x_hat(k)``, eq. 16."""
    P_post: np.ndarray
    """(5, 5) posterior covariance ``P_hat(k)``, eq. 17 (Joseph form)."""
    u: np.ndarray
    """(2,) the input ``u(k)`` used to propagate (zeros at the last sample)."""
    x_next: np.ndarray
    """(5,) the propagated prior ``x_bar(k+1)``, eq. 18a."""
    P_next: np.ndarray
    """(5, 5) its covariance ``P_bar(k+1)``, eq. 18b."""


def filter_step(estimate, simulation, j: int) -> FilterStep:
    """Evaluate eq. 15-18 at aiding epoch ``j`` with :func:`inscore.predict` and
    :func:`inscore.update` (the lab's reference filter), starting from the estimate at
    the sample before.

    Parameters
    ----------
    estimate : Estimate
        The run (any mode: ``x_hat`` and ``P`` are the same).
    simulation : Simulation
        The run's data (``u`` and ``y``).
    j : int
        Aiding epoch, ``0 <= j < M``.

    Returns
    -------
    FilterStep
    """
    M = estimate.aid_index.shape[0]
    if not (isinstance(j, int | np.integer) and 0 <= j < M):
        raise InscoreValueError(f"epoch = {j!r} is not allowed: it must be a whole number from 0 to "
                                f"{M - 1} (the run has {M} aiding epochs).", "epoch")
    j = int(j)
    m = estimate.model
    GQG = m.process_cov
    k = int(estimate.aid_index[j])
    u = np.asarray(simulation.u, dtype=float)
    if k == 0:
        x_prior, P_prior = np.asarray(m.x0, dtype=float), np.asarray(m.P0, dtype=float)  # (14)
    else:
        x_prior, P_prior = predict(estimate.x_hat[k - 1], estimate.P[k - 1], m.Phi, m.Delta,
                                   u[k - 1], GQG)  # (18)
    y = np.asarray(simulation.y[j], dtype=float)
    x_post, P_post, nu, S = update(x_prior, P_prior, y, m.H, m.Rd)  # (15)-(17)
    K = P_prior @ m.H.T @ np.linalg.inv(S)  # (15) K = P H' (H P H' + R)^-1
    u_k = u[k] if k + 1 < u.shape[0] else np.zeros(u.shape[1])
    x_next, P_next = predict(x_post, P_post, m.Phi, m.Delta, u_k, GQG)  # (18)
    return FilterStep(j=j, k=k, t=float(estimate.t[k]), x_prior=x_prior, P_prior=P_prior, y=y, S=S,
                      K=K, innovation=nu, x_post=x_post, P_post=P_post, u=u_k, x_next=x_next,
                      P_next=P_next)


@dataclass(frozen=True, eq=False)
class SteadyState:
    """The filter's steady state at the aiding epochs (from the DARE)."""

    P_prior: np.ndarray
    """(5, 5) prior covariance at an epoch, the DARE's solution."""
    P_post: np.ndarray
    """(5, 5) posterior covariance ``(I - K H) P_prior``."""
    K: np.ndarray
    """(5, 2) steady-state gain ``P_prior H' (H P_prior H' + Rd)^-1``."""

    @property
    def sigma_prior(self) -> np.ndarray:
        """(5,) ``sqrt(diag P_prior)``."""
        return np.sqrt(np.diag(self.P_prior))

    @property
    def sigma_post(self) -> np.ndarray:
        """(5,) ``sqrt(diag P_post)``."""
        return np.sqrt(np.diag(self.P_post))


def steady_state(model, aid_every: int) -> SteadyState | None:
    """Steady state of ``model`` aided every ``aid_every`` samples (see the module docstring);
    ``None`` when the Riccati equation has no stabilising solution (e.g. a zero density)."""
    Phi, GQG, H, Rd = model.Phi, model.process_cov, model.H, model.Rd
    Phi_m, Q_m, F = np.eye(Phi.shape[0]), np.zeros_like(GQG), np.eye(Phi.shape[0])
    for _ in range(int(aid_every)):
        Q_m = Q_m + F @ GQG @ F.T
        F = Phi @ F
    Phi_m = F
    try:
        P = solve_discrete_are(Phi_m.T, H.T, 0.5 * (Q_m + Q_m.T), Rd)
    except (np.linalg.LinAlgError, ValueError):
        return None
    P = 0.5 * (P + P.T)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + Rd)
    IKH = np.eye(P.shape[0]) - K @ H
    P_post = IKH @ P @ IKH.T + K @ Rd @ K.T
    return SteadyState(P_prior=P, P_post=P_post, K=K)


@dataclass(frozen=True, eq=False)
class GainHistory:
    """Gains and standard deviations at the aiding epochs, and the steady state."""

    t_aid: np.ndarray
    """(M,) aiding times (s)."""
    K: np.ndarray
    """(M, 5, 2) gain per state and measurement (read-only, the filter's)."""
    sigma_prior: np.ndarray
    """(M, 5) ``sqrt(diag P_bar)`` just before each update."""
    sigma_post: np.ndarray
    """(M, 5) ``sqrt(diag P_hat)`` just after."""
    steady: SteadyState | None
    """The DARE's steady state (``None`` when it has none)."""
    settle_epochs: int | None
    """Epochs until every gain stays within ``tol`` of the steady state (``None``: never)."""
    settle_time: float | None
    """Time of that epoch (s)."""
    tol: float
    """Relative tolerance of "settled"."""


def gain_history(estimate, tol: float = 0.01) -> GainHistory:
    """``K(t)``, prior and posterior ``sqrt(diag P)`` at each aiding epoch, the steady state
    (:func:`steady_state`) and after how many epochs the gains settle: the first epoch from
    which every non-zero gain stays within ``tol`` (relative) of its steady value up to the
    end of the first stretch of regular aiding (an outage makes the gains grow again)."""
    if not 0.0 < tol < 1.0:
        raise InscoreValueError(f"tol = {tol!r} is not allowed: it must be between 0 and 1.", "tol")
    m = estimate.model
    aid = np.asarray(estimate.aid_index, dtype=np.int64)
    N, M = estimate.P.shape[0], aid.shape[0]
    K = covariance_sequence(m, N, aid).K
    P_post = np.asarray(estimate.P)[aid]
    P_prior = np.empty_like(P_post)
    if M:
        before = np.maximum(aid - 1, 0)
        P_prior[:] = m.Phi @ np.asarray(estimate.P)[before] @ m.Phi.T + m.process_cov  # (18b)
        if aid[0] == 0:
            P_prior[0] = m.P0  # (14b)
    gaps = np.diff(aid)
    period = int(np.argmax(np.bincount(gaps))) if gaps.size else 1
    ss = steady_state(m, period)
    settle = None
    if ss is not None and M:
        big = np.abs(ss.K) > 1e-9 * np.max(np.abs(ss.K))
        rel = np.max(np.abs(K[:, big] - ss.K[big]) / np.abs(ss.K[big]), axis=1)
        irregular = np.flatnonzero(gaps != period)
        end = int(irregular[0]) + 1 if irregular.size else M  # up to the first outage
        bad = np.flatnonzero(rel[:end] > tol)
        first = int(bad[-1]) + 1 if bad.size else 0
        settle = first if first < end else None
    diag = lambda P: np.sqrt(np.einsum("kii->ki", P))  # noqa: E731
    return GainHistory(t_aid=np.asarray(estimate.t)[aid], K=K, sigma_prior=diag(P_prior),
                       sigma_post=diag(P_post), steady=ss, settle_epochs=settle,
                       settle_time=None if settle is None else float(estimate.t[aid[settle]]), tol=tol)
