"""Tracking and force metrics of Section 4 (Eq. 51, Tables 4-11, Figures 9 and 12).

All functions take a :class:`~spacecoop.sim.result.SimulationResult` (or plain arrays) and
return plain numpy arrays; nothing here runs a simulation.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...sim.result import READ_CHUNK, SimulationResult, read_chunks
from ..paper.values import AXES

__all__ = [
    "METRIC_COLUMNS",
    "PoseErrorSums",
    "chattering_index",
    "fft_amplitude",
    "file_metrics_rows",
    "internal_force_errors",
    "metrics_rows",
    "pose_errors",
    "quaternion_error_rotvec",
    "summary",
    "write_metrics_csv",
]

#: Columns of a metrics row: those of the packaged ``reported_errors.csv`` minus ``table``.
METRIC_COLUMNS = ("case", "stat", "method", "friction", *AXES)
_FloatArray = NDArray[np.float64]


def _quat_mul(a: _FloatArray, b: _FloatArray) -> _FloatArray:
    """Hamilton product of (K, 4) scalar-first quaternions, row by row."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quaternion_error_rotvec(q_d: ArrayLike, q: ArrayLike) -> _FloatArray:
    """Rotation vector (axis * angle, inertial frame) of ``R_d R^T``, row by row.

    Parameters
    ----------
    q_d, q : array_like, shape (K, 4)
        Desired and actual attitude as quaternions (w, x, y, z); normalised here.

    Returns
    -------
    ndarray, shape (K, 3)
        ``log(R_d R^T)`` as a vector, angle in [0, pi]. Computed from the error quaternion
        ``q_d * conj(q)`` (whose rotation matrix is ``R_d R^T``) as ``2 atan2(|v|, w) v/|v|``
        with ``w >= 0``, which stays accurate at small angles where the matrix form
        ``acos((tr - 1)/2)`` loses half the digits.
    """
    qd_ = np.asarray(q_d, dtype=np.float64).reshape(-1, 4)
    qa = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    qd_ = qd_ / np.linalg.norm(qd_, axis=1, keepdims=True)
    qa = qa / np.linalg.norm(qa, axis=1, keepdims=True)
    conj = qa * np.array([1.0, -1.0, -1.0, -1.0])
    e = _quat_mul(qd_, conj)
    e = np.where(e[:, :1] < 0.0, -e, e)  # q and -q are the same rotation: take the short way
    w, v = e[:, 0], e[:, 1:]
    s = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(s, w)
    # angle / s -> 2 as s -> 0 (w -> 1); the guard only avoids 0/0 at exactly zero rotation
    scale = np.where(s > 1e-300, angle / np.where(s > 1e-300, s, 1.0), 2.0)
    return v * scale[:, None]


def _reference(result: SimulationResult, key: str, width: int) -> _FloatArray:
    ref = result.reference.get(key)
    if ref is None:
        raise ValueError(
            f"result.reference has no {key!r} entry (have {sorted(result.reference)}); "
            "pose errors (Eq. 51) need the desired target pose"
        )
    ref = np.asarray(ref, dtype=np.float64)
    if ref.shape != (result.n_samples, width):
        raise ValueError(f"reference[{key!r}] has shape {ref.shape}, expected (K, {width})")
    return ref


def pose_errors(result: SimulationResult) -> _FloatArray:
    """Target pose tracking error per sample, the ``e`` of Eq. 51.

    Position: ``e = x_d - x`` (reference minus actual, like the paper's ``e = theta_d -
    theta``), inertial frame. Attitude: the rotation vector (axis * angle, inertial frame)
    of ``R_d R^T``, i.e. the matrix logarithm of the attitude error, angle in [0, pi]; for
    small errors it equals the vee of the skew part ``(R_d R^T - R R_d^T)/2``.

    Parameters
    ----------
    result : SimulationResult
        Needs ``reference["target_position"]`` (K, 3) and ``reference["target_quaternion"]``
        (K, 4, w x y z); ValueError otherwise.

    Returns
    -------
    ndarray, shape (K, 6)
        Columns x, y, z [m], rx, ry, rz [rad].
    """
    p_d = _reference(result, "target_position", 3)
    q_d = _reference(result, "target_quaternion", 4)
    return _pose_errors(p_d, q_d, result.target_position, result.target_quaternion)


def _pose_errors(p_d: _FloatArray, q_d: _FloatArray, p: _FloatArray, q: _FloatArray) -> _FloatArray:
    e = np.empty((p.shape[0], 6))
    e[:, :3] = p_d - p
    e[:, 3:] = quaternion_error_rotvec(q_d, q)
    return e


def summary(errors: ArrayLike) -> dict[str, _FloatArray]:
    """Eq. 51 over all samples: ``"mean"`` (signed, 51a) and ``"rms"`` (51b) per column.

    Parameters
    ----------
    errors : array_like, shape (K, c)
        E.g. :func:`pose_errors`. K = 0 gives NaN.
    """
    e = np.asarray(errors, dtype=np.float64)
    if e.ndim != 2:
        raise ValueError(f"errors must have shape (K, c), got {e.shape}")
    if e.shape[0] == 0:
        nan = np.full(e.shape[1], np.nan)
        return {"mean": nan, "rms": nan.copy()}
    return {"mean": e.mean(axis=0), "rms": np.sqrt(np.mean(e * e, axis=0))}


def metrics_rows(
    result: SimulationResult, *, case: str, method: str, friction: str
) -> list[dict[str, Any]]:
    """The two rows (``stat`` = "mean", "rms") of Tables 4-11 for one run.

    Parameters
    ----------
    result : SimulationResult
        A run with its reference signals.
    case, method, friction : str
        The labels of the rows.

    Returns
    -------
    list of dict
        Each with exactly the keys :data:`METRIC_COLUMNS` (``case, stat, method, friction,
        x, y, z, rx, ry, rz``); the axis values are floats, the mean signed (Eq. 51a).
    """
    return _rows(summary(pose_errors(result)), case, method, friction)


def _rows(
    stats: dict[str, _FloatArray], case: str, method: str, friction: str
) -> list[dict[str, Any]]:
    rows = []
    for stat in ("mean", "rms"):
        row: dict[str, Any] = {"case": case, "stat": stat, "method": method, "friction": friction}
        row.update({axis: float(v) for axis, v in zip(AXES, stats[stat], strict=True)})
        rows.append(row)
    return rows


_POSE_DATASETS = ("reference/target_position", "reference/target_quaternion",
                  "target/position", "target/quaternion")  # fmt: skip


class PoseErrorSums:
    """Eq. 51's sums over the samples of a run handed over block by block (a streamed run
    at the full rate, or a result file read in chunks), in bounded memory.

    Rows are held until ``chunk`` of them are there, then reduced together: the sums are
    those of :func:`file_metrics_rows` over the same samples, whatever the block sizes,
    bit for bit (the same arrays reduced the same way).
    """

    def __init__(self, chunk: int = READ_CHUNK) -> None:
        self.chunk = int(chunk)
        self.total = np.zeros(6)
        self.squares = np.zeros(6)
        self.count = 0
        self._held: list[tuple[_FloatArray, ...]] = []
        self._rows = 0

    def add(self, p_d: ArrayLike, q_d: ArrayLike, p: ArrayLike, q: ArrayLike) -> None:
        """Samples of the desired and actual target position (k, 3) and quaternion (k, 4)."""
        arrays = [np.asarray(a, dtype=np.float64) for a in (p_d, q_d, p, q)]
        k, i = arrays[0].shape[0], 0
        while i < k:
            take = min(self.chunk - self._rows, k - i)
            self._held.append(tuple(a[i : i + take] for a in arrays))
            self._rows += take
            i += take
            if self._rows == self.chunk:
                self._reduce()

    def observe(self, block: SimulationResult, reference: Mapping[str, Any]) -> None:
        """:meth:`add` for a :class:`~spacecoop.sim.recorder.ResultWriter`'s ``observe``."""
        k = block.n_samples
        self.add(reference["target_position"][:k], reference["target_quaternion"][:k],
                 block.target_position[:k], block.target_quaternion[:k])  # fmt: skip

    def _reduce(self) -> None:
        if not self._held:
            return
        parts = self._held
        joined = (
            parts[0]
            if len(parts) == 1
            else tuple(np.concatenate(c) for c in zip(*parts, strict=True))
        )
        e = _pose_errors(*joined)
        self.total += e.sum(axis=0)
        self.squares += (e * e).sum(axis=0)
        self.count += e.shape[0]
        self._held, self._rows = [], 0

    def rows(self, *, case: str, method: str, friction: str) -> list[dict[str, Any]]:
        """The two rows of :func:`metrics_rows` over every sample added."""
        self._reduce()
        if self.count:
            stats = {"mean": self.total / self.count, "rms": np.sqrt(self.squares / self.count)}
        else:
            stats = summary(np.zeros((0, 6)))
        return _rows(stats, case, method, friction)


def file_metrics_rows(
    path: str | os.PathLike[str],
    *,
    case: str,
    method: str,
    friction: str,
    chunk: int = READ_CHUNK,
) -> list[dict[str, Any]]:
    """:func:`metrics_rows` of a result file, read ``chunk`` samples at a time, so that a
    long run's metrics need bounded memory.

    Sums of the errors and of their squares are accumulated chunk by chunk
    (:class:`PoseErrorSums`); a run of at most ``chunk`` samples gives exactly the values of
    :func:`metrics_rows` on the loaded result (the same sums, divided the same way). A file
    stored with ``record_every > 1`` gives the metrics of its stored samples only.
    """
    sums = PoseErrorSums(chunk)
    for block in read_chunks(path, _POSE_DATASETS, chunk):
        sums.add(*(block[d] for d in _POSE_DATASETS))
    return sums.rows(case=case, method=method, friction=friction)


def write_metrics_csv(
    rows: list[dict[str, Any]], path: str | os.PathLike[str], *, overwrite: bool = False
) -> Path:
    """Write metrics rows as CSV with the header :data:`METRIC_COLUMNS`.

    Floats are written with ``repr`` (exact). Raises FileExistsError if ``path`` exists and
    ``overwrite`` is False, ValueError if a row's keys are not exactly the columns.
    """
    path = Path(path)
    for row in rows:
        if set(row) != set(METRIC_COLUMNS):
            raise ValueError(f"row keys {sorted(row)} are not the columns {METRIC_COLUMNS}")
    with path.open("w" if overwrite else "x", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(METRIC_COLUMNS)
        for row in rows:
            writer.writerow([repr(float(row[c])) if c in AXES else row[c] for c in METRIC_COLUMNS])
    return path


def internal_force_errors(
    result: SimulationResult, f_Id: ArrayLike, t_from: float = 0.0
) -> dict[str, Any]:
    """Internal force error ``f_Id - f_I`` (Figures 8, 11, 14, 16) and its statistics.

    Parameters
    ----------
    result : SimulationResult
        Supplies ``internal_force`` (K, 6m).
    f_Id : array_like, shape (6m,) or (K, 6m)
        Reference internal wrenches, arm 1 first ([f; moment] per arm), e.g. the paper's
        [20, 0, 0, 0, 0, 0, -20, 0, 0, 0, 0, 0] N.
    t_from : float, default 0
        Statistics use the samples with ``t >= t_from`` only (to skip the start transient).

    Returns
    -------
    dict
        ``"t"`` (K,), ``"error"`` (K, 6m) over all samples, ``"mean"`` and ``"rms"`` (6m,)
        over ``t >= t_from`` (NaN if no sample qualifies).
    """
    f_I = result.internal_force
    ref = np.broadcast_to(np.asarray(f_Id, dtype=np.float64), f_I.shape)
    error = ref - f_I
    stats = summary(error[result.t >= t_from])
    return {"t": result.t, "error": error, "mean": stats["mean"], "rms": stats["rms"]}


def fft_amplitude(signal: ArrayLike, dt: float) -> tuple[_FloatArray, _FloatArray]:
    """Single-sided amplitude spectrum of a uniformly sampled signal (Figures 9, 12).

    Normalised so that a sinusoid ``A sin(2 pi f t + phi)`` whose frequency falls on a bin
    shows amplitude ``A`` at ``f`` (bins in (0, Nyquist) carry ``2 |X_k| / N``; the DC bin,
    which equals the mean, and an even-length Nyquist bin carry ``|X_k| / N``). No window,
    no detrending.

    Parameters
    ----------
    signal : array_like, shape (N,)
        E.g. the x internal-force error of arm 1 [N].
    dt : float
        Sample period [s].

    Returns
    -------
    freq, amplitude : ndarray, shape (N // 2 + 1,)
        Frequencies [Hz] and amplitudes [units of ``signal``].
    """
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"signal must be a non-empty 1-D array, got shape {x.shape}")
    if not dt > 0.0:
        raise ValueError(f"dt must be positive, got {dt}")
    N = x.size
    amplitude = np.abs(np.fft.rfft(x)) / N
    stop = amplitude.size if N % 2 else amplitude.size - 1  # an even N's last bin is Nyquist
    amplitude[1:stop] *= 2.0
    freq: _FloatArray = np.fft.rfftfreq(N, d=dt).astype(np.float64)
    return freq, amplitude


def chattering_index(tau: ArrayLike) -> _FloatArray:
    """Mean absolute torque change per control step, per joint: ``mean_k |tau_k+1 - tau_k|``.

    A smooth law scores about ``|d tau/dt| h``; a sign-function law switching between
    ``+-G`` every step scores ``2G``. NaN per joint for fewer than two samples.

    Parameters
    ----------
    tau : array_like, shape (K, n)
        Joint torques at the control samples [N m].

    Returns
    -------
    ndarray, shape (n,)
        [N m per step].
    """
    a = np.asarray(tau, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"tau must have shape (K, n), got {a.shape}")
    if a.shape[0] < 2:
        return np.full(a.shape[1], np.nan)
    return np.mean(np.abs(np.diff(a, axis=0)), axis=0)
