"""Reading a static IMU recording: the phyphox CSV export layout, or a plain ``t,a,omega`` CSV.

Two layouts are recognised from the header (first non-empty line):

* **phyphox** (the app's "Export data" as CSV): quoted column names such as
  ``"Time (s)"``, ``"Acceleration x (m/s^2)"`` (also ``"Linear Acceleration x (m/s^2)"``) and
  ``"Gyroscope x (rad/s)"``; its three CSV flavours are read: comma with a decimal point, tab
  with a decimal point, and semicolon with a decimal comma. phyphox writes one file per sensor
  (``Accelerometer.csv``, ``Gyroscope.csv``); one file with both also works.
* **plain**: columns ``t`` (s), ``a`` (m/s^2) and/or ``omega`` (rad/s).

Every problem is one sentence (:class:`~inscore.InscoreValueError`) naming the file: no time
column, no sensor column, an empty or non-numeric (NaN) value, time not increasing.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.errors import InscoreValueError

__all__ = ["AXES", "Series", "check_length", "parse_recording", "read_recording"]

#: The axes a phyphox file offers.
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Series:
    """One sensor's samples: ``t (N,)`` s and ``y (N,)`` (m/s^2 or rad/s), and where from."""

    sensor: str
    """``"accel"`` or ``"gyro"``."""
    t: np.ndarray
    y: np.ndarray
    source: str
    """File name and column."""

    @property
    def h(self) -> float:
        """Mean sample interval (s)."""
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))

    @property
    def duration(self) -> float:
        """Length of the recording (s)."""
        return float(self.t[-1] - self.t[0])


def _bad(name: str, text: str) -> InscoreValueError:
    return InscoreValueError(f"{name}: {text}", "recording")


def _columns(axis: str) -> dict[str, tuple[str, ...]]:
    return {"t": ("time (s)", "t"),
            "accel": (f"acceleration {axis} (m/s^2)", f"linear acceleration {axis} (m/s^2)", "a"),
            "gyro": (f"gyroscope {axis} (rad/s)", "omega")}


def parse_recording(text: str, name: str = "recording", axis: str = "x") -> dict[str, Series]:
    """The sensor series in CSV ``text`` (see the module docstring).

    Parameters
    ----------
    text : str
        The file's content.
    name : str
        The file's name, for the messages.
    axis : str
        Which phyphox axis to read, one of :data:`AXES`.

    Returns
    -------
    dict
        ``{"accel": Series, "gyro": Series}`` with whichever of the two the file has.
    """
    if axis not in AXES:
        raise InscoreValueError(f"axis = {axis!r} is not allowed: choose one of x, y, z.", "axis")
    lines = text.lstrip("\ufeff").splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if start is None:
        raise _bad(name, "the file is empty; give a CSV with a header line and samples.")
    header = lines[start]
    delim = max(("\t", ";", ","), key=header.count)
    if header.count(delim) == 0:
        delim = ","
    names = [c.strip().strip('"').strip().lower() for c in header.split(delim)]
    want = _columns(axis)
    found = {k: next((names.index(c) for c in cands if c in names), None) for k, cands in want.items()}
    if found["t"] is None:
        raise _bad(name, 'no time column: the header needs "Time (s)" (phyphox) or "t"; it has '
                         f"{', '.join(repr(n) for n in names)}.")
    if found["accel"] is None and found["gyro"] is None:
        raise _bad(name, f'no sensor column: the header needs "Acceleration {axis} (m/s^2)" or '
                         f'"Gyroscope {axis} (rad/s)" (phyphox), or "a" or "omega"; it has '
                         f"{', '.join(repr(n) for n in names)}.")
    body = "\n".join(lines[start + 1:])
    if delim == ";":
        body = body.replace(",", ".")
    if not body.strip():
        raise _bad(name, "the file has a header but no samples.")
    try:
        try:  # numpy's fast parser; empty or odd fields fall back to genfromtxt (NaN, row errors)
            data = np.loadtxt(io.StringIO(body), delimiter=delim, dtype=float, ndmin=2,
                              comments=None)
        except ValueError:
            data = np.genfromtxt(io.StringIO(body), delimiter=delim, dtype=float, ndmin=2,
                                 invalid_raise=True, comments=None)
    except ValueError as e:
        raise _bad(name, f"a row has the wrong number of values ({str(e).splitlines()[-1].strip()})."
                   ) from None
    if data.shape[1] < len(names):
        raise _bad(name, f"rows have {data.shape[1]} values but the header names {len(names)} columns.")
    used = [i for i in found.values() if i is not None]
    nan_rows = np.nonzero(~np.all(np.isfinite(data[:, used]), axis=1))[0]
    if nan_rows.size:
        r = int(nan_rows[0])
        raise _bad(name, f"line {start + 2 + r} has an empty or non-numeric value (NaN) "
                         f"({nan_rows.size} such rows); remove or fill them.")
    t = data[:, found["t"]]
    if len(t) < 2:
        raise _bad(name, "it has fewer than 2 samples.")
    dt = np.diff(t)
    if np.any(dt <= 0):
        r = int(np.nonzero(dt <= 0)[0][0])
        raise _bad(name, f"time is not increasing at line {start + 3 + r} (t = {t[r + 1]:g} s after "
                         f"{t[r]:g} s); sort the rows or remove the repeated ones.")
    out = {}
    for key in ("accel", "gyro"):
        if found[key] is not None:
            out[key] = Series(key, t, data[:, found[key]].copy(), f"{name}: {names[found[key]]}")
    return out


def read_recording(paths, axis: str = "x", max_bytes: int | None = None) -> dict[str, Series]:
    """:func:`parse_recording` of one or more files (say ``Accelerometer.csv`` and
    ``Gyroscope.csv``); a later file's sensor replaces an earlier one's.

    ``max_bytes`` refuses a larger file with one sentence (the dashboard's upload limit).
    """
    paths = [paths] if isinstance(paths, str | Path) else list(paths)
    out: dict[str, Series] = {}
    for p in paths:
        p = Path(p)
        try:
            size = p.stat().st_size
            if max_bytes is not None and size > max_bytes:
                raise _bad(p.name, f"the file has {size:,} bytes, over the limit of {max_bytes:,}.")
            text = p.read_text(encoding="utf-8", errors="replace")
        except OSError as e:
            raise _bad(str(p), f"cannot be read ({e.strerror or e}).") from None
        out.update(parse_recording(text, p.name, axis))
    return out


def check_length(series: Series, tau_max: float | None, factor: float = 10.0) -> float:
    """The longest ``tau`` to use: ``tau_max`` or ``duration / factor``; a ``tau_max`` the
    recording is too short for, or a recording under 100 samples, is one sentence."""
    if len(series.t) < 100:
        raise _bad(series.source, f"{len(series.t)} samples is too short: the Allan deviation "
                                  "needs at least 100.")
    longest = series.duration / factor
    if tau_max is None:
        return longest
    if not (math.isfinite(tau_max) and tau_max > 0):
        raise InscoreValueError(f"tau_max = {tau_max!r} is not allowed: it must be > 0 s.", "tau_max")
    if tau_max > longest * (1 + 1e-9):
        raise _bad(series.source, f"{series.duration:g} s of data is too short for tau up to "
                                  f"{tau_max:g} s: it needs at least {factor:g} x tau_max = "
                                  f"{factor * tau_max:g} s.")
    return float(tau_max)
