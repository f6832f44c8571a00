r"""Monte Carlo sweeps over a grid of scenario and tuning parameters (``inscore sweep``).

A sweep is the Cartesian product of one or more *grids*, each over one field of
:class:`~inscore.Scenario` or :class:`~inscore.Tuning` (or the filter ``mode``),
with every other field fixed (``--set``). Each point runs
:func:`inscore.run_monte_carlo` (the gain sequence is computed once per point and
reused by all its runs) and yields one row:

* the point's parameters, ``runs``, ``seed``, ``settle``;
* ``status`` (``"ok"`` or ``"failed"``) and ``error`` (the reason of a failure);
* ``steps`` (IMU samples per run), ``rmse_<state>`` and ``sigma_<state>`` (RMSE over
  runs and time, and the filter's RMS predicted sigma, per state);
* ``nees_mean``, ``nis_mean``: the run-averaged NEES/NIS, averaged over ``t >= settle``
  (5 and 2 when the filter is consistent), and ``nees_inside``, ``nis_inside``: the
  fraction of those times at which the run-averaged value lies inside its 95%
  chi-square band.

Reproducible: point ``p`` draws its runs from
``SeedSequence([seed, *blake2b(p)])``, where ``p`` is the point's resolved scenario,
tuning and mode (the fields that differ from their defaults). So a point has the
same numbers whatever the grid around it, the completion order, the number of
workers or the machine, and a sweep with more runs extends one with fewer.

Resumable: rows are appended to the output as each point finishes (CSV), or committed
to a SQLite journal ``FILE.parquet.journal.sqlite`` that is written into the Parquet file
once, at the end. Points already in the output (or its journal) are skipped.

Execution: in-process (``workers=1``), on a local process pool (default: all cores),
or on a Dask distributed cluster (``scheduler="tcp://HOST:PORT"``; needs the optional
``sweep`` extra: ``pip install inscore[sweep]``).

Typical use::

    inscore sweep --grid q_scale=0.01:100:9:log --grid r_scale=0.01:100:9:log \
        --runs 50 --out sweep.csv

or from Python::

    from inscore.sweep import parse_grid, plan_sweep, run_sweep
    plan = plan_sweep([parse_grid("q_scale=0.1:10:5:log")], runs=20)
    rows = run_sweep(plan, workers=1).rows

The package, by job: :mod:`~inscore.sweep.fields` (what can be swept, from the parameter
table), :mod:`~inscore.sweep.grid` (``--grid``/``--set`` parsing),
:mod:`~inscore.sweep.plan` (points, keys and seeds), :mod:`~inscore.sweep.store`
(output files) and :mod:`~inscore.sweep.execute` (one point; serial, pool and Dask runs).
It owns the sweep engine and its files; it must not parse the command line or print (the
``inscore sweep`` command is :mod:`inscore.cli.sweep`, above it), and it reaches the filters
only through :func:`inscore.run_monte_carlo`.
"""

from .execute import DASK_TIMEOUT, SweepResult, evaluate_point, run_sweep
from .fields import FIELDS, METRIC_COLUMNS, RUN_COLUMNS, FieldInfo
from .grid import parse_grid, parse_set
from .plan import SweepPlan, SweepPoint, plan_sweep, point_key
from .store import read_sweep, row_key

__all__ = [
    "DASK_TIMEOUT",
    "FIELDS",
    "METRIC_COLUMNS",
    "RUN_COLUMNS",
    "FieldInfo",
    "SweepPlan",
    "SweepPoint",
    "SweepResult",
    "evaluate_point",
    "parse_grid",
    "parse_set",
    "plan_sweep",
    "point_key",
    "read_sweep",
    "row_key",
    "run_sweep",
]
