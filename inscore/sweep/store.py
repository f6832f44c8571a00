"""Sweep output files: CSV appended row by row, Parquet through a SQLite journal.

* ``FILE.csv``: each finished point is one line, written and flushed at once (the
  :mod:`csv` module); a line cut short by a kill is dropped on the next open.
* ``FILE.parquet``: each finished point is committed to a SQLite journal
  ``FILE.parquet.journal.sqlite`` (WAL mode; the point's key is the table's primary key,
  so a retried point replaces its old row). At the end of a run the journal and the
  previous file are written once as one Parquet table (to a temporary file, then an atomic
  rename) and the journal is removed. After a kill the journal stays; :func:`read_sweep`
  and the next run read it with the file.

Why SQLite: one autocommit ``INSERT OR REPLACE`` per point is cheap and loses nothing after a
SIGKILL, where ``pyarrow.dataset`` part files need one file per point to lose nothing (or lose
the unwritten batch), and a CSV journal folded into the Parquet file every few seconds
rewrites every row each time (quadratic in the points). ``benchmarks/sweep.py --store``
measures the three.

A journal ``FILE.parquet.partial.csv`` left by an older inscore is read and folded in too.
"""

from __future__ import annotations

import csv
import json
import os
import sqlite3
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..model.errors import InscoreValueError
from .fields import FIELDS, column_kind
from .plan import SweepPlan, point_key

__all__ = ["CsvAppender", "ParquetWriter", "SqliteJournal", "arrow_table", "dedupe", "format_cell",
           "journal_path", "legacy_journal_path", "open_output", "read_sweep", "row_key"]


# --------------------------------------------------------------------------- rows and keys
def row_key(row: Mapping[str, Any], param_names: Iterable[str]) -> tuple[str, ...]:
    """The point key of an output row (see :attr:`SweepPoint.key`)."""
    return point_key({k: row[k] for k in param_names}, row["runs"], row["seed"], row["settle"])


def param_names_of(header: Sequence[str]) -> list[str]:
    """The parameter columns of an output's header."""
    return [h for h in header if h in FIELDS]


def dedupe(rows: list[dict[str, Any]], header: Sequence[str]) -> list[dict[str, Any]]:
    """One row per point, the last one wins (a retried failure replaces its old row)."""
    names = param_names_of(header)
    out: dict[tuple, dict] = {}
    for r in rows:
        out[row_key(r, names)] = r
    return list(out.values())


def format_cell(v: Any) -> str:
    """A CSV cell: floats exactly (``repr``), everything else as text."""
    return repr(float(v)) if isinstance(v, (float, np.floating)) else str(v)


def _parse_cell(name: str, text: str) -> Any:
    kind = column_kind(name)
    return float(text) if kind == "float" else int(text) if kind == "int" else text


# --------------------------------------------------------------------------- CSV
def _read_csv(path: Path) -> tuple[list[str] | None, list[dict[str, Any]]]:
    if not path.exists() or path.stat().st_size == 0:
        return None, []
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        rows = []
        for cells in reader:
            if header is None or len(cells) != len(header):
                continue  # a line cut short by an interruption
            try:
                rows.append({h: _parse_cell(h, c) for h, c in zip(header, cells, strict=True)})
            except ValueError:
                continue
    return header, rows


def _trim_partial_line(path: Path) -> None:
    """Drop a last line cut short by an interruption, so the next row starts on its own line."""
    with open(path, "rb+") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        if size == 0:
            return
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return
        pos = size - 1
        while pos > 0:
            step = min(65536, pos)
            f.seek(pos - step)
            chunk = f.read(step)
            i = chunk.rfind(b"\n")
            if i >= 0:
                f.truncate(pos - step + i + 1)
                return
            pos -= step
        f.truncate(0)


class CsvAppender:
    """Appends rows to a CSV file, one flushed line per finished point."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.path, self.columns = path, list(columns)
        new = not path.exists() or path.stat().st_size == 0
        if not new:
            _trim_partial_line(path)
        self._f = open(path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._f)
        if new:
            self._w.writerow(self.columns)
            self._f.flush()

    def write(self, row: Mapping[str, Any]) -> None:
        """Append ``row`` and flush it to the OS (a kill after this keeps it)."""
        self._w.writerow([format_cell(row[c]) for c in self.columns])
        self._f.flush()

    def close(self) -> None:
        """Close the file."""
        self._f.close()


# --------------------------------------------------------------------------- SQLite journal
def journal_path(path: Path) -> Path:
    """The SQLite journal of a Parquet output."""
    return path.with_name(path.name + ".journal.sqlite")


def legacy_journal_path(path: Path) -> Path:
    """The CSV journal older versions kept beside a Parquet output (read, then removed)."""
    return path.with_name(path.name + ".partial.csv")


def _jsonable(v: Any) -> Any:
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


class SqliteJournal:
    """Finished rows of a Parquet output, one committed ``INSERT OR REPLACE`` each.

    Table ``rows(key TEXT PRIMARY KEY, row TEXT)`` with the row as JSON (NaN kept), and
    ``meta`` holding the columns. WAL mode with ``synchronous=NORMAL``: a commit is in the
    operating system's hands when :meth:`write` returns, so killing the process (SIGKILL
    included) loses no written row; only a power cut can lose the last commits.
    """

    def __init__(self, path: Path, columns: Sequence[str] | None = None):
        self.path = path
        self.con = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
        self.con.execute("PRAGMA journal_mode=WAL")
        self.con.execute("PRAGMA synchronous=NORMAL")
        self.con.execute("CREATE TABLE IF NOT EXISTS meta (k TEXT PRIMARY KEY, v TEXT)")
        self.con.execute("CREATE TABLE IF NOT EXISTS rows (key TEXT PRIMARY KEY, row TEXT)")
        if columns is not None:
            self.con.execute("INSERT OR IGNORE INTO meta VALUES ('columns', ?)", (json.dumps(list(columns)),))
        self.columns = self.header()
        self._names = param_names_of(self.columns or [])

    def header(self) -> list[str] | None:
        """The columns the journal was made for (``None``: empty journal)."""
        hit = self.con.execute("SELECT v FROM meta WHERE k = 'columns'").fetchone()
        return json.loads(hit[0]) if hit else None

    def write(self, row: Mapping[str, Any]) -> None:
        """Commit ``row`` (replacing an earlier row of the same point)."""
        key = "\x1f".join(row_key(row, self._names))
        assert self.columns is not None, "a journal opened without columns takes no rows"
        text = json.dumps({c: _jsonable(row[c]) for c in self.columns})
        self.con.execute("INSERT OR REPLACE INTO rows VALUES (?, ?)", (key, text))

    def rows(self) -> list[dict[str, Any]]:
        """Every row, in the order they were (last) written."""
        cur = self.con.execute("SELECT row FROM rows ORDER BY rowid")
        return [json.loads(r[0]) for r in cur]

    def close(self) -> None:
        """Close the database."""
        self.con.close()


def _read_journal(path: Path) -> tuple[list[str] | None, list[dict[str, Any]]]:
    j = journal_path(path)
    if not j.exists():
        return None, []
    db = SqliteJournal(j)
    try:
        return db.header(), db.rows()
    finally:
        db.close()


def _remove_journal(path: Path) -> None:
    j = journal_path(path)
    for p in (j, j.with_name(j.name + "-wal"), j.with_name(j.name + "-shm"), legacy_journal_path(path)):
        p.unlink(missing_ok=True)


# --------------------------------------------------------------------------- Parquet
def _read_parquet(path: Path) -> tuple[list[str] | None, list[dict[str, Any]]]:
    if not path.exists():
        return None, []
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    return list(table.column_names), table.to_pylist()


def arrow_table(rows: list[dict[str, Any]], columns: Sequence[str]):
    """A :mod:`pyarrow` table of ``rows`` with the columns' types (see :func:`column_kind`)."""
    import pyarrow as pa

    types = {"float": pa.float64(), "int": pa.int64(), "str": pa.string()}
    return pa.table({c: pa.array([r[c] for r in rows], type=types[column_kind(c)]) for c in columns})


def _read_parquet_output(path: Path) -> tuple[list[str] | None, list[dict[str, Any]]]:
    """A Parquet output with its journals: ``(header, rows)``, oldest rows first."""
    header, rows = _read_parquet(path)
    legacy = legacy_journal_path(path)
    journals = ((legacy.name, _read_csv(legacy)), (journal_path(path).name, _read_journal(path)))
    for name, (jh, jrows) in journals:
        if header is None:
            header = jh
        elif jh is not None and jh != header:
            raise InscoreValueError(f"--out {path}: its journal {name} does not match the file; remove "
                                    f"one of them.", "out")
        rows = rows + jrows
    return header, rows


class ParquetWriter:
    """Commits each row to the SQLite journal; writes the Parquet file once, on close."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.path, self.columns = path, list(columns)
        self._journal = SqliteJournal(journal_path(path), self.columns)

    def write(self, row: Mapping[str, Any]) -> None:
        """Commit ``row`` to the journal (kept if the process is killed right after)."""
        self._journal.write(row)

    def close(self) -> None:
        """Write the file and the journal's rows as one Parquet table, then drop the journal."""
        import pyarrow.parquet as pq

        self._journal.close()
        header, rows = _read_parquet_output(self.path)
        rows = dedupe(rows, self.columns)
        tmp = self.path.with_name(self.path.name + ".tmp")
        pq.write_table(arrow_table(rows, self.columns), tmp)
        os.replace(tmp, self.path)  # atomic: the file is always a whole table
        _remove_journal(self.path)


# --------------------------------------------------------------------------- reading, opening
def read_sweep(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a sweep output (CSV or Parquet, with an unfinished journal folded in).

    One row per point (the last one written wins), as dicts of typed values.
    """
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        header, rows = _read_parquet_output(path)
    else:
        header, rows = _read_csv(path)
    return dedupe(rows, header) if header else []


def open_output(path: Path, plan: SweepPlan, retry_failed: bool):
    """Check an existing output against ``plan``; return ``(writer, done_keys, existing_rows)``.

    ``done_keys`` are the keys of the points not to run again (all recorded points, or
    only the ``ok`` ones with ``retry_failed``).
    """
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise InscoreValueError(f"--out = {str(path)!r} is not allowed: the file name must end in .csv "
                                f"or .parquet.", "out")
    if path.parent and not path.parent.exists():
        raise InscoreValueError(f"--out {path}: the folder {path.parent} does not exist.", "out")
    if suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InscoreValueError("--out *.parquet needs pyarrow: pip install 'inscore[sweep]', or "
                                    "write a .csv.", "out") from None
        header, rows = _read_parquet_output(path)
    else:
        header, rows = _read_csv(path)
    cols = list(plan.columns)
    if header is not None and header != cols:
        raise InscoreValueError(
            f"--out {path} holds a sweep with other columns ({', '.join(param_names_of(header))} "
            f"+ results); this sweep writes {', '.join(plan.param_names)}. Use another --out, or the "
            f"same --grid/--set fields in the same order to resume it.", "out")
    rows = dedupe(rows, cols) if header else []
    done = {row_key(r, plan.param_names) for r in rows if not (retry_failed and r["status"] != "ok")}
    writer = ParquetWriter(path, cols) if suffix == ".parquet" else CsvAppender(path, cols)
    return writer, done, rows
