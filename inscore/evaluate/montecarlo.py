"""Monte Carlo runs: averaged NEES/NIS over time and RMSE against the predicted sigma.

The covariance and gain sequence depends on the model only, not on the data,
so it is computed once (:func:`inscore.kalman.covariance_sequence`) and every
run only runs the state recursion, all runs in one compiled call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..discretize import build_model
from ..kalman.kernels import mc_direct_block
from ..kalman.modes import MODES, run_filter
from ..kalman.sequence import covariance_sequence, is_block_model
from ..model.errors import InscoreValueError
from ..model.scenario import Scenario
from ..model.tuning import Tuning
from ..simulate import aiding_epochs, simulate
from .metrics import chi2_bounds, fraction_inside

__all__ = ["MonteCarloResult", "run_monte_carlo"]

#: Memory a chunk of runs may take: the runs are simulated and filtered this many at a time.
_CHUNK_BYTES = 256 * 2**20
#: float64 values per step and run that a chunk holds: the stacked ``x_true`` (5 states) and
#: ``u`` (2 readings), filled straight from each Simulation's one-column arrays, and those ten
#: arrays (t, x, v, theta, a, omega, b1, b2, a_m, omega_m), kept until the chunk is done:
#: 5 + 2 + 10 = 17. (The indirect modes' path also makes each Simulation's ``x_true`` and ``u``
#: and the estimates: about 7 + 7 more per step and run.)
_FLOATS_PER_RUN_STEP = 17


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """Averages over ``runs`` independent runs of one scenario and filter."""

    scenario: Scenario
    tuning: Tuning
    mode: str
    runs: int
    seed: object
    t: np.ndarray
    """(N,) times (s)."""
    t_aid: np.ndarray
    """(M,) aiding times (s)."""
    nees: np.ndarray
    """(N,) NEES averaged over the runs."""
    nis: np.ndarray
    """(M,) NIS averaged over the runs."""
    nees_bounds: tuple[float, float]
    """95% band of the ``runs``-average NEES (chi-square(5 runs) / runs)."""
    nis_bounds: tuple[float, float]
    """95% band of the ``runs``-average NIS (chi-square(2 runs) / runs)."""
    rmse_t: np.ndarray
    """(N, 5) RMSE over the runs at each time."""
    sigma_t: np.ndarray
    """(N, 5) predicted sigma at each time (the same for every run)."""

    @property
    def rmse(self) -> np.ndarray:
        """(5,) RMSE over runs and time."""
        return np.sqrt(np.mean(self.rmse_t**2, axis=0))

    @property
    def sigma(self) -> np.ndarray:
        """(5,) RMS predicted sigma over time (compare with :attr:`rmse`)."""
        return np.sqrt(np.mean(self.sigma_t**2, axis=0))

    def nees_inside(self, settle: float = 1.0) -> float:
        """Fraction of times ``t >= settle`` with the averaged NEES inside its band."""
        return fraction_inside(self.nees[self.t >= settle], self.nees_bounds)

    def nis_inside(self, settle: float = 1.0) -> float:
        """Fraction of aiding epochs ``t >= settle`` with the averaged NIS inside its band."""
        return fraction_inside(self.nis[self.t_aid >= settle], self.nis_bounds)


def _inv_stack(C: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.inv(C)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(C)


def run_monte_carlo(scenario: Scenario | None = None, runs: int = 50, seed=0,
                    mode: str = "direct", tuning: Tuning | None = None,
                    progress=None) -> MonteCarloResult:
    """Run ``runs`` independent simulations and filters and average their statistics.

    Run ``i`` uses ``numpy.random.SeedSequence(seed).spawn(runs)[i]``: same seed,
    same numbers. ``progress``, if given, is called as ``progress(done, runs)``.
    """
    sc = Scenario() if scenario is None else scenario
    try:
        runs = int(runs)
    except (TypeError, ValueError):
        runs = -1
    if runs < 1:
        raise InscoreValueError(f"runs = {runs!r} is not allowed: it must be a whole number >= 1.",
                                "runs")
    if mode not in MODES:
        raise InscoreValueError(
            f"mode = {mode!r} is not allowed: choose one of {', '.join(map(repr, MODES))}.", "mode")
    tuning = Tuning() if tuning is None else tuning
    model = build_model(sc, tuning)
    N = sc.n_steps
    idx, keep = aiding_epochs(sc)
    aid = idx[keep]
    M = aid.shape[0]
    seq = covariance_sequence(model, N, aid)
    # P^-1 of the rows the Riccati recursion wrote, spread to every step by the row that holds
    # its P (the same numbers as inverting all of P; the lab's 10,001 steps hold 1,391 distinct
    # rows once the recursion sits at its fixed point), and P itself is not completed
    rows, src = seq.stored()
    distinct, which = np.unique(src, return_inverse=True)
    Pinv = np.ascontiguousarray(_inv_stack(rows[distinct])[which])
    Sinv = _inv_stack(np.asarray(seq.S)) if M else np.zeros((0, 2, 2))
    block = is_block_model(model)
    children = (seed if isinstance(seed, np.random.SeedSequence)
                else np.random.SeedSequence(seed)).spawn(runs)

    nees_sum = np.zeros(N)
    nis_sum = np.zeros(M)
    se_sum = np.zeros((N, 5))
    chunk = max(1, min(runs, _CHUNK_BYTES // max(1, N * 8 * _FLOATS_PER_RUN_STEP)))
    done = 0
    x0 = np.asarray(model.x0, dtype=float)
    while done < runs:
        r = min(chunk, runs - done)
        sims = [simulate(sc, seed=children[done + i]) for i in range(r)]
        x_true = np.empty((r, N, 5))
        for i, s in enumerate(sims):  # the states' columns straight into the stack (no per-run copy)
            for j, col in enumerate((s.x, s.v, s.b1, s.theta, s.b2)):
                x_true[i, :, j] = col
        if mode == "direct" and block:  # recursion and sums in one compiled pass
            u = np.empty((r, N, 2))
            for i, s in enumerate(sims):
                u[i, :, 0], u[i, :, 1] = s.a_m, s.omega_m
            y = np.stack([s.y for s in sims]) if M else np.zeros((r, 0, 2))
            mc_direct_block(model.Phi, model.Delta, seq.K, x0, u, y, aid, x_true, Pinv, Sinv,
                             nees_sum, se_sum, nis_sum)
        else:
            ests = [run_filter(s, mode=mode, tuning=tuning, model=model) for s in sims]
            x_hat = np.stack([e.x_hat for e in ests])
            innov = np.stack([e.innovation for e in ests])
            e = x_true - x_hat
            nees_sum += np.einsum("rni,nij,rnj->n", e, Pinv, e)
            se_sum += np.einsum("rni,rni->ni", e, e)
            if M:
                nis_sum += np.einsum("rmi,mij,rmj->m", innov, Sinv, innov)
        done += r
        if progress is not None:
            progress(done, runs)
    t = np.arange(N) * sc.h
    return MonteCarloResult(
        scenario=sc, tuning=tuning, mode=mode, runs=runs, seed=seed, t=t, t_aid=t[aid],
        nees=nees_sum / runs, nis=nis_sum / runs,
        nees_bounds=chi2_bounds(5, runs), nis_bounds=chi2_bounds(2, runs),
        rmse_t=np.sqrt(se_sum / runs), sigma_t=np.sqrt(seq.diagonal()))
