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
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..dynamics.closure import closure_basis
from ..dynamics.compiled import CompiledModel, compile_system
from ..sim.result import SimulationResult
from .metrics import pose_errors

__all__ = [
    "WindowMetrics",
    "closure_basis",
    "inconsistent_norms",
    "run_long",
    "window_metrics",
    "windows_rows",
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
    """

    t0: np.ndarray
    pose_rms: np.ndarray
    force_rms: np.ndarray
    s_rms: np.ndarray
    s_inconsistent_rms: np.ndarray
    divergence_time: float | None


def _rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


def window_metrics(
    result: SimulationResult,
    model: CompiledModel,
    *,
    width: float = 10.0,
    stride: int = 10,
    offset: float = 0.0,
) -> WindowMetrics:
    """Metrics of ``result`` per ``width``-second window, the first starting at ``offset``.

    Needs ``result.reference`` (``target_position``, ``target_quaternion``,
    ``internal_force``), see :func:`~spacecoop.experiments.runner.with_reference`; the
    inconsistent part of ``controller/s`` is evaluated every ``stride`` samples on ``model``.
    """
    if not (np.isfinite(width) and width > 0):
        raise ValueError(f"width must be a positive number of seconds; got {width!r}")
    K = result.n_samples
    t = result.t
    e = pose_errors(result)
    ef = np.asarray(result.reference["internal_force"]) - result.internal_force
    fe = np.linalg.norm(ef, axis=1)
    s = result.controller.get("s")
    if s is not None and s.shape[-1] == model.n_joints:
        q_full = np.concatenate([result.base_position, result.base_quaternion, result.q], axis=1)
        idx, sin = inconsistent_norms(model, q_full, s, stride)
        sn = np.linalg.norm(s[idx], axis=1)
    elif s is not None:
        # a task-space s (tsismc: one per target pose axis) is not a joint-space vector: it
        # has no closure-inconsistent part to measure (NaN, not a measured zero)
        idx = np.arange(0, K, stride)
        sn = np.linalg.norm(s[idx], axis=1)
        sin = np.full(idx.size, np.nan)
    else:
        idx, sin, sn = np.zeros(0, int), np.zeros(0), np.zeros(0)
    starts = np.arange(offset, t[-1] + 0.5 * (t[1] - t[0]) if K > 1 else offset + 1e-12, width)
    pose, force, srms, sinc = [], [], [], []
    for a in starts:
        sel = (t >= a - 1e-12) & (t < a + width - 1e-12)
        pose.append(_rms(e[sel]))
        force.append(float(_rms(fe[sel])))
        ssel = (t[idx] >= a - 1e-12) & (t[idx] < a + width - 1e-12) if idx.size else idx
        srms.append(float(_rms(sn[ssel])) if np.any(ssel) else np.nan)
        sinc.append(float(_rms(sin[ssel])) if np.any(ssel) else np.nan)
    div = float(t[-1]) if result.status != "ok" else None
    return WindowMetrics(
        t0=starts, pose_rms=np.array(pose), force_rms=np.array(force), s_rms=np.array(srms),
        s_inconsistent_rms=np.array(sinc), divergence_time=div,
    )  # fmt: skip


def windows_rows(name: str, wm: WindowMetrics) -> list[dict[str, float | str]]:
    """One CSV row per window: case, t0, pose RMS per axis, force RMS, |s| and |P s| RMS."""
    from .paper import AXES

    rows: list[dict[str, float | str]] = []
    for i, t0 in enumerate(wm.t0):
        row: dict[str, float | str] = {"case": name, "t0_s": float(t0)}
        row.update({axis: float(v) for axis, v in zip(AXES, wm.pose_rms[i], strict=True)})
        row.update(force_rms=float(wm.force_rms[i]), s_rms=float(wm.s_rms[i]),
                   s_inconsistent_rms=float(wm.s_inconsistent_rms[i]))  # fmt: skip
        rows.append(row)
    return rows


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

    from .cases import case_names, load_case
    from .runner import RESULT_FILE, run_case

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
        result = SimulationResult.load(out / case.name / RESULT_FILE)
        model = compile_system(case.plant_system)
        wm = window_metrics(result, model, stride=50)
        # the window from 1 to 11 s, the yardstick for the last window
        early = window_metrics(result.truncated(min(result.n_samples, 11000)), model, stride=50,
                               offset=1.0)  # fmt: skip
        rows = windows_rows(case.name, wm)
        with (out / case.name / "windows.csv").open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        nan6 = np.full(6, np.nan)
        have = early.t0.size > 0 and np.any(result.t >= 1.0)  # runs shorter than 1 s: NaN
        p1, pl = (early.pose_rms[0] if have else nan6), wm.pose_rms[-1]
        f1 = early.force_rms[0] if have else np.nan
        s1 = early.s_inconsistent_rms[0] if have else np.nan
        div = "" if wm.divergence_time is None else f"{wm.divergence_time:.1f}"
        lines.append(
            f"| {case.name} | {result.status} | {p1[:3].max():.2e} | {pl[:3].max():.2e} "
            f"| {p1[3:].max():.2e} | {pl[3:].max():.2e} | {f1:.3g} "
            f"| {wm.force_rms[-1]:.3g} | {s1:.2e} | {wm.s_inconsistent_rms[-1]:.2e} | {div} |"
        )
    path = out / "long_horizon.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spacecoop.experiments.windows OUT [CASE ...] [--force]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m spacecoop.experiments.windows",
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
