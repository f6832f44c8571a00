r"""The lab's state-space model and its discretization (lab eq. 2-13).

Continuous model of the filter, state :math:`[x, v, b_1, \theta, b_2]`, input
:math:`u = [a_m, \omega_m]`, noise :math:`w = [w_1, w_2, w_3, w_4]`:

.. math::

    \dot{\mathbf x} = A \mathbf x + B u + E w, \qquad y = H \mathbf x + v

    A = \begin{bmatrix} 0&1&0&0&0\\ 0&0&-1&0&0\\ 0&0&-1/T_1&0&0\\
        0&0&0&0&-1\\ 0&0&0&0&-1/T_2 \end{bmatrix},\quad
    B = \begin{bmatrix}0&0\\1&0\\0&0\\0&1\\0&0\end{bmatrix},\quad
    H = \begin{bmatrix}1&0&0&0&0\\0&0&0&1&0\end{bmatrix}

(the ``-1`` entries come from ``a_m = a + b1 + w1``; see :mod:`inscore.model.scenario`).

Two discretizations, both giving ``x[k+1] = Phi x[k] + Delta u[k] + Gamma w[k]``
with ``cov(Gamma w) = Gamma Qd Gamma'``:

* ``euler`` (the lab's eq. 11 and 13): ``Phi = I + hA``, ``Delta = hB``,
  ``Gamma = E``, ``Qd = hQ``;
* ``exact``: the exact one-step solution of the world the simulation realises, an IMU
  that *samples*: the reading at ``t_k`` (true value + bias at ``t_k`` + a white sample of
  variance ``q/h``) is held over the step, the biases are continuous Gauss-Markov
  processes. For the lab's model ``Phi`` has the bias couplings ``-h^2/2`` and ``-h`` and
  the bias entries ``exp(-h/T)``, ``Delta = [[h^2/2, 0], [h, 0], [0, 0], [0, h], [0, 0]]``,
  ``Gamma = I`` and ``Qd`` (5, 5) holds the held sample's noise
  (``q1 [[h^3/4, h^2/2], [h^2/2, h]]`` on ``x, v``, ``q3 h`` on ``theta``) and the exact
  bias variances ``q T/2 (1 - exp(-2h/T))`` (:func:`exact` derives it;
  ``docs/model-discretization.md`` says why Van Loan's ``Qd`` of a continuous white noise
  is not this world's).

In both, ``Rd = R / aid_interval`` (the aiding noise densities averaged over one
aiding interval; the lab's eq. 13 with the aiding rate).

References
----------
C. F. Van Loan, "Computing integrals involving the matrix exponential",
IEEE Trans. Automatic Control 23(3), 1978.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import expm

from .arrays import readonly
from .caches import sized_lru_cache
from .model.errors import InscoreValueError
from .model.tuning import Tuning

__all__ = ["Model", "build_model", "continuous_model", "euler", "exact", "gauss_markov"]


def continuous_model(T1: float, T2: float) -> dict[str, np.ndarray]:
    """The continuous ``A (5,5)``, ``B (5,2)``, ``E (5,4)`` and ``H (2,5)`` of the filter."""
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 2] = -1.0
    A[2, 2] = -1.0 / T1
    A[3, 4] = -1.0
    A[4, 4] = -1.0 / T2
    B = np.zeros((5, 2))
    B[1, 0] = 1.0
    B[3, 1] = 1.0
    E = np.zeros((5, 4))
    E[1, 0] = -1.0  # v' = a_m - b1 - w1
    E[2, 1] = 1.0
    E[3, 2] = -1.0  # theta' = omega_m - b2 - w3
    E[4, 3] = 1.0
    H = np.zeros((2, 5))
    H[0, 0] = 1.0
    H[1, 3] = 1.0
    return {"A": A, "B": B, "E": E, "H": H}


def euler(A, B, E, Q, h):
    """Forward Euler (lab eq. 3, 11, 13): ``Phi = I + hA``, ``Delta = hB``, ``Gamma = E``, ``Qd = hQ``.

    Returns ``(Phi, Delta, Gamma, Qd)``.
    """
    n = A.shape[0]
    return np.eye(n) + h * A, h * B, np.array(E, dtype=float), h * np.asarray(Q, dtype=float)


def _sensor_states(A, B) -> np.ndarray:
    """The sensor states of ``x' = A x + B u + E w``: the largest set of states that neither
    an input nor a state outside the set drives (the lab's biases ``b1, b2``), as a mask."""
    sensor = np.asarray(~np.asarray(B, dtype=bool).any(axis=1))
    while True:
        driven = np.asarray((A[:, ~sensor] != 0).any(axis=1))
        if not (sensor & driven).any():
            return sensor
        sensor &= ~driven


def _van_loan(A, Qc, h):
    """``int_0^h expm(As) Qc expm(A's) ds`` by Van Loan's method (symmetrised)."""
    n = A.shape[0]
    # expm([[-A, Qc], [0, A']] h) = [[., Phi^-1 Qd], [0, Phi']]
    V = np.zeros((2 * n, 2 * n))
    V[:n, :n] = -A
    V[:n, n:] = Qc
    V[n:, n:] = A.T
    G = expm(V * h)
    Qd = G[n:, n:].T @ G[:n, n:]
    return 0.5 * (Qd + Qd.T)


def exact(A, B, E, Q, h):
    r"""The exact one-step model of an IMU that samples (the world :func:`inscore.simulate` realises).

    Returns ``(Phi, Delta, Gamma, Qd)`` of ``x[k+1] = Phi x[k] + Delta u[k] + Gamma w[k]``,
    ``cov w[k] = Qd``, with ``Gamma = I`` (so ``Gamma Qd Gamma' = Qd``, (n, n)).

    **The world.** The state splits into the *sensor states* ``s`` (the biases: the largest
    set of states that neither an input nor another state drives) and the *kinematics* ``z``
    (``x, v, theta``). The IMU reports one sample a step, ``a_m[k] = a(t_k) + b_1(t_k) +
    w_1[k]``, and the kinematics integrate it held over the step; the biases are continuous
    Gauss-Markov processes, seen only at the samples; a sensor noise column of ``E`` with
    density ``q`` is a white *sample* of variance ``q / h`` (a white noise of density ``q``
    averaged over one step: the same sensor at every ``h``). Write

    .. math::

        A = \begin{bmatrix} A_{zz} & A_{zs} \\ 0 & A_{ss} \end{bmatrix},\quad
        B = \begin{bmatrix} B_z \\ 0 \end{bmatrix},\quad
        E = \begin{bmatrix} E_z & 0 \\ 0 & E_s \end{bmatrix},\quad
        Q = \begin{bmatrix} Q_z & 0 \\ 0 & Q_s \end{bmatrix}

    (a noise column drives either the kinematics or a sensor state; anything else raises).

    **One step.** Over ``[t_k, t_k + h)`` the kinematics see a constant right-hand side
    ``c_k = A_{zs} s_k + B_z u_k + E_z w_k`` (``w_k`` the sample noise), so

    .. math::

        z_{k+1} &= e^{A_{zz} h} z_k + \Psi\, c_k, \qquad
            \Psi = \int_0^h e^{A_{zz} r}\, dr, \qquad \operatorname{cov} w_k = Q_z / h \\
        s_{k+1} &= e^{A_{ss} h} s_k + n_k, \qquad
            \operatorname{cov} n_k = \int_0^h e^{A_{ss} r} E_s Q_s E_s^T e^{A_{ss}^T r}\, dr

    with ``w_k`` and ``n_k`` independent of each other and of the state (the bias's own
    noise during the step reaches the kinematics only at the next sample). Hence

    .. math::

        \Phi = \begin{bmatrix} e^{A_{zz} h} & \Psi A_{zs} \\ 0 & e^{A_{ss} h} \end{bmatrix},\quad
        \Delta = \begin{bmatrix} \Psi B_z \\ 0 \end{bmatrix},\quad
        \Gamma = I,\quad
        Q_d = \begin{bmatrix} \Psi E_z Q_z E_z^T \Psi^T / h & 0 \\ 0 & \operatorname{cov} n
              \end{bmatrix}.

    **The lab's model** (:func:`continuous_model`, ``z = [x, v, theta]``, ``s = [b_1, b_2]``,
    ``Psi = [[h, h^2/2], [0, h]]`` on ``x, v`` and ``h`` on ``theta``):

    .. math::

        x_{k+1} &= x_k + h v_k + \tfrac{h^2}{2} (a_{m,k} - b_{1,k} - w_{1,k}) \\
        v_{k+1} &= v_k + h (a_{m,k} - b_{1,k} - w_{1,k}) \\
        b_{1,k+1} &= e^{-h/T_1} b_{1,k} + n_{2,k},
            \quad \operatorname{var} n_2 = \tfrac{q_2 T_1}{2} (1 - e^{-2h/T_1}) \\
        \theta_{k+1} &= \theta_k + h (\omega_{m,k} - b_{2,k} - w_{3,k}) \\
        b_{2,k+1} &= e^{-h/T_2} b_{2,k} + n_{4,k},
            \quad \operatorname{var} n_4 = \tfrac{q_4 T_2}{2} (1 - e^{-2h/T_2})

    with ``var w1 = q1/h``, ``var w3 = q3/h``, i.e. ``Phi[0, 2] = -h^2/2``,
    ``Phi[1, 2] = Phi[3, 4] = -h``, ``Delta = [[h^2/2, 0], [h, 0], [0, 0], [0, h], [0, 0]]``
    and ``Qd`` with ``q1 [[h^3/4, h^2/2], [h^2/2, h]]`` on ``x, v``, ``q3 h`` on ``theta``
    and the two bias variances on the diagonal (rank 4: the sample moves ``x`` and ``v``
    together). As ``h -> 0`` it is forward Euler's model plus ``O(h^2)``.

    This is not ``expm(Ah)`` with Van Loan's ``Qd`` of a continuous white ``w``: that
    model lets the bias and a white noise act on the true motion at every instant of
    the step (coupling ``-T (1 - e^{-h/T})``, ``x``-variance ``q1 h^3/3``, bias-velocity
    cross terms), which neither an IMU that samples nor :func:`inscore.simulate` does.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    E = np.asarray(E, dtype=float)
    Q = np.asarray(Q, dtype=float)
    n, m = A.shape[0], B.shape[1]
    s = _sensor_states(A, B)
    z = ~s
    noise_s = (E[s] != 0).any(axis=0)  # noise columns that drive a sensor state
    noise_z = (E[z] != 0).any(axis=0)
    if (noise_s & noise_z).any() or Q[np.ix_(noise_s, noise_z)].any():
        raise InscoreValueError(
            "exact: a noise that drives both a bias and the kinematics has no sampled-IMU "
            "model: each column of E (and its block of Q) must drive one or the other.",
            "discretization")
    zi, si = np.flatnonzero(z), np.flatnonzero(s)
    nz = zi.size
    # expm([[A_zz, I], [0, 0]] h) = [[expm(A_zz h), Psi], [0, I]]
    M = np.zeros((2 * nz, 2 * nz))
    M[:nz, :nz] = A[np.ix_(zi, zi)]
    M[:nz, nz:] = np.eye(nz)
    F = expm(M * h)
    Phi_zz, Psi = F[:nz, :nz], F[:nz, nz:]
    Phi = np.zeros((n, n))
    Phi[np.ix_(zi, zi)] = Phi_zz
    Phi[np.ix_(zi, si)] = Psi @ A[np.ix_(zi, si)]
    Phi[np.ix_(si, si)] = expm(A[np.ix_(si, si)] * h)
    Delta = np.zeros((n, m))
    Delta[zi] = Psi @ B[zi]
    G = Psi @ E[np.ix_(zi, noise_z)]  # the held sample's effect on the kinematics
    Qd = np.zeros((n, n))
    Qz = G @ (Q[np.ix_(noise_z, noise_z)] / h) @ G.T
    Qd[np.ix_(zi, zi)] = 0.5 * (Qz + Qz.T)
    Es = E[np.ix_(si, noise_s)]
    Qd[np.ix_(si, si)] = _van_loan(A[np.ix_(si, si)], Es @ Q[np.ix_(noise_s, noise_s)] @ Es.T, h)
    return Phi, Delta, np.eye(n), Qd


def gauss_markov(T: float, q: float, h: float, method: str = "euler") -> tuple[float, float]:
    r"""One step of a first-order Gauss-Markov process ``b' = -b/T + w``, PSD ``q``.

    Returns ``(phi, var)`` of ``b[k+1] = phi b[k] + n[k]``, ``var n = var``:
    ``euler``: ``(1 - h/T, q h)`` (lab eq. 7); ``exact``:
    ``(exp(-h/T), q T/2 (1 - exp(-2h/T)))``.
    """
    if method == "euler":
        return 1.0 - h / T, q * h
    if method == "exact":
        return float(np.exp(-h / T)), 0.5 * q * T * float(-np.expm1(-2.0 * h / T))
    raise InscoreValueError(f'method = {method!r} is not allowed: choose "euler" or "exact".',
                            "discretization")


@dataclass(frozen=True, eq=False)
class Model:
    """The discrete model a filter runs on (everything needed to re-run it elsewhere).

    ``x[k+1] = Phi x[k] + Delta u[k] + Gamma w[k]``, ``cov w = Qd``;
    ``y[k] = H x[k] + v[k]``, ``cov v = Rd``; prior ``N(x0, P0)``.

    The arrays are stored C-contiguous, float and read-only (:func:`inscore.arrays.readonly`:
    a view of an array passed in, so no copy is made of one that already is).
    """

    Phi: np.ndarray
    """(5, 5) state transition."""
    Delta: np.ndarray
    """(5, 2) input matrix (input: IMU readings ``[a_m, omega_m]``)."""
    Gamma: np.ndarray
    """(5, 4) for Euler, (5, 5) identity for exact."""
    H: np.ndarray
    """(2, 5) measurement matrix (position, angle)."""
    Qd: np.ndarray
    """Discrete process noise covariance, (4, 4) Euler / (5, 5) exact."""
    Rd: np.ndarray
    """(2, 2) discrete measurement noise covariance ``R / aid_interval``."""
    x0: np.ndarray
    """(5,) prior mean."""
    P0: np.ndarray
    """(5, 5) prior covariance."""
    h: float
    """Step (s)."""

    def __post_init__(self):
        # one array type for the compiled kernels (inscore.arrays): C-contiguous, read-only
        for name in _MODEL_ARRAYS:
            object.__setattr__(self, name, readonly(getattr(self, name)))

    @cached_property
    def process_cov(self) -> np.ndarray:
        """``Gamma Qd Gamma'`` (5, 5), computed once (read-only)."""
        out = self.Gamma @ self.Qd @ self.Gamma.T
        out.flags.writeable = False
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        """The matrices by name (the NPZ export's model keys)."""
        return {k: getattr(self, k) for k in _MODEL_ARRAYS}


_MODEL_ARRAYS = ("Phi", "Delta", "Gamma", "H", "Qd", "Rd", "x0", "P0")


def build_model(scenario, tuning=None) -> Model:
    """The discrete model of ``scenario`` as the filter with ``tuning`` sees it.

    ``tuning=None`` is the matched filter (:meth:`Tuning.matched`). Equal scenarios and
    tunings give the same :class:`Model` object (the last 64 are kept): every filter mode,
    seed and run of a view reuses one, and its arrays are read-only.
    """
    return _build_model(scenario, Tuning() if tuning is None else tuning)


@sized_lru_cache("models", maxsize=64, entry_bytes=16384)  # a few 5x5 arrays, their views, the keys
def _build_model(scenario, tuning) -> Model:
    par = tuning.resolve(scenario)
    cm = continuous_model(scenario.T1, scenario.T2)
    disc = euler if scenario.discretization == "euler" else exact
    Phi, Delta, Gamma, Qd = disc(cm["A"], cm["B"], cm["E"], np.diag(par["q"]), scenario.h)
    Rd = np.diag(par["r"] / scenario.aid_interval)
    # (the model's arrays are read-only: shared between callers)
    return Model(Phi=Phi, Delta=Delta, Gamma=Gamma, H=cm["H"], Qd=Qd, Rd=Rd,
                 x0=par["x0"], P0=np.diag(par["P0"]), h=scenario.h)
