"""Long-horizon diagnostics: the closure-inconsistent part of a joint-space vector, and
metrics per time window (pose RMS, internal-force RMS, inconsistent part of s).

The closed chain of m arms holding one rigid target has n joints but only n - 6 (m - 1)
degrees of freedom: the null space of the closure Jacobian of the joint motions ``C``
(:mod:`spacecoop.dynamics.closure`) holds the joint rates the closed chain can realise, its
row space the joint rates it cannot. A joint-space vector ``s``
(the sliding variable of Eq. 29, in rad/s) splits into a realisable part and an
inconsistent part ``C^+ C s``; the plant cannot remove the latter by moving, so a law
driving every joint's ``s`` to zero (Eq. 29-38, one surface per joint) pushes against the
grasp along those directions. Nothing here runs a simulation.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ...dynamics.closure import closure_basis
from ...dynamics.compiled import CompiledModel, compile_system
from ...sim.result import SimulationResult
from ..paper.values import AXES
from .metrics import quaternion_error_rotvec

__all__ = [
    "S_STRIDE",
    "WINDOW_S",
    "LongRun",
    "WindowMetrics",
    "closure_basis",
    "inconsistent_norms",
    "run_long",
    "summarise_runs",
    "window_metrics",
    "windows_rows",
    "write_windows_csv",
]


def inconsistent_norms(
    model: CompiledModel, q_full: np.ndarray, vectors: np.ndarray, stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Norm of the closure-inconsistent part of joint-space vectors, sample by sample.

    Parameters
    ----------
    model : CompiledModel
        The plant's model (with the target: the base reaction depends on the masses).
    q_full : ndarray, shape (K, 7 + n)
        Configurations ``[p_base, quat_base, theta]``.
    vectors : ndarray, shape (K, n) or (K, c, n)
        Joint-space vectors per sample (``c`` of them share one basis).
    stride : int
        Evaluate every ``stride``-th sample (the basis costs one GJM and one SVD).

    Returns
    -------
    index : ndarray, shape (K',)
        Sample indices evaluated.
    norms : ndarray, shape (K',) or (K', c)
        ``|B^T v|`` for each vector.
    """
    if stride < 1:
        raise ValueError(f"stride must be a positive integer; got {stride!r}")
    v = np.asarray(vectors, dtype=float)
    idx = np.arange(0, v.shape[0], stride)
    out = np.empty((idx.size, *v.shape[1:-1]))
    for i, k in enumerate(idx):
        B = closure_basis(model, q_full[k])
        out[i] = np.linalg.norm(v[k] @ B, axis=-1)
    return idx, out


@dataclass(frozen=True)
class WindowMetrics:
    """Per-window metrics of one run (windows ``[t0, t0 + width)``; the last may be short).

    Attributes
    ----------
    t0 : (W,) s
        Window starts.
    pose_rms : (W, 6)
        RMS of the Eq. 51 target pose error per axis x, y, z [m], rx, ry, rz [rad].
    force_rms : (W,)
        RMS over the window of the norm of the internal-force error ``f_Id - f_I`` [N, N m
        mixed, as Eq. 39 stacks them].
    s_rms, s_inconsistent_rms : (W,)
        RMS of ``|s|`` and of its closure-inconsistent part [rad/s] (NaN without ``s``; the
        second NaN for a task-space ``s``, which is not a joint-space vector).
    divergence_time : float or None
        Time of the last sample if the run stopped early, else None.
    n_samples, n_s : (W,) int
        Samples per window, and of them those where ``s`` was evaluated (every ``stride``-th
        sample of the run); they weight the windows in :meth:`overall`.
    t_end : float
        End of the time the samples cover [s]: the last sample's time plus one sample period
        (the run's duration if it ran to the end; NaN for a run without samples).
    """

    t0: np.ndarray
    pose_rms: np.ndarray
    force_rms: np.ndarray
    s_rms: np.ndarray
    s_inconsistent_rms: np.ndarray
    divergence_time: float | None
    n_samples: np.ndarray
    n_s: np.ndarray
    t_end: float = float("nan")

    def overall(self) -> WindowMetrics:
        """The RMS over all windows together (one window starting at ``t0[0]``): each window's
        mean square weighted by its sample count, so it equals the RMS over those samples."""

        def pool(rms: np.ndarray, n: np.ndarray) -> np.ndarray:
            w = n.reshape(-1, *([1] * (rms.ndim - 1))).astype(float)
            sq = np.where(w > 0, np.square(rms), 0.0) * w
            total = float(n.sum())
            return np.sqrt(sq.sum(axis=0) / total) if total > 0 else np.full(rms.shape[1:], np.nan)

        return WindowMetrics(
            t0=self.t0[:1], pose_rms=pool(self.pose_rms, self.n_samples)[None, :],
            force_rms=np.atleast_1d(pool(self.force_rms, self.n_samples)),
            s_rms=np.atleast_1d(pool(self.s_rms, self.n_s)),
            s_inconsistent_rms=np.atleast_1d(pool(self.s_inconsistent_rms, self.n_s)),
            divergence_time=self.divergence_time, n_samples=self.n_samples.sum(keepdims=True),
            n_s=self.n_s.sum(keepdims=True), t_end=self.t_end,
        )  # fmt: skip


def _rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


#: What the windows read, by HDF5 dataset path (:mod:`spacecoop.sim.result`); ``s`` is
#: optional (a law without a sliding variable has none).
_DATASETS = (
    "target/position", "target/quaternion", "force/internal", "base/position",
    "base/quaternion", "joints/q", "reference/target_position", "reference/target_quaternion",
    "reference/internal_force",
)  # fmt: skip
_S = "controller/s"
_Reader = Callable[[str, int, int], np.ndarray]


def _in_memory(result: SimulationResult) -> tuple[np.ndarray, str, _Reader, tuple[int, ...]]:
    for key in ("target_position", "target_quaternion", "internal_force"):
        if key not in result.reference:
            raise ValueError(f"window metrics need the reference signal {key!r} in the result "
                             "(see spacecoop.experiments.run.runner.with_reference)")  # fmt: skip
    arrays = {
        "target/position": result.target_position, "target/quaternion": result.target_quaternion,
        "force/internal": result.internal_force, "base/position": result.base_position,
        "base/quaternion": result.base_quaternion, "joints/q": result.q,
        **{f"reference/{k}": np.asarray(v) for k, v in result.reference.items()},
        **{f"controller/{k}": np.asarray(v) for k, v in result.controller.items()},
    }  # fmt: skip
    s_shape = arrays[_S].shape if _S in arrays else ()
    return result.t, result.status, lambda key, a, b: arrays[key][a:b], s_shape


def _window(
    read: _Reader, k0: int, k1: int, s_shape: tuple[int, ...], model: CompiledModel, stride: int
) -> tuple[np.ndarray, float, float, float, int]:
    """Pose RMS (6,), force RMS, |s| RMS, |P s| RMS and the number of s samples of the
    samples ``k0 <= k < k1`` (NaN where there is nothing to average)."""
    nan = float("nan")
    if k1 <= k0:
        return np.full(6, nan), nan, nan, nan, 0
    e = np.empty((k1 - k0, 6))
    e[:, :3] = read("reference/target_position", k0, k1) - read("target/position", k0, k1)
    e[:, 3:] = quaternion_error_rotvec(read("reference/target_quaternion", k0, k1),
                                       read("target/quaternion", k0, k1))  # fmt: skip
    fe = read("reference/internal_force", k0, k1) - read("force/internal", k0, k1)
    force = float(_rms(np.linalg.norm(fe, axis=1)))
    first = k0 + (-k0) % stride  # the run's every stride-th sample, whatever the window
    if not s_shape or first >= k1:
        return _rms(e), force, nan, nan, 0
    sl = slice(first - k0, None, stride)
    s = read(_S, k0, k1)[sl]
    s_norm = float(_rms(np.linalg.norm(s.reshape(s.shape[0], -1), axis=1)))
    # |P s| needs one basis per joint-space s; a task-space s (another length) has no such part
    if len(s_shape) != 2 or s_shape[1] != model.n_joints:
        return _rms(e), force, s_norm, nan, s.shape[0]
    q_full = np.concatenate([read(p, k0, k1)[sl] for p in ("base/position", "base/quaternion",
                                                           "joints/q")], axis=1)  # fmt: skip
    _, norms = inconsistent_norms(model, q_full, s)
    return _rms(e), force, s_norm, float(_rms(norms)), s.shape[0]


def _windows(
    t: np.ndarray,
    status: str,
    read: _Reader,
    s_shape: tuple[int, ...],
    model: CompiledModel,
    width: float,
    stride: int,
    offset: float,
) -> WindowMetrics:
    """The windows of one run whose samples ``read(dataset, k0, k1)`` returns slice by slice:
    only one window's samples are in memory at a time."""
    if not (np.isfinite(width) and width > 0):
        raise ValueError(f"width must be a positive number of seconds; got {width!r}")
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"stride must be a positive integer; got {stride!r}")
    K = t.size
    dt = float(t[1] - t[0]) if K > 1 else 0.0
    starts = np.arange(offset, t[-1] + 0.5 * dt if K > 1 else offset + 1e-12, width) if K else (
        np.zeros(0))  # fmt: skip
    rows, counts = [], []
    for a in starts:
        # the 1e-12 s guard keeps a sample at exactly a window edge in the later window
        k0, k1 = (int(np.searchsorted(t, b - 1e-12)) for b in (a, a + width))
        counts.append(k1 - k0)
        rows.append(_window(read, k0, k1, s_shape, model, int(stride)))
    pose, force, srms, sinc, s_counts = zip(*rows, strict=True) if rows else ((),) * 5
    return WindowMetrics(
        t0=starts, pose_rms=np.array(pose).reshape(-1, 6), force_rms=np.array(force),
        s_rms=np.array(srms), s_inconsistent_rms=np.array(sinc),
        divergence_time=float(t[-1]) if status != "ok" and K else None,
        n_samples=np.array(counts, dtype=int), n_s=np.array(s_counts, dtype=int),
        t_end=float(t[-1]) + dt if K else float("nan"),
    )  # fmt: skip


def window_metrics(
    result: SimulationResult | str | os.PathLike[str],
    model: CompiledModel,
    *,
    width: float = 10.0,
    stride: int = 10,
    offset: float = 0.0,
) -> WindowMetrics:
    """Metrics of a run per ``width``-second window, the first starting at ``offset``.

    Parameters
    ----------
    result : SimulationResult or path
        A result with its reference signals (``target_position``, ``target_quaternion``,
        ``internal_force``, see :func:`~spacecoop.experiments.run.runner.with_reference`), or the
        path of a run's ``result.h5``, which is then read window by window (a 300-s run never
        needs its whole arrays in memory).
    model : CompiledModel
        The plant's model: the closure-inconsistent part of ``controller/s`` is evaluated
        on it every ``stride``-th sample of the run (one GJM and one SVD each).
    width, offset : float
        Window width and first start [s].
    stride : int

    Raises
    ------
    ValueError
        A reference signal or dataset is missing (the message names it), or a bad width or
        stride.
    """
    if isinstance(result, SimulationResult):
        return _windows(*_in_memory(result), model, width, stride, offset)
    path = Path(result)
    with h5py.File(path, "r") as f:
        for dpath in ("t", *_DATASETS):
            if not isinstance(f.get(dpath), h5py.Dataset):
                raise ValueError(f"{path} has no dataset {dpath!r}; window metrics need it")
        s = f.get(_S)
        s_shape = tuple(s.shape) if isinstance(s, h5py.Dataset) else ()
        status = f.attrs.get("status", "ok")
        status = status.decode() if isinstance(status, bytes) else str(status)
        return _windows(f["t"][()], status, lambda key, a, b: f[key][a:b], s_shape, model,
                        width, stride, offset)  # fmt: skip


def windows_rows(name: str, wm: WindowMetrics) -> list[dict[str, float | str]]:
    """One CSV row per window: case, t0, pose RMS per axis, force RMS, |s| and |P s| RMS."""
    rows: list[dict[str, float | str]] = []
    for i, t0 in enumerate(wm.t0):
        row: dict[str, float | str] = {"case": name, "t0_s": float(t0)}
        row.update({axis: float(v) for axis, v in zip(AXES, wm.pose_rms[i], strict=True)})
        row.update(force_rms=float(wm.force_rms[i]), s_rms=float(wm.s_rms[i]),
                   s_inconsistent_rms=float(wm.s_inconsistent_rms[i]))  # fmt: skip
        rows.append(row)
    return rows


#: Window width [s] of the long-horizon summaries (the paper's runs last 10 s: a window is
#: one paper run's worth of motion, so its RMS compares with Tables 4-11), and the stride of
#: the |P s| evaluation: every 50th sample (20 per second at 1 ms) keeps a 300-s run's
#: summary at 6000 bases (GJM + SVD each, a few seconds) while a window still averages 200.
WINDOW_S = 10.0
S_STRIDE = 50


@dataclass(frozen=True)
class LongRun:
    """One long-horizon run folder summarised per window (:func:`summarise_runs`).

    Attributes
    ----------
    name, code, method, friction, status, message : str
        As in the run's completion record and ``case.toml`` (``code`` e.g. "LA").
    directory : Path
        The run folder.
    windows : WindowMetrics or None
        Per :data:`WINDOW_S` window from t = 0; None for a failed run (no ``result.h5``).
    """

    name: str
    code: str
    method: str
    friction: str
    status: str
    message: str
    directory: Path
    windows: WindowMetrics | None

    @property
    def first(self) -> WindowMetrics | None:
        """The first window (the paper's 10 s)."""
        return None if self.windows is None else _pooled(self.windows, 1)

    @property
    def whole(self) -> WindowMetrics | None:
        """All samples of the run (to its end, or to where it diverged)."""
        return None if self.windows is None else self.windows.overall()


def _pooled(wm: WindowMetrics, n: int) -> WindowMetrics:
    keep = slice(0, n)
    return WindowMetrics(
        t0=wm.t0[keep], pose_rms=wm.pose_rms[keep], force_rms=wm.force_rms[keep],
        s_rms=wm.s_rms[keep], s_inconsistent_rms=wm.s_inconsistent_rms[keep],
        divergence_time=wm.divergence_time, n_samples=wm.n_samples[keep], n_s=wm.n_s[keep],
        t_end=wm.t_end,
    ).overall()  # fmt: skip


def summarise_runs(
    run_dirs: Sequence[str | os.PathLike[str]],
    *,
    width: float | None = None,
    stride: int | None = None,
) -> list[LongRun]:
    """Per-window metrics of complete run folders, each ``result.h5`` read window by window
    on the plant model of its ``case.toml``; folders that hold no complete run are skipped.
    ``width`` [s] and ``stride`` default to :data:`WINDOW_S` and :data:`S_STRIDE`."""
    width = WINDOW_S if width is None else width
    stride = S_STRIDE if stride is None else stride
    from ..cases import load_case
    from ..run.runner import CASE_FILE, RESULT_FILE, read_outcome

    out: list[LongRun] = []
    for d in map(Path, run_dirs):
        outcome = read_outcome(d)
        if outcome is None:
            continue
        wm = None
        if outcome.status != "failed" and (d / RESULT_FILE).is_file():
            model = compile_system(load_case(d / CASE_FILE).plant_system)
            wm = window_metrics(d / RESULT_FILE, model, width=width, stride=stride)
        out.append(LongRun(name=outcome.name, code=outcome.case, method=outcome.method,
                           friction=outcome.friction, status=outcome.status,
                           message=outcome.message, directory=d, windows=wm))  # fmt: skip
    return out


def write_windows_csv(runs: Sequence[LongRun], path: str | os.PathLike[str]) -> Path:
    """Every window of ``runs`` as CSV rows (:func:`windows_rows`), failed runs left out."""
    import csv

    rows = [row for r in runs if r.windows is not None for row in windows_rows(r.name, r.windows)]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields = ["case", "t0_s", *AXES, "force_rms", "s_rms", "s_inconsistent_rms"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    return path


def run_long(
    out_dir: str | os.PathLike[str],
    names: Sequence[str] | None = None,
    *,
    duration: float | None = None,
    jobs: int = 2,
    overwrite: bool = False,
) -> Path:
    """Run the long-horizon cases (group "long") into ``out_dir`` and summarise them per
    10-s window: ``<case>/windows.csv`` and ``long_horizon.md`` (a table of the windows 1-11 s
    and the last one, the divergence times). Returns the summary's path.

    A run that diverges keeps its samples (its windows stop there); a run folder that exists
    is refused unless ``overwrite``.
    """
    import csv
    from concurrent.futures import ProcessPoolExecutor

    from ..cases import case_names, load_case
    from ..run.runner import RESULT_FILE, run_case

    out = Path(out_dir)
    names = list(case_names("long") if names is None else names)
    cases = [load_case(n) for n in names]
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = [pool.submit(run_case, c, out, duration=duration, overwrite=overwrite)
                   for c in cases]  # fmt: skip
        for f in futures:
            f.result()
    lines = [
        "# Long-horizon runs (per 10-s window)",
        "",
        "Pose RMS is the largest axis of Eq. 51 per window (m for x, y, z; rad for rx, ry, rz);",
        "force RMS the RMS of |f_Id - f_I|; |P s| the closure-inconsistent part of s.",
        "",
        "| case | status | pos RMS 1-11 s [m] | pos RMS last [m] | rot RMS 1-11 s [rad] | "
        "rot RMS last [rad] | force RMS 1-11 s [N] | force RMS last [N] | \\|P s\\| 1-11 s | "
        "\\|P s\\| last | diverged at [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        h5 = out / case.name / RESULT_FILE
        model = compile_system(case.plant_system)
        wm = window_metrics(h5, model, stride=S_STRIDE)
        # the window from 1 to 11 s: the first 10 s past the start transient, the baseline the
        # last window is compared with (docs/long_horizon.md, part 3)
        early = window_metrics(h5, model, stride=S_STRIDE, offset=1.0)
        rows = windows_rows(case.name, wm)
        with (out / case.name / "windows.csv").open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        have = early.t0.size > 0 and early.n_samples[0] > 0  # runs shorter than 1 s: NaN
        p1 = early.pose_rms[0] if have else np.full(6, np.nan)
        pl = wm.pose_rms[-1]
        f1 = early.force_rms[0] if have else np.nan
        s1 = early.s_inconsistent_rms[0] if have else np.nan
        div = "" if wm.divergence_time is None else f"{wm.divergence_time:.1f}"
        lines.append(
            f"| {case.name} | {'ok' if div == '' else 'diverged'} | {p1[:3].max():.2e} "
            f"| {pl[:3].max():.2e} | {p1[3:].max():.2e} | {pl[3:].max():.2e} | {f1:.3g} "
            f"| {wm.force_rms[-1]:.3g} | {s1:.2e} | {wm.s_inconsistent_rms[-1]:.2e} | {div} |"
        )
    path = out / "long_horizon.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spacecoop.experiments.analysis.windows OUT [CASE ...] [--force]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m spacecoop.experiments.analysis.windows",
                                     description=run_long.__doc__)  # fmt: skip
    parser.add_argument("out", help="output folder")
    parser.add_argument("cases", nargs="*", help="long-horizon case names (default: all)")
    parser.add_argument("--duration", type=float, help="simulated time [s] of every run")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--force", action="store_true", help="overwrite existing run folders")
    args = parser.parse_args(argv)
    path = run_long(args.out, args.cases or None, duration=args.duration, jobs=args.jobs,
                    overwrite=args.force)  # fmt: skip
    print(f"summary: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
