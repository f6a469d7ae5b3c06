"""Stream a run's samples into its HDF5 file chunk by chunk, so memory does not grow with
the duration.

:class:`ResultWriter` writes the layout of :meth:`SimulationResult.save
<spacecoop.sim.result.SimulationResult.save>` (``SimulationResult.load`` reads it back)
with every time series an appendable dataset (``maxshape = (None, ...)``), chunked along
time (:data:`CHUNK_SAMPLES` samples per HDF5 chunk) and gzip-compressed. ``simulate(...,
sink=writer)`` hands it each finished block of samples; the root attributes (config,
status, message, meta) are written by :meth:`ResultWriter.finish`. The file is written
under a temporary name and renamed to its path by ``finish``, so an interrupted run never
leaves a file that passes for a result.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import h5py
import numpy as np

from .result import _FIXED, _GROUPS, FORMAT, FORMAT_VERSION, STATUSES, SimulationResult

__all__ = ["CHUNK_SAMPLES", "ReferenceRows", "ResultWriter"]

#: Samples per HDF5 chunk along time (and the default block size of a streamed run): 4096
#: samples of a (K, 12) dataset are 384 kB uncompressed, within HDF5's recommended 10 kB -
#: 1 MB and large enough for gzip.
CHUNK_SAMPLES = 4096
_GZIP = {"compression": "gzip", "compression_opts": 4}  # as SimulationResult.save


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

    Attributes
    ----------
    samples : int
        Samples written so far.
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
    ) -> None:
        self.path = Path(path)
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

    @staticmethod
    def _create(parent: Any, name: str, tail: tuple[int, ...], unit: str, desc: str) -> None:
        ds = parent.create_dataset(
            name, shape=(0, *tail), maxshape=(None, *tail), dtype=np.float64,
            chunks=(CHUNK_SAMPLES, *tail), **_GZIP,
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
        for name, dpath, *_ in _FIXED:
            _extend(f[dpath], getattr(block, name), k0, k)
        for key in self.shapes["controller"]:
            _extend(f["controller"][key], block.controller[key], k0, k)
        rows = self._reference_rows(k0, k)
        for key in self.shapes["reference"]:
            if key not in self.logged_reference:
                _extend(f["reference"][key], rows[key], k0, k)
        for key, name in self.logged_reference.items():
            _extend(f["reference"][key], block.controller[name], k0, k)
        self.samples = k0 + k

    def finish(self, *, config: str, status: str, message: str, meta: Mapping[str, Any]) -> Path:
        """Write the root attributes, close the file and rename it to :attr:`path`."""
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
        if self._file is None:
            self._open()
        f = self._file
        f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, config=config)
        f.attrs.update(status=status, message=message)
        f.attrs.update({f"meta_{key}": item for key, item in meta.items()})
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


def _extend(ds: Any, data: np.ndarray, k0: int, k: int) -> None:
    ds.resize(k0 + k, axis=0)
    ds[k0 : k0 + k] = data[:k]
