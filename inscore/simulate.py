r"""Simulation of the truth, the IMU and the aiding (lab Tasks 1-3), vectorised.

The truth is integrated with the scenario's discretization, the same one the
filter uses, so a matched filter sees exactly the statistics it assumes:

* euler (the lab's model): ``x[k+1] = x[k] + h v[k]``, ``v[k+1] = v[k] + h a[k]``,
  ``theta[k+1] = theta[k] + h omega[k]`` (cumulative sums), biases ``1 - h/T``;
* exact: the world of an IMU that samples, solved exactly: the true ``a`` and ``omega`` are
  held over each step (``x`` gains ``h^2/2 a[k]``), the biases are continuous Gauss-Markov
  processes seen at the samples (``exp(-h/T)``, :func:`inscore.exact` derives the filter's
  model of this world).

The biases follow ``b[k+1] = phi b[k] + n[k]`` (:func:`inscore.gauss_markov`),
run by a compiled loop (:func:`gauss_markov_series`), starting from a draw of the prior. There is
no Python loop per sample. The IMU reports, in both, the sample at ``t_k`` of the true value
plus the bias at ``t_k`` plus a white sample of variance ``q/h``.

Randomness: ``seed`` feeds a :class:`numpy.random.SeedSequence` that is split
into one independent sub-stream per noise source (initial state, w1, w2, w3,
w4, v1, v2). Each stream draws standard normals that are then scaled, so
changing one variance (or an outage) never reshuffles the other sources.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from .caches import ByteLRU
from .discretize import gauss_markov
from .model.profiles import profile_values
from .model.scenario import Scenario

__all__ = ["NoiseDraws", "Simulation", "aiding_epochs", "gauss_markov_series", "noise_draws", "simulate",
           "seed_streams"]

_SOURCES = ("init", "w1", "w2", "w3", "w4", "v1", "v2")


def seed_streams(seed) -> dict[str, np.random.Generator]:
    """One independent :class:`numpy.random.Generator` per noise source, from ``seed``.

    ``seed`` is an int, a sequence of ints or a :class:`numpy.random.SeedSequence`.
    """
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return {name: np.random.Generator(np.random.PCG64(child))
            for name, child in zip(_SOURCES, ss.spawn(len(_SOURCES)), strict=True)}


@dataclass(frozen=True)
class NoiseDraws:
    """The standard normal draws of one seed (read-only): ``init`` (5), ``w2``, ``w4`` (N-1),
    ``w1``, ``w3`` (N), ``v1``, ``v2`` (one per aiding epoch, outages included)."""

    init: np.ndarray
    w1: np.ndarray
    w2: np.ndarray
    w3: np.ndarray
    w4: np.ndarray
    v1: np.ndarray
    v2: np.ndarray


#: Draws by seed and length. They depend on neither the noise variances nor T1, T2 (each
#: source's standard normals are scaled afterwards), so they are kept: a slider move on the
#: Consistency tab's 50 runs then draws nothing again. An entry is 8 bytes a draw, about 4 per
#: sample: the lab's run keeps 0.34 MB, 50 runs 17 MB, a 1e6-step run 32 MB. 256 MiB when the
#: engine is used alone; a share of the process's budget under one (:mod:`inscore.caches`).
_DRAWS = ByteLRU(max_bytes=256 * 2**20, max_entries=512, name="draws")


def _seed_key(ss: np.random.SeedSequence):
    e = ss.entropy
    entropy = e if isinstance(e, int) else tuple(np.asarray(e).ravel().tolist())
    return entropy, tuple(ss.spawn_key), ss.pool_size, ss.n_children_spawned


class _FreshDraws:
    """The draws of a seed that are not kept, each source drawn when it is read and not held:
    a run too long for :data:`_DRAWS` keeps no more memory alive than drawing in place (holding
    all of a long run's draws at once would add them to its peak memory)."""

    def __init__(self, rng: dict, sizes: dict) -> None:
        self._rng, self._sizes = rng, sizes

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_"):
            raise AttributeError(name)
        return self._rng[name].standard_normal(self._sizes[name])


def _draws(seed, N: int, n_aid: int, lazy: bool = False):
    """:func:`noise_draws`' numbers, kept when they fit :data:`_DRAWS`; draws that are not kept
    come as a :class:`_FreshDraws` (each source drawn as it is read) when ``lazy``."""
    given = isinstance(seed, np.random.SeedSequence)
    ss = seed if given else np.random.SeedSequence(seed)
    sizes = {"init": 5, "w1": N, "w2": N - 1, "w3": N, "w4": N - 1, "v1": n_aid, "v2": n_aid}
    nbytes = 8 * sum(sizes.values())
    key = (_seed_key(ss), N, n_aid) if seed is not None and _DRAWS.fits(nbytes) else None
    hit = _DRAWS.get(key) if key is not None else None
    if hit is not None:
        if given:
            ss.spawn(len(_SOURCES))  # as drawing would have
        return hit
    rng = seed_streams(ss)
    if key is None and lazy:
        return _FreshDraws(rng, sizes)
    arrays = {name: rng[name].standard_normal(sizes[name]) for name in _SOURCES}
    for a in arrays.values():
        a.flags.writeable = False
    out = NoiseDraws(**arrays)
    if key is not None:
        _DRAWS.put(key, out, nbytes)
    return out


def noise_draws(seed, N: int, n_aid: int) -> NoiseDraws:
    """The standard normal draws of ``seed`` for ``N`` samples and ``n_aid`` aiding epochs (all
    epochs, outages included): the numbers of :func:`seed_streams`, which :func:`simulate`
    scales. Kept (:data:`_DRAWS`, read-only) unless the seed is ``None`` (fresh entropy) or
    they are over half of its budget. A :class:`numpy.random.SeedSequence` given by the caller
    is spawned from as without the cache (its ``n_children_spawned`` advances), so the caller's
    next spawn is the same."""
    return _draws(seed, N, n_aid)


def aiding_epochs(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """``(all_epochs, kept)``: every aiding sample index ``0, m, 2m, ...`` and the
    boolean mask of those outside the outage windows ``[start, end)`` (a window that ends at
    ``duration`` includes the last sample)."""
    idx = np.arange(0, scenario.n_steps, scenario.aid_every)
    t = idx * scenario.h
    keep = np.ones(idx.shape, dtype=bool)
    eps = 1e-9 * scenario.h
    for s0, s1 in scenario.outages:
        to_end = s1 >= scenario.duration - eps  # a window ending at the end covers the last sample
        keep &= ~((t >= s0 - eps) & ((t < s1 - eps) | to_end))
    return idx, keep


def _profile(profile, amplitude, rate_amplitude, frequency, step_time, N, h):
    t = np.arange(N) * h
    a, omega = profile_values(t, _ProfileArgs(profile, amplitude, rate_amplitude, frequency,
                                              step_time))
    return t, a, omega


#: Longest run whose truth inputs are cached: ``t, a, omega`` and the two sums, 5 arrays of N
#: floats an entry (8 entries at 2e6 samples: 640 MB at most when the engine is used alone; a
#: share of the process's budget under one, :mod:`inscore.caches`). The sums are kept with them
#: because every seed of a scenario (a new seed, each run of a Monte Carlo) adds its own
#: initial ``v`` and ``theta`` to the same ones.
_TRUTH_CACHE_MAX = 2_000_000
_TRUTH = ByteLRU(max_bytes=8 * 40 * _TRUTH_CACHE_MAX, max_entries=8, name="truth")


def _truth_inputs_cached(profile, amplitude, rate_amplitude, frequency, step_time, N, h):
    args = (profile, amplitude, rate_amplitude, frequency, step_time, N, h)
    hit = _TRUTH.get(args)
    if hit is not None:
        return hit
    t, a, omega = _profile(profile, amplitude, rate_amplitude, frequency, step_time, N, h)
    # the cumulative sums of h a and h omega (lab eq. 4), the same for every seed: a run adds
    # its initial v and theta to them
    sum_a, sum_omega = np.cumsum(h * a[:-1]), np.cumsum(h * omega[:-1])
    out = (t, a, omega, sum_a, sum_omega)
    for arr in out:
        arr.flags.writeable = False
    _TRUTH.put(args, out, sum(arr.nbytes for arr in out))
    return out


def _truth_inputs(profile, amplitude, rate_amplitude, frequency, step_time, N, h):
    """``t, a, omega`` and the cumulative sums of ``h a[:-1]`` and ``h omega[:-1]``: the same
    for every seed, so cached (read-only) up to 2e6 samples. Over that, or when the cache
    cannot keep them, the sums are computed by :func:`simulate` in place (``None`` here over
    2e6 samples), so a long run holds no more arrays than it needs."""
    args = (profile, amplitude, rate_amplitude, frequency, step_time, N, h)
    if N <= _TRUTH_CACHE_MAX and _TRUTH.fits(40 * N):
        return _truth_inputs_cached(*args)
    return (*_profile(*args), None, None)


@dataclass(frozen=True)
class _ProfileArgs:
    profile: str
    amplitude: float
    rate_amplitude: float
    frequency: float
    step_time: float


@njit(cache=True, nogil=True, error_model="numpy")
def _gm_loop(e, phi, out):  # pragma: no cover
    """``out[0] = e[0]``, ``out[k] = e[k] + phi out[k-1]``: the recursion of
    ``lfilter([1], [1, -phi], e)``, in its order of operations (bit for bit, tested)."""
    b = e[0]
    out[0] = b
    for k in range(1, e.shape[0]):
        b = e[k] + phi * b
        out[k] = b


def gauss_markov_series(b0: float, phi: float, var: float, n: np.ndarray) -> np.ndarray:
    """A Gauss-Markov series ``b[0] = b0``, ``b[k] = phi b[k-1] + sqrt(var) n[k-1]``.

    Parameters
    ----------
    b0 : float
        The first value.
    phi, var : float
        One step of the process (:func:`inscore.gauss_markov`).
    n : ndarray, shape (N - 1,)
        Standard normal draws.

    Returns
    -------
    ndarray, shape (N,)
        The numbers of ``scipy.signal.lfilter([1], [1, -phi], [b0, sqrt(var) n])``, bit
        for bit, from a compiled loop (faster than ``lfilter``'s general filter).
    """
    e = np.empty(n.shape[0] + 1)
    e[0] = b0
    np.multiply(np.sqrt(var), n, out=e[1:])
    _gm_loop(e, float(phi), e)  # in place: out[k] is written after e[k] is read
    return e


@dataclass(frozen=True, eq=False)
class Simulation:
    """A simulated run: named, time-first arrays (``N`` samples, ``M`` aiding epochs)."""

    scenario: Scenario
    t: np.ndarray
    """(N,) sample times (s)."""
    x: np.ndarray
    """(N,) true position (m)."""
    v: np.ndarray
    """(N,) true velocity (m/s)."""
    theta: np.ndarray
    """(N,) true angle (rad)."""
    a: np.ndarray
    """(N,) true acceleration (m/s^2)."""
    omega: np.ndarray
    """(N,) true angular rate (rad/s)."""
    b1: np.ndarray
    """(N,) accelerometer bias (m/s^2)."""
    b2: np.ndarray
    """(N,) gyro bias (rad/s)."""
    a_m: np.ndarray
    """(N,) accelerometer reading ``a + b1 + w1`` (m/s^2)."""
    omega_m: np.ndarray
    """(N,) gyro reading ``omega + b2 + w3`` (rad/s)."""
    aid_index: np.ndarray
    """(M,) indices into ``t`` of the aiding epochs (outages removed)."""
    y: np.ndarray
    """(M, 2) aiding measurements ``[x + v1, theta + v2]`` (m, rad)."""
    seed: object = None
    """The seed the run was drawn from."""

    @cached_property
    def x_true(self) -> np.ndarray:
        """(N, 5) true filter state ``[x, v, b1, theta, b2]``."""
        return np.column_stack([self.x, self.v, self.b1, self.theta, self.b2])

    @cached_property
    def a_true(self) -> np.ndarray:
        """(N, 2) true ``[a, omega]``."""
        return np.column_stack([self.a, self.omega])

    @cached_property
    def u(self) -> np.ndarray:
        """(N, 2) IMU readings ``[a_m, omega_m]`` (the filter's input)."""
        return np.column_stack([self.a_m, self.omega_m])

    @property
    def t_aid(self) -> np.ndarray:
        """(M,) times of the aiding epochs (s)."""
        return self.t[self.aid_index]


def simulate(scenario: Scenario | None = None, seed=0) -> Simulation:
    """Simulate truth, IMU and aiding for ``scenario`` (default: the lab's).

    Parameters
    ----------
    scenario : Scenario, optional
    seed : int or numpy.random.SeedSequence
        Same seed, same numbers.

    Returns
    -------
    Simulation
    """
    s = Scenario() if scenario is None else scenario
    N, h = s.n_steps, s.h
    idx, keep = aiding_epochs(s)
    d = _draws(seed, N, idx.shape[0], lazy=True)  # (a run too long to keep: drawn as used)
    t, a, omega, sum_a, sum_omega = _truth_inputs(s.profile, s.amplitude, s.rate_amplitude,
                                                  s.frequency, s.step_time, N, h)

    p0 = np.asarray(s.P0_diag())
    x0 = np.asarray(s.x0) + np.sqrt(p0) * d.init

    # Gauss-Markov biases (lab eq. 6-7)
    phi1, var1 = gauss_markov(s.T1, s.q2, h, s.discretization)
    phi2, var2 = gauss_markov(s.T2, s.q4, h, s.discretization)
    b1 = gauss_markov_series(x0[2], phi1, var1, d.w2)
    b2 = gauss_markov_series(x0[4], phi2, var2, d.w4)

    # Truth (lab eq. 4): cumulative sums of the forward-Euler recursion (those of a and omega
    # cached: the same numbers as summing them here)
    v = np.empty(N)
    v[0] = x0[1]
    if sum_a is None:
        np.cumsum(h * a[:-1], out=v[1:])
        v[1:] += x0[1]
    else:
        np.add(sum_a, x0[1], out=v[1:])
    incr = h * v[:-1]
    if s.discretization == "exact":  # a[k] held over the step (an IMU that samples)
        incr = incr + 0.5 * h * h * a[:-1]
    x = np.empty(N)
    x[0] = x0[0]
    np.cumsum(incr, out=x[1:])
    x[1:] += x0[0]
    theta = np.empty(N)
    theta[0] = x0[3]
    if sum_omega is None:
        np.cumsum(h * omega[:-1], out=theta[1:])
        theta[1:] += x0[3]
    else:
        np.add(sum_omega, x0[3], out=theta[1:])

    # IMU (Task 3): white noise of sample variance q / h
    a_m = a + b1 + np.sqrt(s.q1 / h) * d.w1
    omega_m = omega + b2 + np.sqrt(s.q3 / h) * d.w3

    # Aiding: drawn for every epoch, then the outages removed (no reshuffling)
    y_all = np.column_stack([x[idx] + np.sqrt(s.r1 / s.aid_interval) * d.v1,
                             theta[idx] + np.sqrt(s.r2 / s.aid_interval) * d.v2])
    return Simulation(scenario=s, t=t, x=x, v=v, theta=theta, a=a, omega=omega, b1=b1, b2=b2,
                      a_m=a_m, omega_m=omega_m, aid_index=idx[keep], y=y_all[keep], seed=seed)
