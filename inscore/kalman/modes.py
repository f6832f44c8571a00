r"""The direct and the two indirect Kalman filters (lab Tasks 4 and 5).

``mode``:

* ``"direct"`` -- total state ``[x, v, b1, theta, b2]``, input the IMU readings.
* ``"indirect-feedforward"`` -- a free-running INS integrates the raw IMU
  (``z[k+1] = Phi z[k] + Delta u[k]`` with zero biases); the filter estimates
  the error ``[dx, dv, b1, dtheta, b2] = x - z`` from ``y - H z`` (lab eq. 19-21);
  estimate = INS + error estimate.
* ``"indirect-feedback"`` -- closed loop: after each update the error estimate
  is injected into the INS and reset to zero; the INS's bias estimates
  compensate the IMU.

All three are built from the same model, tuning and prior, and for this linear
model they give the same estimates and covariances (to rounding: about 1e-12).
That is a theorem, tested in ``tests/test_filters.py``; a difference between
them, like the lab report's "the indirect filter was worse", comes from
differing implementations or tuning, not from the method.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..arrays import readonly
from ..discretize import Model, build_model
from ..model.errors import InscoreValueError
from ..model.scenario import Scenario
from ..model.tuning import Tuning
from ..simulate import Simulation
from .generic import feedback_loop, state_loop
from .kernels import direct_block, feedback_block, feedforward_block
from .quadratic import nis
from .sequence import CovarianceSequence, covariance_sequence, is_block_model

__all__ = ["MODES", "Estimate", "free_ins", "run_filter"]

#: The filter modes :func:`run_filter` accepts.
MODES = ("direct", "indirect-feedforward", "indirect-feedback")


@dataclass(frozen=True, eq=False)
class Estimate:
    """A filter run: named, time-first arrays (``N`` samples, ``M`` aiding epochs).

    ``x_hat`` always holds total states ``[x, v, b1, theta, b2]``, whatever the mode.
    """

    mode: str
    scenario: Scenario
    tuning: Tuning
    model: Model
    t: np.ndarray
    """(N,) times (s)."""
    x_hat: np.ndarray
    """(N, 5) estimates: posterior at aiding epochs, prior elsewhere."""
    covariance: CovarianceSequence
    """The covariance/gain sequence the run used (shared between modes and seeds):
    :attr:`P` is its ``P``."""
    aid_index: np.ndarray
    """(M,) aiding epochs (indices into ``t``)."""
    innovation: np.ndarray
    """(M, 2) innovations ``y - H x_bar`` at the aiding epochs."""
    S: np.ndarray
    """(M, 2, 2) their covariances ``H P_bar H' + Rd``."""
    nis: np.ndarray
    """(M,) normalised innovation squared ``nu' S^-1 nu``."""
    u: np.ndarray | None = field(default=None, repr=False)
    """(N, 2) the IMU readings the filter ran on (the free INS integrates them)."""

    @cached_property
    def x_ins(self) -> np.ndarray:
        """(N, 5) the free INS: raw IMU integrated from the prior mean, biases 0 (drifts).

        Made when first read (:func:`free_ins` of :attr:`model` and :attr:`u`), not by
        every :func:`run_filter`: most runs never look at it. The feedforward filter needs it
        anyway, so its estimates come with it.
        """
        if self.u is None:
            raise AttributeError("x_ins: this Estimate was made without its IMU readings (u)")
        return free_ins(self.model, self.u)

    @property
    def P(self) -> np.ndarray:
        """(N, 5, 5) the covariances of :attr:`x_hat` (read-only, shared between modes).

        The shared :attr:`CovarianceSequence.P <inscore.CovarianceSequence.P>`: its periodic
        part is copied out when first read, not by every :func:`run_filter`.
        """
        return self.covariance.P

    @property
    def variance(self) -> np.ndarray:
        """(N, 5) the variance of each state, ``diag P`` (read-only, shared between modes; it
        does not complete :attr:`P`: :meth:`CovarianceSequence.diagonal
        <inscore.CovarianceSequence.diagonal>`)."""
        return self.covariance.diagonal()

    @cached_property
    def sigma(self) -> np.ndarray:
        """(N, 5) one-sigma of each state, ``sqrt(diag P)`` (computed once)."""
        return np.sqrt(self.variance)


_NO_EPOCHS = readonly(np.zeros(0, dtype=np.int64), np.int64)
_NO_GAINS = readonly(np.zeros((0, 5, 2)))  # (the kernels' inputs are read-only: inscore.arrays)
_NO_Y = readonly(np.zeros((0, 2)))


def _ins_start(model: Model) -> np.ndarray:
    """The free INS's start: the prior mean with the bias states 0."""
    z0 = np.array(model.x0, dtype=float)
    z0[[2, 4]] = 0.0
    return readonly(z0)


def free_ins(model: Model, u: np.ndarray) -> np.ndarray:
    """The free-running INS: ``z[k+1] = Phi z[k] + Delta u[k]`` from the prior mean with
    the bias states zero (raw IMU integrated, no aiding). Returns ``(N, 5)``."""
    u = readonly(u)
    N = u.shape[0]
    z0 = _ins_start(model)
    out = np.empty((N, 5))
    if is_block_model(model):  # the direct loop with no aiding epoch is the free INS
        direct_block(model.Phi, model.Delta, _NO_GAINS, z0, z0, u, _NO_Y,
                     _NO_EPOCHS, out, out[:0], np.zeros((0, 2)), False)
    else:
        state_loop(model.Phi, model.Delta, model.H, _NO_GAINS, z0, u,
                   _NO_Y, readonly(np.zeros(N, dtype=np.bool_), np.bool_), out, np.zeros((0, 2)))
    return out


def _buffer(out, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``out.<name>`` when it is a writable float array of ``shape``, else a new array."""
    arr = getattr(out, name, None) if out is not None else None
    if (isinstance(arr, np.ndarray) and arr.shape == shape and arr.dtype == np.float64
            and arr.flags.writeable and arr.flags.c_contiguous):
        return arr
    return np.empty(shape)


def run_filter(simulation: Simulation, mode: str = "direct", tuning: Tuning | None = None,
               model: Model | None = None, out: Estimate | None = None) -> Estimate:
    """Run one of the lab's filters on a simulation.

    Parameters
    ----------
    simulation : Simulation
        From :func:`inscore.simulate`.
    mode : {"direct", "indirect-feedforward", "indirect-feedback"}
    tuning : Tuning, optional
        The filter's beliefs; default matched (:meth:`Tuning.matched`).
    model : Model, optional
        A prebuilt :func:`inscore.build_model` of the same scenario and tuning.
    out : Estimate, optional
        An earlier estimate the caller no longer needs: its ``x_hat`` and ``innovation``
        arrays are overwritten and returned in the new estimate when their shapes match
        (a repeat run then touches memory that is already mapped instead of fresh pages;
        ``benchmarks/engine.py`` measures it). Do not read ``out`` afterwards.

    Returns
    -------
    Estimate
        The free INS :attr:`Estimate.x_ins` is made when first read.
    """
    if mode not in MODES:
        raise InscoreValueError(
            f"mode = {mode!r} is not allowed: choose one of {', '.join(map(repr, MODES))}.", "mode")
    tuning = Tuning() if tuning is None else tuning
    sc = simulation.scenario
    model = build_model(sc, tuning) if model is None else model
    N = simulation.t.shape[0]
    aid = readonly(simulation.aid_index, np.int64)
    seq = covariance_sequence(model, N, aid)
    u = readonly(simulation.u)
    y = readonly(simulation.y)
    M = aid.shape[0]
    innov = _buffer(out, "innovation", (M, 2))
    x_hat = _buffer(out, "x_hat", (N, 5))
    x0 = model.x0
    block = is_block_model(model)
    ins = None
    if mode == "direct" and block:
        direct_block(model.Phi, model.Delta, seq.K, x0, x0, u, y, aid, x_hat, x_hat[:0], innov, False)
    elif mode == "indirect-feedback" and block:
        feedback_block(model.Phi, model.Delta, seq.K, x0, u, y, aid, x_hat, innov)
    elif mode == "indirect-feedforward" and block:  # INS, error-state filter, sum: one pass
        ins = np.empty((N, 5))
        feedforward_block(model.Phi, model.Delta, seq.K, x0, _ins_start(model), u, y, aid, x_hat, ins,
                          innov)
    elif mode == "indirect-feedforward":  # error-state filter on y - H z, no input
        ins = free_ins(model, u)
        e0 = x0 - ins[0]
        dy = readonly(y - ins[aid] @ model.H.T)
        mask = np.zeros(N, dtype=np.bool_)
        mask[aid] = True
        state_loop(model.Phi, readonly(np.zeros_like(model.Delta)), model.H, seq.K, readonly(e0), u, dy,
                   readonly(mask, np.bool_), x_hat, innov)
        x_hat += ins
    else:  # any other model: the generic loops
        mask = np.zeros(N, dtype=np.bool_)
        mask[aid] = True
        loop = state_loop if mode == "direct" else feedback_loop
        loop(model.Phi, model.Delta, model.H, seq.K, x0, u, y, readonly(mask, np.bool_), x_hat, innov)
    est = Estimate(mode=mode, scenario=sc, tuning=tuning, model=model, t=simulation.t,
                   x_hat=x_hat, covariance=seq, aid_index=aid, innovation=innov, S=seq.S,
                   nis=nis(innov, seq.S), u=u)
    if ins is not None:
        est.__dict__["x_ins"] = ins  # already made: the cached property's value
    return est
