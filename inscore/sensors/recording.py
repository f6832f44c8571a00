"""Reading a static IMU recording: the exports of phyphox and Sensor Logger, or a plain CSV.

A file is read from its header (its first non-empty line); the delimiter is the one the header
uses most (comma, tab or semicolon; with a semicolon the decimal mark is a comma, phyphox's
third flavour). Recognised columns:

* **time**: ``seconds_elapsed`` (Sensor Logger, whose ``time`` column is epoch nanoseconds),
  ``Time (s)`` (phyphox) or ``t`` (s); ``Time (ms)``, ``Time (us)`` and ``Time (ns)`` are
  converted. A bare ``time`` has no unit and is not used.
* **one axis of a sensor** (``axis`` x, y or z): any column named ``<label> <axis> (<unit>)``,
  ``<axis> (<unit>)`` or ``<axis>``. phyphox's current layout is ``"X (rad/s)"`` /
  ``"X (m/s^2)"``, its older one ``"Gyroscope x (rad/s)"``, ``"Acceleration x (m/s^2)"``,
  ``"Linear Acceleration x (m/s^2)"``; Sensor Logger writes ``x`` (and once
  ``GYROSCOPE X (rad/s)``). The **unit** tells the sensor: rad/s, deg/s or °/s a gyro (deg
  converted to rad), m/s^2, m/s² or g an accelerometer (g converted to m/s^2); a unit of any
  other quantity (µT, hPa, ...) is no IMU. Where the unit is missing or ambiguous the label
  and then the **file name** decide: ``Gyroscope.csv`` a gyro, ``Accelerometer.csv``,
  ``TotalAcceleration.csv`` or ``Linear Acceleration.csv`` an accelerometer, and a *gravity*
  file (phyphox's and Sensor Logger's ``Gravity.csv``, also in m/s^2) is refused: it is the
  phone's filtered estimate of gravity, not a sensor's samples.
* **plain**: ``a`` (m/s^2) and ``omega`` (rad/s).

A **zip** (phyphox's "Export data" of one CSV per sensor, or Sensor Logger's zipped export)
is read member by member: every CSV of an accelerometer or a gyro is used (the first of
``Accelerometer.csv``, ``Gyroscope.csv``, ``Raw Data.csv``, then the others by name,
uncalibrated ones last), anything else (``meta/``, Location, Magnetometer, Gravity, ...) is
skipped.

Large files are parsed by pandas' C parser when pandas is installed (it comes with the
dashboard), by numpy's ``loadtxt`` otherwise; a problem is then located by numpy. Every
problem is one sentence (:class:`~inscore.InscoreValueError`) naming the file and the header
it saw: no time column, no sensor column, an empty or non-numeric (NaN) value, time not
increasing, a file that is not text.
"""

from __future__ import annotations

import io
import math
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.errors import InscoreValueError
from .grades import G0

__all__ = ["AXES", "MAX_UNZIPPED_BYTES", "Progress", "Series", "check_length", "parse_export",
           "parse_recording", "read_recording"]

#: The axes a phone export offers.
AXES = ("x", "y", "z")
#: The most a zip's CSV members may hold, uncompressed, together (bytes).
MAX_UNZIPPED_BYTES = 1_500_000_000

#: A progress report: ``progress(fraction_done, what)`` with ``fraction_done`` in 0 .. 1.
Progress = Callable[[float, str], None]

_GYRO_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180, "°/s": math.pi / 180, "dps": math.pi / 180}
_ACCEL_UNITS = {"m/s^2": 1.0, "m/s²": 1.0, "m/s2": 1.0, "m s^-2": 1.0, "g": G0}
_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}
_COLUMN = re.compile(r"^(?:(?P<label>.*?)\s+)?(?P<axis>[xyz])\s*(?:\((?P<unit>[^)]*)\))?$")
_TIME = re.compile(r"^(?:time|t)\s*\((?P<unit>[^)]*)\)$")
#: Words of a label or a file name that name a sensor (checked in this order).
_WORDS = (("gravity", "gravity"), ("gyro", "gyro"), ("rotation rate", "gyro"),
          ("accel", "accel"), ("magnet", "other"), ("orientation", "other"),
          ("location", "other"), ("baro", "other"), ("pressure", "other"))
_PARSE_CHUNK_ROWS = 250_000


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


def _word_kind(text: str) -> str | None:
    text = text.lower()
    return next((kind for word, kind in _WORDS if word in text), None)


def _column_sensor(label: str, unit: str | None, file_name: str) -> tuple[str | None, float]:
    """``(sensor, factor to SI)`` of a sensor column: ``"accel"``, ``"gyro"``, ``"gravity"``,
    ``"other"`` (not an IMU) or ``None`` (nothing tells)."""
    stem = Path(file_name).stem
    if _word_kind(label) == "gravity" or (not label and _word_kind(stem) == "gravity"):
        return "gravity", 1.0
    if unit is not None:
        u = unit.strip().lower().replace(" ", "")
        if u in _GYRO_UNITS:
            return "gyro", _GYRO_UNITS[u]
        if u in _ACCEL_UNITS:
            return "accel", _ACCEL_UNITS[u]
        if u:
            return "other", 1.0
    for text in (label, stem):
        kind = _word_kind(text)
        if kind is not None:
            return kind, 1.0
    return None, 1.0


def _header_names(header: str) -> tuple[str, list[str]]:
    delim = max(("\t", ";", ","), key=header.count)
    if header.count(delim) == 0:
        delim = ","
    return delim, [c.strip().strip('"').strip() for c in header.split(delim)]


def _find_columns(names: list[str], file_name: str, axis: str):
    """``(time index, time factor to s, {sensor: (index, factor to SI)}, kinds seen)``."""
    low = [n.lower() for n in names]
    t_idx, t_fac = None, 1.0
    if "seconds_elapsed" in low:
        t_idx = low.index("seconds_elapsed")
    elif "t" in low:
        t_idx = low.index("t")
    else:
        for i, n in enumerate(low):
            m = _TIME.match(n)
            if m and m.group("unit").strip() in _TIME_UNITS:
                t_idx, t_fac = i, _TIME_UNITS[m.group("unit").strip()]
                break
    found: dict[str, tuple[int, float]] = {}
    seen: set[str] = set()
    for i, n in enumerate(low):
        if n == "a" and "accel" not in found:
            found["accel"] = (i, 1.0)
            continue
        if n == "omega" and "gyro" not in found:
            found["gyro"] = (i, 1.0)
            continue
        m = _COLUMN.match(n)
        if m is None:
            continue
        sensor, factor = _column_sensor(m.group("label") or "", m.group("unit"), file_name)
        seen.add(sensor or "unknown")
        if m.group("axis") == axis and sensor in ("accel", "gyro") and sensor not in found:
            found[sensor] = (i, factor)
    return t_idx, t_fac, found, seen


def _listed(names: list[str]) -> str:
    shown = ", ".join(repr(n) for n in names[:12])
    return shown + (f" and {len(names) - 12} more" if len(names) > 12 else "")


def _no_sensor_sentence(names: list[str], seen: set[str], axis: str) -> str:
    if "gravity" in seen:
        why = ("it holds the phone's gravity estimate (a filtered signal, not a sensor's samples); "
               "give the Accelerometer or Gyroscope file")
    elif "unknown" in seen:
        why = (f"its {axis}, y, z columns carry no unit, and neither they nor the file name say "
               "which sensor: name the file Accelerometer.csv or Gyroscope.csv (as Sensor Logger "
               "does)")
    elif "other" in seen:
        why = "its columns are of another sensor (not an accelerometer or a gyro)"
    else:
        why = (f'the header needs "X (m/s^2)" or "X (rad/s)" (phyphox), "Acceleration {axis} '
               f'(m/s^2)" or "Gyroscope {axis} (rad/s)" (phyphox, older), x/y/z in a file named '
               f'Accelerometer.csv or Gyroscope.csv (Sensor Logger), or "a" or "omega"')
    return f"no sensor column for axis {axis} (an accelerometer or a gyro): {why}; it has {_listed(names)}."


def _numbers_numpy(body: str, delim: str, cols: list[int], name: str, first_line: int) -> np.ndarray:
    """numpy's parser (and the one that locates a problem): the used columns as floats."""
    if delim == ";":
        body = body.replace(",", ".")
    try:
        try:  # numpy's fast parser; empty or odd fields fall back to genfromtxt (NaN, row errors)
            data = np.loadtxt(io.StringIO(body), delimiter=delim, dtype=float, ndmin=2,
                              comments=None, usecols=cols)
        except ValueError:
            data = np.genfromtxt(io.StringIO(body), delimiter=delim, dtype=float, ndmin=2,  # type: ignore[call-overload]
                                 invalid_raise=True, comments=None, usecols=cols)
    except (ValueError, IndexError) as e:
        raise _bad(name, f"a row has the wrong number of values ({str(e).splitlines()[-1].strip()})."
                   ) from None
    return data


def _numbers_pandas(body: bytes, delim: str, cols: list[int], progress: Progress | None
                    ) -> np.ndarray | None:
    """pandas' C parser, in chunks (progress by the bytes read); ``None`` when pandas is not
    there or the body has anything but numbers (numpy then says what)."""
    try:
        import pandas as pd
    except ImportError:
        return None
    buf = io.BytesIO(body)
    parts = []
    try:
        with pd.read_csv(buf, sep=delim, header=None, usecols=cols, dtype=float, engine="c",
                         decimal="," if delim == ";" else ".", skip_blank_lines=True,
                         chunksize=_PARSE_CHUNK_ROWS, quoting=3) as reader:
            for chunk in reader:
                parts.append(chunk[cols].to_numpy(dtype=float))
                if progress is not None:
                    progress(min(buf.tell() / max(len(body), 1), 1.0), "parsing")
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    if not parts:
        return None
    data = np.concatenate(parts) if len(parts) > 1 else parts[0]
    return data if np.all(np.isfinite(data)) else None


def parse_recording(text: str | bytes, name: str = "recording", axis: str = "x",
                    progress: Progress | None = None) -> dict[str, Series]:
    """The sensor series in one CSV (see the module docstring).

    Parameters
    ----------
    text : str or bytes
        The file's content (bytes are read as UTF-8).
    name : str
        The file's name: it tells the sensor where the columns do not, and names the file in
        the messages.
    axis : str
        Which axis to read, one of :data:`AXES`.
    progress : callable, optional
        Called as ``progress(fraction, "parsing")`` while a large file is parsed.

    Returns
    -------
    dict
        ``{"accel": Series, "gyro": Series}`` with whichever of the two the file has.
    """
    if axis not in AXES:
        raise InscoreValueError(f"axis = {axis!r} is not allowed: choose one of x, y, z.", "axis")
    raw = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    if b"\0" in raw[:4096]:
        raise _bad(name, "is not a text file (CSV); give the CSV export, or its zip.")
    raw = raw.removeprefix(b"\xef\xbb\xbf")
    # the header: the first non-empty line
    pos, start = 0, 0
    while True:
        end = raw.find(b"\n", pos)
        line = raw[pos:] if end < 0 else raw[pos:end]
        if line.strip() or end < 0:
            break
        pos, start = end + 1, start + 1
    header = line.decode("utf-8", errors="replace").strip("\r")
    if not header.strip():
        raise _bad(name, "the file is empty; give a CSV with a header line and samples.")
    delim, names = _header_names(header)
    t_idx, t_fac, found, seen = _find_columns(names, name, axis)
    if t_idx is None:
        raise _bad(name, 'no time column: the header needs "Time (s)" (phyphox), '
                         f'"seconds_elapsed" (Sensor Logger) or "t"; it has {_listed(names)}.')
    if not found:
        raise _bad(name, _no_sensor_sentence(names, seen, axis))
    body = raw[pos + len(line) + 1:] if end >= 0 else b""
    if not body.strip():
        raise _bad(name, "the file has a header but no samples.")
    keys = list(found)
    cols = [t_idx] + [found[k][0] for k in keys]
    data = _numbers_pandas(body, delim, cols, progress)
    if data is None:
        data = _numbers_numpy(body.decode("utf-8", errors="replace"), delim, cols, name, start)
    if data.shape[1] < len(cols):
        raise _bad(name, f"rows have {data.shape[1]} values but the header names {len(names)} columns.")
    nan_rows = np.nonzero(~np.all(np.isfinite(data), axis=1))[0]
    if nan_rows.size:
        r = int(nan_rows[0])
        raise _bad(name, f"line {start + 2 + r} has an empty or non-numeric value (NaN) "
                         f"({nan_rows.size} such rows); remove or fill them.")
    t = data[:, 0]
    if len(t) < 2:
        raise _bad(name, "it has fewer than 2 samples.")
    if t_fac != 1.0:
        t = t * t_fac
    dt = np.diff(t)
    if np.any(dt <= 0):
        r = int(np.nonzero(dt <= 0)[0][0])
        raise _bad(name, f"time is not increasing at line {start + 3 + r} (t = {t[r + 1]:g} s after "
                         f"{t[r]:g} s); sort the rows or remove the repeated ones.")
    out = {}
    for j, key in enumerate(keys, start=1):
        factor = found[key][1]
        y = data[:, j] * factor if factor != 1.0 else data[:, j].copy()
        out[key] = Series(key, t, y, f"{name}: {names[found[key][0]]}")
    return out


def _member_rank(member: str) -> tuple[int, str]:
    base = member.rsplit("/", 1)[-1].lower()
    order = ("accelerometer.csv", "gyroscope.csv", "raw data.csv", "totalacceleration.csv")
    if base in order:
        return order.index(base), base
    return (9 if "uncalibrated" in base else 5), base


def _parse_zip(data: bytes, name: str, axis: str, progress: Progress | None) -> dict[str, Series]:
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        raise _bad(name, "is not a readable zip file; give the export's zip or one of its CSVs."
                   ) from None
    with zf:
        members = [i for i in zf.infolist() if not i.is_dir() and i.filename.lower().endswith(".csv")
                   and "/meta/" not in "/" + i.filename.lower() and "__macosx" not in i.filename.lower()]
        if not members:
            listed = ", ".join(i.filename for i in zf.infolist()[:10]) or "nothing"
            raise _bad(name, f"the zip holds no CSV file (it has {listed}).")
        total = sum(i.file_size for i in members)
        if total > MAX_UNZIPPED_BYTES:
            raise _bad(name, f"its CSV files unpack to {total:,} bytes, over the limit of "
                             f"{MAX_UNZIPPED_BYTES:,}.")
        members.sort(key=lambda i: _member_rank(i.filename))
        out: dict[str, Series] = {}
        skipped = []
        done = 0
        for info in members:
            base = info.filename.rsplit("/", 1)[-1]
            head = zf.open(info).read(4096).decode("utf-8", errors="replace")
            head_line = next((ln for ln in head.splitlines() if ln.strip()), "")
            _d, names = _header_names(head_line)
            *_rest, found, _seen = _find_columns(names, base, axis)
            if not (set(found) - set(out)):
                skipped.append(base)
                done += info.file_size
                continue

            def sub(f, what="parsing", *, _done=done, _size=info.file_size):
                if progress is not None:
                    progress((_done + f * _size) / max(total, 1), what)

            for key, s in parse_recording(zf.read(info), base, axis, sub).items():
                if key not in out:
                    out[key] = Series(key, s.t, s.y, f"{name}/{s.source}")
            done += info.file_size
        if not out:
            raise _bad(name, f"no accelerometer or gyro CSV for axis {axis} in the zip (it has "
                             f"{', '.join(i.filename for i in members[:12])}).")
        return out


def parse_export(data: bytes, name: str, axis: str = "x", progress: Progress | None = None
                 ) -> dict[str, Series]:
    """The sensor series of one exported file's bytes: a zip (read member by member) or a
    CSV (:func:`parse_recording`); a zip is told by its content, not by its name."""
    if data[:4] == b"PK\x03\x04" or name.lower().endswith(".zip"):
        return _parse_zip(data, name, axis, progress)
    return parse_recording(data, name, axis, progress)


def read_recording(paths, axis: str = "x", max_bytes: int | None = None,
                   progress: Progress | None = None) -> dict[str, Series]:
    """:func:`parse_export` of one or more files (say ``Accelerometer.csv`` and
    ``Gyroscope.csv``, or an export's zip); a later file's sensor replaces an earlier one's.

    ``max_bytes`` refuses a larger file with one sentence (the dashboard's upload limit);
    ``progress(fraction, what)`` reports reading and parsing over all the files.
    """
    paths = [paths] if isinstance(paths, str | Path) else list(paths)
    sizes = []
    for p in map(Path, paths):
        try:
            sizes.append(p.stat().st_size)
        except OSError as e:
            raise _bad(str(p), f"cannot be read ({e.strerror or e}).") from None
    total = max(sum(sizes), 1)
    out: dict[str, Series] = {}
    done = 0
    for p, size in zip(map(Path, paths), sizes, strict=True):
        if max_bytes is not None and size > max_bytes:
            raise _bad(p.name, f"the file has {size:,} bytes, over the limit of {max_bytes:,}.")
        try:
            data = _read_bytes(p, progress, done, size, total)
        except OSError as e:
            raise _bad(str(p), f"cannot be read ({e.strerror or e}).") from None

        def sub(f, what="parsing", *, _done=done, _size=size):
            if progress is not None:
                progress((_done + (0.3 + 0.7 * f) * _size) / total, what)

        out.update(parse_export(data, p.name, axis, sub))
        done += size
    return out


def _read_bytes(p: Path, progress: Progress | None, done: int, size: int, total: int) -> bytes:
    """The file's bytes, in 8 MB pieces (reading counts for 30 % of a file's progress)."""
    if progress is None or size < 16 * 2 ** 20:
        return p.read_bytes()
    out = bytearray()
    with p.open("rb") as f:
        while piece := f.read(8 * 2 ** 20):
            out += piece
            progress((done + 0.3 * len(out)) / total, "reading")
    return bytes(out)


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
