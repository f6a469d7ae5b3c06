"""The result of a simulation run and its HDF5 file format.

One run is one HDF5 file (:meth:`SimulationResult.save`): root attributes ``format`` =
``"spacecoop-result"``, ``format_version`` = 1, ``config`` (TOML), ``status``, ``message`` and
``meta_<key>``; datasets ``t``, ``base/{position,quaternion,twist}``, ``joints/{q,qd,tau}``,
``target/{position,quaternion,twist}``, ``ee/wrench``, ``force/internal``,
``invariants/{momentum,loop_closure}``, ``reference/<name>`` and ``controller/<name>``, each
with string attributes ``units`` (:data:`UNITS` for the fixed ones) and ``description``.
Arrays of more than 1000 elements are compressed with the filter named by
:data:`COMPRESSIONS` (default ``"lz4"``: Blosc's LZ4 with byte shuffle, HDF5 filter 32001,
which h5py reads once :mod:`hdf5plugin` is imported; ``"gzip"`` is readable by any HDF5
build). The file's root attribute ``compression`` names the one used.
"""

from __future__ import annotations

import contextlib
import dataclasses
import operator
import os
import tomllib
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import hdf5plugin
import numpy as np
from numpy.typing import NDArray

__all__ = ["COMPRESSIONS", "FORMAT", "FORMAT_VERSION", "STATUSES", "UNITS", "SimulationResult",
           "compression_filter", "read_chunks"]  # fmt: skip

FORMAT = "spacecoop-result"
FORMAT_VERSION = 1
STATUSES = ("ok", "diverged", "failed")
_COMPRESS_ABOVE = 1000  # arrays with more elements than this are compressed
#: Filters of the time series by name, measured on a 10-s TDE + tsismc run (1720 bytes of
#: float64 per sample, 2 cores; ``benchmarks/bench_result.py``): ``"lz4"`` (Blosc LZ4, level
#: 5, byte shuffle) writes in ~1/15 of gzip-4's time at ~0.92 of its size; ``"gzip"``
#: (shuffle + deflate level 1) is the portable choice, ~10x slower to write than lz4 and
#: ~0.9 of its size; ``"none"`` writes fastest and is ~1.6x lz4's size. The mantissas of
#: float64 signals are mostly noise, so no lossless filter gets far below ~1.2 kB/sample.
COMPRESSIONS = ("lz4", "gzip", "none")
DEFAULT_COMPRESSION = "lz4"
_EXISTS = "{} already exists; pass overwrite=True to replace it"
_CSV_FIELDS = ("t", "base_position", "base_quaternion", "q", "qd", "tau", "target_position",
               "target_quaternion", "internal_force")  # fmt: skip

# field, HDF5 dataset path, shape (symbols K, n, m, "6m"), unit, description
_FIXED: tuple[tuple[str, str, tuple[str | int, ...], str, str], ...] = (
    ("t", "t", ("K",), "s", "sample times"),
    ("base_position", "base/position", ("K", 3), "m", "base frame origin"),
    ("base_quaternion", "base/quaternion", ("K", 4), "1", "base attitude quaternion (w, x, y, z)"),
    ("base_twist", "base/twist", ("K", 6), "m/s, rad/s", "base [v of frame origin; w]"),
    ("q", "joints/q", ("K", "n"), "rad", "joint angles, arm 1 first, base to tip"),
    ("qd", "joints/qd", ("K", "n"), "rad/s", "joint rates"),
    ("tau", "joints/tau", ("K", "n"), "N m", "joint torques applied over [t_k, t_k + h)"),
    ("target_position", "target/position", ("K", 3), "m", "target frame origin"),
    ("target_quaternion", "target/quaternion", ("K", 4), "1", "target quaternion (w, x, y, z)"),
    ("target_twist", "target/twist", ("K", 6), "m/s, rad/s", "target [v of frame origin; w]"),
    ("ee_wrench", "ee/wrench", ("K", "m", 6), "N, N m",
     "wrench [f; moment about the ee origin] each end effector applies to the target"),
    ("internal_force", "force/internal", ("K", "6m"), "N, N m",
     "internal component of the stacked end-effector wrenches (Eq. 17-19)"),
    ("momentum", "invariants/momentum", ("K", 6), "kg m/s, kg m^2/s",
     "[linear; angular about the inertial origin] momentum of base, links and target"),
    ("loop_closure", "invariants/loop_closure", ("K",), "m", "largest grasp position error"),
)  # fmt: skip
#: Units of the fixed datasets, by HDF5 dataset path.
UNITS: dict[str, str] = {path: unit for _, path, _, unit, _ in _FIXED}
_GROUPS = {"reference": "reference signal", "controller": "controller internal"}
_ASSIGNABLE = ("units", "config", "status", "message", "meta")
_DIMS = "K from t, n from q, m from ee_wrench"


@dataclasses.dataclass(eq=False, repr=False)
class SimulationResult:
    """Time series of one simulation run, sampled at the control period.

    K samples, n joints in total, m arms. Frozen-ish: the arrays and the ``reference`` and
    ``controller`` dicts cannot be rebound, but the arrays are neither copied nor made
    read-only, so the simulation loop fills them in place (see :meth:`allocate`). ``units``,
    ``config``, ``status``, ``message`` and ``meta`` may be assigned (and are then validated).
    Construction raises ValueError naming the field if shapes are inconsistent (TypeError for
    a wrong type; the fixed arrays must be float64 ndarrays). Vectors are in the inertial frame.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times [s].
    base_position, base_quaternion : ndarray, shape (K, 3) and (K, 4)
        Base frame origin [m] and attitude as a unit quaternion (w, x, y, z) [1].
    base_twist : ndarray, shape (K, 6)
        [velocity of the base frame origin (m/s); angular velocity (rad/s)].
    q, qd, tau : ndarray, shape (K, n)
        Joint angles [rad], rates [rad/s] and torques [N m] (the torque applied over
        [t_k, t_k + h)); arm 1's joints first, each arm base to tip.
    target_position, target_quaternion : ndarray, shape (K, 3) and (K, 4)
        Target frame origin [m] and attitude as a unit quaternion (w, x, y, z) [1].
    target_twist : ndarray, shape (K, 6)
        [velocity of the target frame origin (m/s); angular velocity (rad/s)].
    ee_wrench : ndarray, shape (K, m, 6)
        Wrench each end effector applies to the target: [force (N); moment about its origin].
    internal_force : ndarray, shape (K, 6m)
        Internal component (Eq. 17-19) of the stacked end-effector wrenches [N, N m].
    momentum : ndarray, shape (K, 6)
        Of base + links + target: [linear (kg m/s); angular about the origin (kg m^2/s)].
    loop_closure : ndarray, shape (K,)
        Largest grasp position error [m].
    reference : dict of str to ndarray, shape (K, ...)
        Optional reference signals, e.g. ``"target_position"``, ``"q"``, ``"internal_force"``.
    controller : dict of str to ndarray, shape (K, ...)
        Controller internals, e.g. ``"s"`` (K, n), ``"r"`` (K, n, p), ``"tau_p"``.
    units : dict of str to str
        Units of ``reference``/``controller`` entries keyed by dataset path (``"reference/q"``,
        ``"controller/s"``), non-empty (``"1"`` if dimensionless); entries without one are
        saved with units ``""``. The fixed fields have their units in :data:`UNITS`.
    config : str
        The fully resolved run configuration as TOML text.
    status : {"ok", "diverged", "failed"}
        How the run ended.
    message : str
        Why the run stopped; empty if ``status == "ok"``.
    meta : dict of str to str, int or float
        Free metadata: software version, wall time [s], case name, ...
    """

    t: NDArray[np.float64]
    base_position: NDArray[np.float64]
    base_quaternion: NDArray[np.float64]
    base_twist: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    tau: NDArray[np.float64]
    target_position: NDArray[np.float64]
    target_quaternion: NDArray[np.float64]
    target_twist: NDArray[np.float64]
    ee_wrench: NDArray[np.float64]
    internal_force: NDArray[np.float64]
    momentum: NDArray[np.float64]
    loop_closure: NDArray[np.float64]
    reference: dict[str, NDArray[Any]] = dataclasses.field(default_factory=dict)
    controller: dict[str, NDArray[Any]] = dataclasses.field(default_factory=dict)
    units: dict[str, str] = dataclasses.field(default_factory=dict)
    config: str = ""
    status: str = "ok"
    message: str = ""
    meta: dict[str, str | float | int] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def __setattr__(self, name: str, value: Any) -> None:
        if "meta" not in self.__dict__:  # during __init__ (meta is the last field)
            return object.__setattr__(self, name, value)
        if name not in _ASSIGNABLE:
            raise AttributeError(f"{name} cannot be assigned (the arrays are filled in place)")
        old = self.__dict__[name]
        object.__setattr__(self, name, value)
        try:
            self.validate()
        except (TypeError, ValueError):
            object.__setattr__(self, name, old)
            raise

    def validate(self) -> None:
        """Check shapes and types (run on construction and before saving); see the class."""
        dims: dict[str, int] = {}
        for name, _, shape, _, _ in _FIXED:
            a = _check_array(name, getattr(self, name), float64=True)
            spec = str(shape).replace("'", "")
            if a.ndim != len(shape):
                raise ValueError(f"{name} must have shape {spec}, got {a.shape}")
            for sym, size in zip(shape, a.shape, strict=True):
                if sym in ("K", "n", "m"):
                    dims.setdefault(str(sym), size)
            want = tuple(6 * dims["m"] if s == "6m" else dims[s] if isinstance(s, str) else s
                         for s in shape)  # fmt: skip
            if a.shape != want:
                raise ValueError(f"{name} has shape {a.shape}, expected {spec} = {want} ({_DIMS})")
        paths = set()
        for group in _GROUPS:
            entries = getattr(self, group)
            if not isinstance(entries, dict):
                raise TypeError(f"{group} must be a dict, got {type(entries).__name__}")
            for key, value in entries.items():
                if not isinstance(key, str) or key in ("", ".", "..") or "/" in key:
                    raise ValueError(f"{group} key {key!r} is not a valid dataset name")
                a = _check_array(f"{group}[{key!r}]", value, float64=False)
                if a.ndim == 0 or a.shape[0] != dims["K"]:
                    raise ValueError(f"{group}[{key!r}] has shape {a.shape}, expected (K, ...)")
                paths.add(f"{group}/{key}")
        for key, unit in self.units.items():
            if key not in paths:
                raise ValueError(f"units key {key!r} is not reference/<name> or controller/<name>")
            if not isinstance(unit, str) or not unit:
                raise ValueError(f"units[{key!r}] must be a non-empty string, got {unit!r}")
        if not isinstance(self.message, str):
            raise TypeError(f"message must be a str, got {type(self.message).__name__}")
        try:
            tomllib.loads(self.config)  # TypeError unless a str
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"config is not valid TOML: {exc}") from None
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")
        for key, item in self.meta.items():
            if not (isinstance(key, str) and key and isinstance(item, str | int | float)):
                raise TypeError(f"meta[{key!r}] = {item!r}: need a non-empty str key and a "
                                "str, int or float value")  # fmt: skip

    def __repr__(self) -> str:
        sizes = f"K={self.n_samples}, n={self.n_joints}, m={self.n_arms}"
        return f"SimulationResult({sizes}, duration={self.duration:g} s, status={self.status!r})"

    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        """Total number of joints n."""
        return int(self.q.shape[1])

    @property
    def n_arms(self) -> int:
        """Number of arms m."""
        return int(self.ee_wrench.shape[1])

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` [s]; 0 for fewer than two samples."""
        return float(self.t[-1] - self.t[0]) if self.n_samples > 1 else 0.0

    @classmethod
    def allocate(
        cls,
        K: int,
        n: int,
        m: int,
        controller_shapes: Mapping[str, tuple[int, ...]] | None = None,
        reference_shapes: Mapping[str, tuple[int, ...]] | None = None,
        **fields: Any,
    ) -> SimulationResult:
        """A result of zero-filled float64 arrays, for the simulation loop to fill in place.

        Parameters
        ----------
        K, n, m : int
            Number of samples, joints and arms.
        controller_shapes, reference_shapes : mapping of str to tuple of int, optional
            Shape of one sample of each entry: ``{"s": (n,), "r": (n, p), "x": ()}`` allocates
            (K, n), (K, n, p) and (K,).
        **fields
            Other fields by name (``units``, ``config``, ``status``, ``message``, ``meta``).
        """
        dims = {"K": operator.index(K), "n": operator.index(n), "m": operator.index(m)}
        dims["6m"] = 6 * dims["m"]
        arrays: dict[str, Any] = {
            name: np.zeros(tuple(dims[s] if isinstance(s, str) else s for s in shape))
            for name, _, shape, _, _ in _FIXED
        }
        ctl = {k: np.zeros((dims["K"], *s)) for k, s in (controller_shapes or {}).items()}
        ref = {k: np.zeros((dims["K"], *s)) for k, s in (reference_shapes or {}).items()}
        return cls(**arrays, reference=ref, controller=ctl, **fields)

    def truncated(self, k: int) -> SimulationResult:
        """The first ``k`` samples (0 <= k <= K) as copies, e.g. a diverged run's good part."""
        k = operator.index(k)
        if not 0 <= k <= self.n_samples:
            raise ValueError(f"k = {k} is outside [0, {self.n_samples}]")
        new: dict[str, Any] = {name: getattr(self, name)[:k].copy() for name, *_ in _FIXED}
        for group in _GROUPS:
            new[group] = {key: a[:k].copy() for key, a in getattr(self, group).items()}
        return dataclasses.replace(self, **new, units=dict(self.units), meta=dict(self.meta))

    def config_dict(self) -> dict[str, Any]:
        """``config`` parsed with :mod:`tomllib`."""
        return tomllib.loads(self.config)

    def save(
        self,
        path: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        compression: str = DEFAULT_COMPRESSION,
    ) -> Path:
        """Write the result to one HDF5 file (layout in the module docstring).

        The file is written under a temporary name in the same folder and renamed into place,
        so an interrupted save never leaves a partial file under ``path``.

        Parameters
        ----------
        path : str or path-like
            Destination file; returned as a :class:`pathlib.Path`.
        overwrite : bool, default False
            Replace an existing file; otherwise raise FileExistsError and leave it untouched.
        compression : {"lz4", "gzip", "none"}, default "lz4"
            Filter of the arrays of more than 1000 elements (:data:`COMPRESSIONS`).
        """
        self.validate()
        filters = compression_filter(compression)

        def write(tmp: Path) -> None:
            with h5py.File(tmp, "x", track_order=True) as f:
                f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, config=self.config)
                f.attrs.update(status=self.status, message=self.message, compression=compression)
                f.attrs.update({f"meta_{key}": item for key, item in self.meta.items()})
                for name, dpath, _, unit, description in _FIXED:
                    _write_dataset(f, dpath, getattr(self, name), unit, description, filters)
                for group, what in _GROUPS.items():
                    g = f.create_group(group, track_order=True)
                    for key, a in getattr(self, group).items():
                        unit = self.units.get(f"{group}/{key}", "")
                        _write_dataset(g, key, a, unit, f"{what} {key}", filters)

        return _atomic_write(Path(path), write, overwrite)

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, max_samples: int | None = None
    ) -> SimulationResult:
        """Read a file written by :meth:`save` or a :class:`~.recorder.ResultWriter` (an exact
        round trip).

        Parameters
        ----------
        path : path-like
        max_samples : int, optional
            Read at most about this many samples: every ``ceil(K / max_samples)``-th one
            (first included), for figures of a long run in bounded memory. The result then
            has ``meta["loaded_every"]`` set to that stride; without it (or when K fits)
            every sample is read.

        Raises
        ------
        ValueError
            The file's ``format`` attribute is not ``"spacecoop-result"``, its
            ``format_version`` is not 1 or a dataset is missing.
        """
        path = Path(path)
        with _open_result(path) as f:
            fields: dict[str, Any] = {"units": {}}
            K = int(f["t"].shape[0])
            every = 1
            if max_samples is not None:
                bad = isinstance(max_samples, bool) or int(max_samples) != max_samples
                if bad or max_samples < 1:
                    raise ValueError(
                        f"max_samples must be a whole number >= 1; got {max_samples!r}"
                    )
                every = max(1, -(-K // int(max_samples)))
            pick: Any = () if every == 1 else slice(None, None, every)
            for name, dpath, *_ in _FIXED:
                fields[name] = f[dpath][pick]
            for group in _GROUPS:
                fields[group] = {}
                for key, ds in f.get(group, {}).items():
                    fields[group][key] = ds[pick]
                    if unit := _attr(ds.attrs.get("units", "")):
                        fields["units"][f"{group}/{key}"] = unit
            for name in ("config", "status", "message"):
                fields[name] = _attr(f.attrs.get(name, ""))
            meta = {k[5:]: _attr(v) for k, v in f.attrs.items() if k.startswith("meta_")}
            if every > 1:
                meta["loaded_every"] = every
            return cls(**fields, meta=meta)

    def to_csv(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the main time series as CSV, one row per sample, floats written exactly.

        Header: ``t [s]``, ``base_x [m]``.., ``base_qw [1]``.., ``q1 [rad]``.., ``qd1 [rad/s]``..,
        ``tau1 [N m]``.., ``target_x [m]``.., ``target_qw [1]``.. and per arm ``fint1_x [N]``..,
        ``mint1_x [N m]``... Same overwrite rule and atomic write as :meth:`save`.
        """
        pose = [f"{{0}}_{c} [m]" for c in "xyz"] + [f"{{0}}_q{c} [1]" for c in "wxyz"]
        joint = (("q", "rad"), ("qd", "rad/s"), ("tau", "N m"))
        names = ["t [s]", *(c.format("base") for c in pose)]
        names += [f"{s}{i} [{u}]" for s, u in joint for i in range(1, self.n_joints + 1)]
        names += [c.format("target") for c in pose]
        names += [f"{fm}int{arm}_{c} [{u}]" for arm in range(1, self.n_arms + 1)
                  for fm, u in (("f", "N"), ("m", "N m")) for c in "xyz"]  # fmt: skip
        data = np.column_stack([getattr(self, name) for name in _CSV_FIELDS])

        def write(tmp: Path) -> None:
            with tmp.open("x", encoding="utf-8", newline="") as fh:
                fh.write(",".join(names) + "\n")
                for row in data.tolist():
                    fh.write(",".join(map(repr, row)) + "\n")

        return _atomic_write(Path(path), write, overwrite)


@contextlib.contextmanager
def _open_result(path: Path) -> Iterator[Any]:
    """A result file open for reading, its format and fixed datasets checked."""
    with h5py.File(path, "r") as f:
        fmt = _attr(f.attrs.get("format", ""))
        version = _attr(f.attrs.get("format_version", -1))
        if fmt != FORMAT or version != FORMAT_VERSION:
            raise ValueError(f"{path} is not a {FORMAT} file, version {FORMAT_VERSION} "
                             f"(format {fmt!r}, format_version {version!r})")  # fmt: skip
        for _, dpath, *_ in _FIXED:
            if not isinstance(f.get(dpath), h5py.Dataset):
                raise ValueError(f"{path} has no dataset {dpath!r}")
        yield f


#: Samples per chunk of :func:`read_chunks` (65536 samples of a (K, 12) dataset are 6 MB).
READ_CHUNK = 65536


def read_chunks(
    path: str | os.PathLike[str], datasets: Sequence[str], chunk: int = READ_CHUNK
) -> Iterator[dict[str, NDArray[Any]]]:
    """The datasets ``datasets`` (HDF5 paths, e.g. ``"target/position"``,
    ``"reference/q"``) of a result file, ``chunk`` samples at a time, in time order: a long
    run's metrics in bounded memory. Yields nothing for a file with no samples.

    Raises ValueError as :meth:`SimulationResult.load`, or naming a missing dataset.
    """
    path = Path(path)
    with _open_result(path) as f:
        for dpath in datasets:
            if not isinstance(f.get(dpath), h5py.Dataset):
                raise ValueError(f"{path} has no dataset {dpath!r}")
        K = int(f["t"].shape[0])
        for k0 in range(0, K, int(chunk)):
            yield {dpath: f[dpath][k0 : k0 + int(chunk)] for dpath in datasets}


def _check_array(label: str, a: Any, *, float64: bool) -> NDArray[Any]:
    if not isinstance(a, np.ndarray):
        raise TypeError(f"{label} must be a numpy array, got {type(a).__name__}")
    want = "float64" if float64 else "bool, integer or float"
    if (a.dtype != np.float64) if float64 else (a.dtype.kind not in "biuf"):
        raise TypeError(f"{label} must have dtype {want}, got {a.dtype}")
    return a


def compression_filter(name: str) -> dict[str, Any]:
    """The h5py ``create_dataset`` keywords of the filter ``name`` (:data:`COMPRESSIONS`).

    Raises ValueError naming the allowed values for any other name.
    """
    if name == "lz4":
        return dict(hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))
    if name == "gzip":
        return {"compression": "gzip", "compression_opts": 1, "shuffle": True}
    if name == "none":
        return {}
    raise ValueError(f"compression must be one of {', '.join(COMPRESSIONS)}; got {name!r}")


def _write_dataset(
    parent: Any, name: str, a: NDArray[Any], unit: str, description: str, filters: dict[str, Any]
) -> None:
    ds = parent.create_dataset(name, data=a, **(filters if a.size > _COMPRESS_ABOVE else {}))
    ds.attrs["units"] = unit
    ds.attrs["description"] = description


def _attr(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _atomic_write(path: Path, write: Callable[[Path], None], overwrite: bool) -> Path:
    """Run ``write`` on a temporary file next to ``path``, then move it to ``path``."""
    if not overwrite and os.path.lexists(path):
        raise FileExistsError(_EXISTS.format(path))
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        write(tmp)
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # atomic and never replaces a file created meanwhile
            except FileExistsError:
                raise FileExistsError(_EXISTS.format(path)) from None
            except OSError:  # no hard links on this file system
                if os.path.lexists(path):
                    raise FileExistsError(_EXISTS.format(path)) from None
                os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
