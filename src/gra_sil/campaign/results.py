"""``results.parquet``: one row per run, consistent on disk at every moment.

Rows are held by run index, so a run that reaches the driver twice (a task recomputed after
its worker died) is still one row.  The file is rewritten whole, to a temporary file renamed
into place, every few seconds and at the end, on an error or on Ctrl-C: whatever stops the
campaign, ``results.parquet`` is either the previous complete file or the new one.  The
campaign's name and digest go into the file's metadata, so ``--resume`` continues only the
campaign that wrote it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

RESULTS = "results.parquet"
#: Columns every row has, first in the file (then the axis values, then the metrics).
LEADING = ("run", "case", "controller")
TRAILING = ("status", "error", "wall_time", "cpu_time", "worker")
#: Statuses a resumed campaign does not run again: a failure is the run's own, and repeats.
COMPLETE = ("ok", "failed")
_META_KEY = b"gra_campaign"


class ResultsError(ValueError):
    """A results file cannot be used (not parquet, another campaign's); names the file."""


class ResultStore:
    """The rows of one campaign, written to ``folder/results.parquet`` (module docstring).

    Parameters
    ----------
    folder : Path
    meta : mapping
        Written into the file's metadata (campaign name, digest, axes).
    axis_columns : iterable of str
        The axis columns, placed after :data:`LEADING`.
    flush_every_s : float
        Least time between two rewrites while rows come in.
    """

    def __init__(self, folder: Path, meta: Mapping[str, Any], axis_columns: Iterable[str],
                 flush_every_s: float = 5.0) -> None:
        self.path = Path(folder) / RESULTS
        self.meta = dict(meta)
        self.axis_columns = tuple(axis_columns)
        self.rows: dict[int, dict[str, Any]] = {}
        self.flush_every_s = flush_every_s
        self._last = time.monotonic()
        self._dirty = False

    def load_existing(self) -> int:
        """Take the rows of an existing file (``--resume``); how many.

        Raises
        ------
        ResultsError
            If the file is not readable parquet or another campaign (digest) wrote it.
        """
        if not self.path.exists():
            return 0
        meta, rows = read_results(self.path)
        if meta.get("digest") != self.meta.get("digest"):
            raise ResultsError(
                f"--resume: {self.path} was written by campaign {meta.get('name')!r} "
                f"(digest {meta.get('digest')}), not by this spec ({self.meta.get('name')!r}, "
                f"digest {self.meta.get('digest')}); use another --out or start afresh")
        for row in rows:
            self.rows[int(row["run"])] = row
        return len(rows)

    def complete(self) -> set[int]:
        """Run indices that need not run again."""
        return {i for i, r in self.rows.items() if r.get("status") in COMPLETE}

    def add(self, row: Mapping[str, Any]) -> None:
        """Record one run's row (replacing an earlier row of the same run)."""
        self.rows[int(row["run"])] = dict(row)
        self._dirty = True
        if time.monotonic() - self._last >= self.flush_every_s:
            self.flush()

    def flush(self) -> Path:
        """Rewrite the file atomically with every row so far."""
        self._last = time.monotonic()
        self._dirty = False
        write_results(self.path, [self.rows[i] for i in sorted(self.rows)], self.meta,
                      self.axis_columns)
        return self.path


def _columns(rows: list[Mapping[str, Any]], axis_columns: tuple[str, ...]) -> list[str]:
    seen: dict[str, None] = {}
    for row in rows:
        seen.update(dict.fromkeys(row))
    axes = [c for c in axis_columns if c in seen]
    fixed = set(LEADING) | set(TRAILING) | set(axes)
    extra = sorted(c for c in seen if c not in fixed)
    return [c for c in LEADING if c in seen] + axes + [c for c in TRAILING if c in seen] + extra


def _array(values: list[Any]) -> pa.Array:
    kinds = {type(v) for v in values if v is not None}
    if kinds and kinds <= {int, float, bool} and float in kinds:
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    if kinds and not kinds <= {int, float, bool}:
        return pa.array([None if v is None else str(v) for v in values], pa.string())
    return pa.array(values)


def write_results(path: Path, rows: list[Mapping[str, Any]], meta: Mapping[str, Any],
                  axis_columns: tuple[str, ...] = ()) -> Path:
    """Write ``rows`` (missing keys: null) to ``path`` by temporary file and rename."""
    names = _columns(rows, axis_columns)
    table = pa.table({n: _array([r.get(n) for r in rows]) for n in names}) if rows else \
        pa.table({n: pa.array([], pa.string()) for n in (*LEADING, *TRAILING)})
    table = table.replace_schema_metadata({_META_KEY: json.dumps(dict(meta), default=str)})
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_results(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """``(metadata, rows)`` of a results file; nulls read as missing keys.

    Raises
    ------
    ResultsError
        If the file is not a parquet file this package wrote.
    """
    p = Path(path)
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowInvalid) as exc:
        raise ResultsError(f"{p}: not a readable results file ({exc})") from None
    raw = (table.schema.metadata or {}).get(_META_KEY)
    if raw is None:
        raise ResultsError(f"{p}: not a gra-sil campaign results file (no campaign metadata)")
    rows = [{k: v for k, v in row.items() if v is not None} for row in table.to_pylist()]
    return json.loads(raw), rows


def column(rows: Iterable[Mapping[str, Any]], name: str) -> list[Any]:
    """One column of rows (NaN where a row lacks it)."""
    return [row.get(name, math.nan) for row in rows]
