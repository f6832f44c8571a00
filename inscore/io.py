"""Export and reload runs: NPZ (everything needed to recompute the run) and CSV."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .model.errors import InscoreValueError

__all__ = ["load_npz", "run_arrays", "save_csv", "save_npz"]


def run_arrays(simulation, estimate) -> dict[str, np.ndarray]:
    """The NPZ export's arrays: data, estimates and the model actually used.

    ``t (N,)``, ``x_true (N, 5)``, ``a_true (N, 2)`` (true a, omega), ``u (N, 2)`` (IMU
    readings), ``aid_index (M,)``, ``y (M, 2)``, ``x_hat (N, 5)``, ``P (N, 5, 5)``,
    ``x_ins (N, 5)``, ``innovation (M, 2)``, ``S (M, 2, 2)``, ``Phi, Delta, Gamma, H, Qd,
    Rd, x0, P0``, and JSON strings ``scenario``, ``tuning``, ``mode``.
    """
    out = {"t": simulation.t, "x_true": simulation.x_true, "a_true": simulation.a_true,
           "u": simulation.u, "aid_index": simulation.aid_index, "y": simulation.y,
           "x_hat": estimate.x_hat, "P": np.asarray(estimate.P), "x_ins": estimate.x_ins,
           "innovation": estimate.innovation, "S": np.asarray(estimate.S)}
    out.update(estimate.model.arrays())
    out["scenario"] = np.array(json.dumps(simulation.scenario.to_dict()))
    out["tuning"] = np.array(json.dumps(estimate.tuning.to_dict()))
    out["mode"] = np.array(estimate.mode)
    return out


def save_npz(path, simulation, estimate, smoothed=None) -> Path:
    """Write :func:`run_arrays` to ``path`` (compressed NPZ). Returns the path.

    With ``smoothed`` (an :class:`inscore.Smoothed` of ``estimate``), the file also holds the
    smoothed ``x_s (N, 5)`` and ``P_s (N, 5, 5)`` (``inscore run --smooth``).
    """
    path = Path(path)
    arrays = run_arrays(simulation, estimate)
    if smoothed is not None:
        arrays.update(smoothed.arrays())
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as bool
    return path


def load_npz(path) -> dict:
    """Read an NPZ written by :func:`save_npz`; ``scenario`` and ``tuning`` come back as dicts."""
    try:
        with np.load(path, allow_pickle=False) as f:
            d = {k: f[k] for k in f.files}
    except (OSError, ValueError) as exc:
        raise InscoreValueError(f"{path}: not an inscore NPZ file ({exc}).", "path") from exc
    for k in ("scenario", "tuning"):
        if k in d:
            d[k] = json.loads(str(d[k]))
    if "mode" in d:
        d["mode"] = str(d["mode"])
    return d


CSV_COLUMNS = ("t", "x", "v", "b1", "theta", "b2", "a", "omega", "a_m", "omega_m",
               "y_x", "y_theta", "x_hat", "v_hat", "b1_hat", "theta_hat", "b2_hat",
               "sigma_x", "sigma_v", "sigma_b1", "sigma_theta", "sigma_b2")


def save_csv(path, simulation, estimate, smoothed=None) -> Path:
    """One row per IMU sample: truth, IMU, aiding, estimate, sigma (:data:`CSV_COLUMNS`).

    With ``smoothed`` (an :class:`inscore.Smoothed`), the columns ``xs_<state>`` and
    ``sigma_s_<state>`` (the smoothed estimate and its sigma) follow (``inscore run --smooth``).

    The two aiding columns ``y_x, y_theta`` are empty where the sample has no aiding
    measurement (between epochs, in an outage). Every other cell is a number: a diverged
    estimate or covariance is written as ``nan`` (or ``inf``), so it cannot be mistaken
    for a missing measurement.
    """
    path = Path(path)
    N = simulation.t.shape[0]
    y = np.full((N, 2), np.nan)
    y[simulation.aid_index] = simulation.y
    header = list(CSV_COLUMNS)
    parts = [simulation.t, simulation.x_true, simulation.a_true, simulation.u, y,
             estimate.x_hat, estimate.sigma]
    if smoothed is not None:
        extra = smoothed.columns()
        header += list(extra)
        parts += list(extra.values())
    cols = np.column_stack(parts)
    cells = np.char.mod("%.17g", cols).astype(object)
    has_aid = np.zeros(N, dtype=bool)
    has_aid[simulation.aid_index] = True
    first_y = CSV_COLUMNS.index("y_x")
    cells[~has_aid, first_y:first_y + 2] = ""  # blank = no aiding; nan anywhere = a nan value
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(",".join(header) + "\n")
        f.writelines(",".join(row) + "\n" for row in cells)
    return path
