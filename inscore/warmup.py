"""Compiling every numba kernel of the engine once, so no user's first request pays for it."""

from __future__ import annotations

from .evaluate.metrics import nees
from .evaluate.montecarlo import run_monte_carlo
from .kalman.analysis import gain_history
from .kalman.modes import MODES, run_filter
from .kalman.smoother import smooth
from .model.scenario import Scenario
from .simulate import simulate

__all__ = ["warm_up"]


def warm_up() -> None:
    """Compile (or load from numba's cache) every compiled kernel: one tiny run of each mode,
    NEES, a two-run Monte Carlo, the RTS smoother and the gain history. ``scripts/install.sh``
    calls it once, so no user's first request pays for compilation."""
    sc = Scenario(duration=1)
    sim = simulate(sc)
    for mode in MODES:
        est = run_filter(sim, mode=mode)
    run_filter(sim).x_ins  # noqa: B018  (the free INS of a direct run)
    nees(sim.x_true, est.x_hat, est.P)
    run_monte_carlo(sc, runs=2)
    smooth(est)
    smooth(est, u=sim.u)  # the general mean pass
    gain_history(est)
