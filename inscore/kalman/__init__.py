r"""The linear Kalman filter: a readable numpy reference, the compiled loops and the
covariance/gain sequence they share.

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

Three modules, one job each:

* :mod:`~inscore.kalman.reference` -- eq. 14-18 in numpy, line by line (the oracle);
* :mod:`~inscore.kalman.kernels` -- the compiled loops (numba), with the scalar Joseph
  update, the mirrored prediction and the fixed-point shortcut derived next to the code
  (the generic loops for any model in :mod:`~inscore.kalman.generic`);
* :mod:`~inscore.kalman.sequence` -- the data-independent covariance/gain sequence,
  computed once per model and epochs and cached (single-flight), reused by the three
  filter modes, a new seed and every Monte Carlo run.

The compiled covariance loop exploits the lab model's structure: two independent blocks
``[x, v, b1]`` and ``[theta, b2]``, each observed through its first state with a scalar
measurement (diagonal ``Rd``). Any other model falls back to the reference.
"""

from .kernels import (
    cov_blocks,
    direct_block,
    feedback_block,
    feedback_loop,
    feedforward_block,
    mc_direct_block,
    state_loop,
    state_loop_batch,
)
from .reference import predict, reference_filter, reference_sequence, update
from .sequence import (
    BLOCKS,
    CovarianceSequence,
    clear_cache,
    compute_sequence,
    covariance_sequence,
    is_block_model,
)

__all__ = [
    "BLOCKS",
    "CovarianceSequence",
    "clear_cache",
    "compute_sequence",
    "cov_blocks",
    "covariance_sequence",
    "direct_block",
    "feedback_block",
    "feedback_loop",
    "feedforward_block",
    "is_block_model",
    "mc_direct_block",
    "predict",
    "reference_filter",
    "reference_sequence",
    "state_loop",
    "state_loop_batch",
    "update",
]
