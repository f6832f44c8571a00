r"""The linear Kalman filter: the three filter modes, a readable numpy reference, the
compiled loops, the covariance/gain sequence they share, the RTS smoother and the analysis
of a run (one step, the gain history, the steady state).

Timing (lab eq. 14-18): the prior at step 0 is ``x0, P0``; at step ``k`` the
filter updates with ``y(k)`` if ``k`` is an aiding epoch, ``x_hat[k], P[k]`` are
that posterior (the prior where there is no update), then it propagates with
``u(k)`` to step ``k + 1``:

.. math::

    K &= \bar P H^T (H \bar P H^T + R_d)^{-1}                      && (15) \\
    \hat x &= \bar x + K (y - H \bar x)                             && (16) \\
    \hat P &= (I - K H) \bar P (I - K H)^T + K R_d K^T              && (17) \\
    \bar x^+ &= \Phi \hat x + \Delta u                              && (18a) \\
    \bar P^+ &= \Phi \hat P \Phi^T + \Gamma Q_d \Gamma^T            && (18b)

(the report's eq. 18a reads ``Phi + x``: a typo for ``Phi x``).

It owns the filters and everything that reads a filter run's covariances: it must not
compute metrics against the truth (:mod:`inscore.evaluate`) nor know about sensors, sweeps or
the command line; it imports only :mod:`inscore.model`, :mod:`inscore.discretize`,
:mod:`inscore.simulate` and the array and cache helpers. One module per job:

* :mod:`~inscore.kalman.reference` -- eq. 14-18 in numpy, line by line (the oracle);
* :mod:`~inscore.kalman.generic` -- the compiled state loops for any model (numba);
* :mod:`~inscore.kalman.kernels` -- the compiled loops of the lab's block model, with the
  scalar Joseph update, the mirrored prediction and the fixed-point shortcut derived next to
  the code;
* :mod:`~inscore.kalman.sequence` -- the data-independent covariance/gain sequence,
  computed once per model and epochs and cached (single-flight), reused by the three
  filter modes, a new seed and every Monte Carlo run;
* :mod:`~inscore.kalman.quadratic` -- ``v' C^-1 v``: the NIS every run carries;
* :mod:`~inscore.kalman.modes` -- the direct and the two indirect filters
  (:func:`run_filter` -> :class:`Estimate`) and the free INS;
* :mod:`~inscore.kalman.smoother` -- the RTS smoother with the input, and its compiled
  passes in :mod:`~inscore.kalman.smoother_kernels`;
* :mod:`~inscore.kalman.analysis` -- one filter step with numbers, the gain history and the
  steady state (DARE).

The compiled covariance loop exploits the lab model's structure: two independent blocks
``[x, v, b1]`` and ``[theta, b2]``, each observed through its first state with a scalar
measurement (diagonal ``Rd``). Any other model falls back to the reference.
"""

from .analysis import FilterStep, GainHistory, SteadyState, filter_step, gain_history, steady_state
from .generic import feedback_loop, state_loop
from .kernels import (
    cov_blocks,
    direct_block,
    feedback_block,
    feedforward_block,
    mc_direct_block,
    state_loop_batch,
)
from .modes import MODES, Estimate, free_ins, run_filter
from .quadratic import nis, quadratic_form
from .reference import predict, reference_filter, reference_sequence, update
from .sequence import (
    BLOCKS,
    CovarianceSequence,
    clear_cache,
    compute_sequence,
    covariance_sequence,
    is_block_model,
)
from .smoother import Smoothed, smooth

__all__ = [
    "BLOCKS",
    "MODES",
    "CovarianceSequence",
    "Estimate",
    "FilterStep",
    "GainHistory",
    "Smoothed",
    "SteadyState",
    "clear_cache",
    "compute_sequence",
    "cov_blocks",
    "covariance_sequence",
    "direct_block",
    "feedback_block",
    "feedback_loop",
    "feedforward_block",
    "filter_step",
    "free_ins",
    "gain_history",
    "is_block_model",
    "mc_direct_block",
    "nis",
    "predict",
    "quadratic_form",
    "reference_filter",
    "reference_sequence",
    "run_filter",
    "smooth",
    "state_loop",
    "state_loop_batch",
    "steady_state",
    "update",
]
