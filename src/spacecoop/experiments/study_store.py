"""``runs.parquet``: a study's results, one row per run, appended as runs finish.

The store is a parquet dataset folder: every append writes one new part file
``part-<number>.parquet`` under a hidden temporary name and renames it into place, so a part
is either complete or absent whatever interrupts the study (Ctrl-C, a killed client, a full
disk); finished rows are never rewritten. Readers (``pyarrow.dataset``, pandas, polars,
DuckDB) open the folder as one table; :func:`read_runs` does it with pyarrow alone.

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
_PART = re.compile(r"part-(\d+)\.parquet")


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


def _parts(folder: Path) -> list[Path]:
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _PART.fullmatch(p.name))]
    return [p for _, p in sorted(found)]


class RunStore:
    """Append-only store of run rows in the dataset folder ``path`` (created on first use)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if os.path.lexists(self.path) and not self.path.is_dir():
            raise FileExistsError(f"{self.path} exists and is not a parquet dataset folder")
        parts = _parts(self.path)
        self._next = int(_PART.fullmatch(parts[-1].name).group(1)) + 1 if parts else 0  # type: ignore[union-attr]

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
        tmp = self.path / f".{final.name}.tmp-{os.getpid()}"
        pq.write_table(table, tmp)
        with open(tmp, "rb") as fh:  # the part must be on disk before it becomes visible
            os.fsync(fh.fileno())
        os.rename(tmp, final)
        return final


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
