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
* ``exact``: ``Phi = expm(Ah)``, ``Delta = int_0^h expm(As) ds B`` (zero-order hold),
  ``Gamma = I`` and ``Qd = int_0^h expm(As) E Q E' expm(A's) ds`` by Van Loan's method.

In both, ``Rd = R / aid_interval`` (the aiding noise densities averaged over one
aiding interval; the lab's eq. 13 with the aiding rate).

References
----------
C. F. Van Loan, "Computing integrals involving the matrix exponential",
IEEE Trans. Automatic Control 23(3), 1978.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from scipy.linalg import expm

from .arrays import readonly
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


def exact(A, B, E, Q, h):
    """Exact zero-order-hold discretization with Van Loan's process noise.

    Returns ``(Phi, Delta, Gamma, Qd)`` with ``Phi = expm(Ah)``, ``Gamma = I`` and
    ``Qd = int_0^h expm(As) E Q E' expm(A's) ds`` (so ``Gamma Qd Gamma' = Qd``).
    """
    A = np.asarray(A, dtype=float)
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    F = expm(M * h)
    Phi, Delta = F[:n, :n], F[:n, n:]
    # Van Loan: expm([[-A, EQE'], [0, A']] h) = [[., Phi^-1 Qd], [0, Phi']]
    V = np.zeros((2 * n, 2 * n))
    V[:n, :n] = -A
    V[:n, n:] = E @ np.asarray(Q, dtype=float) @ E.T
    V[n:, n:] = A.T
    G = expm(V * h)
    Qd = G[n:, n:].T @ G[:n, n:]
    Qd = 0.5 * (Qd + Qd.T)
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


@lru_cache(maxsize=64)
def _build_model(scenario, tuning) -> Model:
    par = tuning.resolve(scenario)
    cm = continuous_model(scenario.T1, scenario.T2)
    disc = euler if scenario.discretization == "euler" else exact
    Phi, Delta, Gamma, Qd = disc(cm["A"], cm["B"], cm["E"], np.diag(par["q"]), scenario.h)
    Rd = np.diag(par["r"] / scenario.aid_interval)
    # (the model's arrays are read-only: shared between callers)
    return Model(Phi=Phi, Delta=Delta, Gamma=Gamma, H=cm["H"], Qd=Qd, Rd=Rd,
                 x0=par["x0"], P0=np.diag(par["P0"]), h=scenario.h)
