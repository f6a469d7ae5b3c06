"""Stream a run's samples into its HDF5 file chunk by chunk, so memory does not grow with
the duration.

:class:`ResultWriter` writes the layout of :meth:`SimulationResult.save
<spacecoop.sim.result.SimulationResult.save>` (``SimulationResult.load`` reads it back)
with every time series an appendable dataset (``maxshape = (None, ...)``), chunked along
time (:data:`CHUNK_SAMPLES` samples per HDF5 chunk) and compressed (``compression``, as
``SimulationResult.save``). ``simulate(..., sink=writer)`` hands it each finished block of
samples; with ``record_every = N`` only every N-th sample (``k % N == 0``) is stored, while
an ``observe`` callback sees every sample (e.g. to accumulate metrics at the full rate).
The root attributes (config, status, message, meta) are written by
:meth:`ResultWriter.finish`. The file is written
under a temporary name and renamed to its path by ``finish``, so an interrupted run never
leaves a file that passes for a result.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import h5py
import numpy as np

from .result import (
    _FIXED,
    _GROUPS,
    DEFAULT_COMPRESSION,
    FORMAT,
    FORMAT_VERSION,
    STATUSES,
    SimulationResult,
    compression_filter,
)

__all__ = ["CHUNK_SAMPLES", "ReferenceRows", "ResultWriter"]

#: Samples per HDF5 chunk along time (and the default block size of a streamed run): 4096
#: samples of a (K, 12) dataset are 384 kB uncompressed, within HDF5's recommended 10 kB -
#: 1 MB and large enough for the compressors.
CHUNK_SAMPLES = 4096
#: ``observe(block, reference_rows)`` of :class:`ResultWriter`.
Observer = Callable[[SimulationResult, Mapping[str, np.ndarray]], None]


@runtime_checkable
class ReferenceRows(Protocol):
    """Reference signals made block by block (e.g. from a reference planned window by
    window), for :class:`ResultWriter`."""

    @property
    def shapes(self) -> Mapping[str, tuple[int, ...]]:
        """Name -> shape of one sample."""
        ...

    def rows(self, k0: int, k: int) -> Mapping[str, np.ndarray]:
        """Name -> the (k, ...) rows of samples ``k0 .. k0 + k``."""
        ...


class ResultWriter:
    """Append blocks of samples of one run to a new HDF5 result file.

    Parameters
    ----------
    path : path-like
        The result file to create (must not exist).
    n, m : int
        Joints and arms.
    reference : mapping of str to ndarray, or ReferenceRows, optional
        Reference signals of the whole run, shape (K, ...) (a broadcast view costs no
        memory), or an object with ``shapes`` (name -> shape of one sample) and
        ``rows(k0, k)`` (name -> the (k, ...) rows of samples ``k0 .. k0 + k``) that makes
        them block by block: each :meth:`append` writes their rows of the block's samples.
    units : mapping of str to str, optional
        Units of the ``controller/<name>`` and ``reference/<name>`` datasets.
    logged_reference : mapping of str to str, optional
        Reference signals known only as the run goes: ``reference/<key>`` is written from
        each block's controller log ``<name>`` (``{key: name}``), e.g. an internal-force
        reference that the controller turns with the target at every sample.
    block : int, default CHUNK_SAMPLES
        Samples per block that ``simulate(..., sink=...)`` keeps in memory.
    compression : {"lz4", "gzip", "none"}, default "lz4"
        Filter of the time series (:data:`~spacecoop.sim.result.COMPRESSIONS`).
    record_every : int, default 1
        Store only the run samples ``k`` with ``k % record_every == 0`` (every sample by
        default); the file's ``meta_record_every`` says which.
    observe : callable, optional
        ``observe(block, reference_rows)`` with every block at the full rate and the
        reference rows of its samples (name -> (k, ...)), before it is thinned.

    Attributes
    ----------
    samples : int
        Run samples handed to :meth:`append` so far (stored or not).
    stored : int
        Samples stored in the file so far.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        n: int,
        m: int,
        *,
        reference: Mapping[str, np.ndarray] | ReferenceRows | None = None,
        units: Mapping[str, str] | None = None,
        logged_reference: Mapping[str, str] | None = None,
        block: int = CHUNK_SAMPLES,
        compression: str = DEFAULT_COMPRESSION,
        record_every: int = 1,
        observe: Observer | None = None,
    ) -> None:
        self.path = Path(path)
        self._filters = compression_filter(compression)
        self.compression = compression
        if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 1:
            raise ValueError(f"record_every must be a whole number >= 1; got {record_every!r}")
        self.record_every = int(record_every)
        self._observe = observe
        if os.path.lexists(self.path):
            raise FileExistsError(f"{self.path} already exists")
        self.n, self.m = int(n), int(m)
        if isinstance(reference, ReferenceRows):
            self._reference_rows = reference.rows
            shapes = {k: tuple(v) for k, v in reference.shapes.items()}
        else:
            arrays = dict(reference or {})
            self._reference_rows = lambda k0, k: {key: a[k0 : k0 + k] for key, a in arrays.items()}
            shapes = {k: tuple(np.shape(a)[1:]) for k, a in arrays.items()}
        self.shapes: dict[str, dict[str, tuple[int, ...]]] = {
            "controller": {},
            "reference": shapes,
        }
        self.units = dict(units or {})
        self.logged_reference = dict(logged_reference or {})
        clash = sorted(set(self.logged_reference) & set(self.shapes["reference"]))
        if clash:
            raise ValueError(f"reference {clash[0]!r} given both as a signal and from a log")
        self.block = int(block)
        self.samples = 0
        self.stored = 0
        self._tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex}.tmp")
        self._file: Any = None

    def declare(
        self,
        controller_shapes: Mapping[str, tuple[int, ...]],
        units: Mapping[str, str] | None = None,
    ) -> None:
        """Declare the controller logs, shape of one sample each (before the first
        :meth:`append`; ``simulate`` does it)."""
        if self._file is not None:
            raise RuntimeError("declare() after the first append()")
        self.shapes["controller"].update({k: tuple(v) for k, v in controller_shapes.items()})
        for key, name in self.logged_reference.items():
            if name not in self.shapes["controller"]:
                raise ValueError(
                    f"reference/{key} is to come from the controller log {name!r}, which the "
                    f"controller does not write (its logs: {sorted(self.shapes['controller'])})"
                )
            self.shapes["reference"][key] = self.shapes["controller"][name]
        self.units.update(units or {})

    def _open(self) -> None:
        f = h5py.File(self._tmp, "x", track_order=True)
        self._file = f
        dims = {"K": 0, "n": self.n, "m": self.m, "6m": 6 * self.m}
        for _, dpath, shape, unit, description in _FIXED:
            tail = tuple(dims[s] if isinstance(s, str) else s for s in shape[1:])
            self._create(f, dpath, tail, unit, description)
        for group, what in _GROUPS.items():
            g = f.create_group(group, track_order=True)
            for key, tail in self.shapes[group].items():
                unit = self.units.get(f"{group}/{key}", "")
                self._create(g, key, tuple(tail), unit, f"{what} {key}")

    def _create(self, parent: Any, name: str, tail: tuple[int, ...], unit: str, desc: str) -> None:
        ds = parent.create_dataset(
            name, shape=(0, *tail), maxshape=(None, *tail), dtype=np.float64,
            chunks=(CHUNK_SAMPLES, *tail), **self._filters,
        )  # fmt: skip
        ds.attrs["units"] = unit
        ds.attrs["description"] = desc

    def append(self, block: SimulationResult) -> None:
        """Append the samples of ``block`` (a result of k samples), and the k matching rows
        of the reference signals."""
        if self._file is None:
            self._open()
        f, k = self._file, block.n_samples
        if k == 0:
            return
        k0 = self.samples
        rows = dict(self._reference_rows(k0, k))
        for key, name in self.logged_reference.items():
            rows[key] = block.controller[name]
        if self._observe is not None:
            self._observe(block, rows)
        self.samples = k0 + k
        pick: Any = slice(None)
        if self.record_every > 1:  # the run samples k0 .. k0 + k with k % N == 0
            pick = slice(-k0 % self.record_every, k, self.record_every)
        s0 = self.stored
        for name, dpath, *_ in _FIXED:
            _extend(f[dpath], getattr(block, name)[:k][pick], s0)
        for key in self.shapes["controller"]:
            _extend(f["controller"][key], block.controller[key][:k][pick], s0)
        for key in self.shapes["reference"]:
            _extend(f["reference"][key], rows[key][:k][pick], s0)
        self.stored = s0 + len(range(k)[pick])

    def finish(self, *, config: str, status: str, message: str, meta: Mapping[str, Any]) -> Path:
        """Write the root attributes, close the file and rename it to :attr:`path`."""
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
        if self._file is None:
            self._open()
        f = self._file
        f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, config=config)
        f.attrs.update(status=status, message=message, compression=self.compression)
        f.attrs.update({f"meta_{key}": item for key, item in meta.items()})
        if self.record_every > 1:
            f.attrs["meta_record_every"] = self.record_every
        self.close()
        if os.path.lexists(self.path):
            raise FileExistsError(f"{self.path} already exists")
        os.replace(self._tmp, self.path)
        return self.path

    def close(self) -> None:
        """Close the file (kept under its temporary name until :meth:`finish`)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def discard(self) -> None:
        """Close and delete the unfinished file."""
        try:
            self.close()
        finally:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:  # an unfinished file is discarded
        if self._tmp.exists() or self._file is not None:
            self.discard()


def _extend(ds: Any, data: np.ndarray, k0: int) -> None:
    """Write the rows ``data`` from row ``k0`` on."""
    k = data.shape[0]
    if k:
        ds.resize(k0 + k, axis=0)
        ds[k0 : k0 + k] = data
