"""``runs.parquet``: a study's results, one row per run, appended as runs finish.

The store is a parquet dataset folder: every append writes one new part file
``part-<number>.parquet`` under a hidden temporary name and renames it into place, so a part
is either complete or absent whatever interrupts the study (Ctrl-C, a killed client, a full
disk). :meth:`RunStore.compact` merges the parts into one ``part-<first>-to-<last>.parquet``
(written the same way) and only then removes the parts it covers; :func:`read_runs` skips
any part a merged file covers, so a crash between the two steps neither loses nor doubles a
row. Readers (``pyarrow.dataset``, pandas, polars, DuckDB) open the folder as one table.

A row is keyed by ``(seed, index, method)``; :meth:`RunStore.keys` tells a resumed study
what is already done.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

__all__ = ["KEY_COLUMNS", "RunStore", "read_runs"]

#: Columns that identify a run.
KEY_COLUMNS = ("seed", "index", "method")
_PART = re.compile(r"part-(\d+)(?:-to-(\d+))?\.parquet")


def read_runs(path: str | os.PathLike[str]) -> pa.Table:
    """Every row of the dataset folder ``path`` (an empty table if it holds no part).

    Parts written by different versions may have different columns: the union is taken,
    missing cells are null.
    """
    parts = _parts(Path(path))
    if not parts:
        return pa.table({})
    tables = [pq.read_table(p) for p in parts]
    return pa.concat_tables(tables, promote_options="permissive")


def _span(path: Path) -> tuple[int, int]:
    m = _PART.fullmatch(path.name)
    assert m is not None
    first = int(m.group(1))
    return first, int(m.group(2)) if m.group(2) else first


def _all_parts(folder: Path) -> list[Path]:
    if not folder.is_dir():
        return []
    return sorted((p for p in folder.iterdir() if _PART.fullmatch(p.name)), key=_span)


def _parts(folder: Path) -> list[Path]:
    """The parts to read: every part file not covered by a merged file's span."""
    found = _all_parts(folder)
    spans = [_span(p) for p in found]
    keep = []
    for p, (a, b) in zip(found, spans, strict=True):
        covered = any(c <= a and b <= d and (c, d) != (a, b) for c, d in spans)
        if not covered:
            keep.append(p)
    return keep


class RunStore:
    """Append-only store of run rows in the dataset folder ``path`` (created on first use)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if os.path.lexists(self.path) and not self.path.is_dir():
            raise FileExistsError(f"{self.path} exists and is not a parquet dataset folder")
        self._next = max((_span(p)[1] for p in _all_parts(self.path)), default=-1) + 1

    def keys(self) -> set[tuple[int, int, str]]:
        """``(seed, index, method)`` of every stored row."""
        table = read_runs(self.path)
        if table.num_rows == 0:
            return set()
        cols = [table.column(c).to_pylist() for c in KEY_COLUMNS]
        return {(int(s), int(i), str(m)) for s, i, m in zip(*cols, strict=True)}

    def append(self, rows: Sequence[Mapping[str, Any]]) -> Path | None:
        """Write ``rows`` as one new part file (atomically); None if there are no rows."""
        if not rows:
            return None
        self.path.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist([dict(r) for r in rows], schema=_schema(rows))
        while True:  # another writer of the same folder may have taken the number
            final = self.path / f"part-{self._next:06d}.parquet"
            self._next += 1
            if not os.path.lexists(final):
                break
        self._write(table, final)
        return final

    def compact(self) -> Path | None:
        """Merge every part into one file, then remove the merged parts (module docstring).

        Returns the merged file, or None if there was at most one part.
        """
        parts = _parts(self.path)
        if len(parts) <= 1:
            return None
        table = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="permissive")
        first, last = _span(parts[0])[0], max(_span(p)[1] for p in parts)
        final = self.path / f"part-{first:06d}-to-{last:06d}.parquet"
        self._write(table, final)
        for p in _all_parts(self.path):
            if p != final and first <= _span(p)[0] and _span(p)[1] <= last:
                p.unlink()
        return final

    def _write(self, table: pa.Table, final: Path) -> None:
        tmp = self.path / f".{final.name}.tmp-{os.getpid()}"
        pq.write_table(table, tmp)
        with open(tmp, "rb") as fh:  # the part must be on disk before it becomes visible
            os.fsync(fh.fileno())
        os.rename(tmp, final)


def _schema(rows: Iterable[Mapping[str, Any]]) -> pa.Schema:
    """Column types from every row (first seen order): ints stay int64 unless a float shows
    up, missing cells are null."""
    kinds: dict[str, set[type]] = {}
    for row in rows:
        for k, v in row.items():
            kinds.setdefault(k, set())
            if v is not None:
                kinds[k].add(type(v))
    fields = []
    for k, ts in kinds.items():
        if not ts:
            typ = pa.null()
        elif ts <= {bool}:
            typ = pa.bool_()
        elif ts <= {int}:
            typ = pa.int64()
        elif ts <= {int, float}:
            typ = pa.float64()
        else:
            typ = pa.string()
        fields.append(pa.field(k, typ))
    return pa.schema(fields)
