"""Where a long run's target error comes from: the joints, or the base leaving its plan.

Eq. 51 compares the measured target pose with the reference, ``e = ref - T(b, theta)``, where
``T(b, theta)`` is the target pose that forward kinematics gives for the base pose ``b`` and
the joint angles ``theta``. The planner chose ``theta_d`` together with the base motion
``b_d`` that zero momentum implies, so that ``T(b_d, theta_d) = ref`` (to round-off). A
run's error then splits, per sample, into

* **total**: ``ref - T(b, theta)``, the measured error of Eq. 51;
* **base-relative**: ``ref - T(b_d, theta)``, the measured joints on the planned base: what
  the joint-space tracking error does to the target;
* **base part**: ``ref - T(b, theta_d)``, the planned joints on the measured base: what the
  base's departure from its plan does to it,

with total = base-relative + base part to first order. A law that tracks joint angles keeps
the base-relative part at its tracking level, while the base of a free-floating robot on a
closed joint path can still leave its plan: a periodic joint error of 1e-6 rad turns it a
little further every cycle (a geometric phase), which shows as a base part that grows
linearly (``docs/long_horizon.md``, part 7). :func:`drift_split` reports the three parts and
the base's attitude and position error per window, with the trend of each part.

``python -m spacecoop.experiments.analysis.drift RUN_DIR [...]`` prints them for saved run folders;
the planned base is not stored in a result, so it is planned again from the run's
``case.toml`` (window by window, :meth:`~spacecoop.experiments.cases.Case.build` with
``stream=True``; about 90 s for 300 s), and the stored ``reference/q`` checks the replan.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ...control.laws.tsismc import target_motion
from ...dynamics.compiled import CompiledModel, compile_system
from ...planning.joint_reference import JointReference, ReferencePlan
from ...sim.result import SimulationResult
from ..paper.values import AXES
from .metrics import quaternion_error_rotvec

__all__ = [
    "PARTS",
    "DriftSplit",
    "drift_split",
    "split_arrays",
    "split_errors",
    "split_result",
    "split_windows",
]

#: The three parts of the error, in the order of :attr:`DriftSplit.rms`.
PARTS = ("total", "base-relative", "base part")
#: Default sample stride: every 100th sample (10 per second at 1 ms) gives a 10-s window 100
#: samples, enough for an RMS of a 3-s periodic error, and a 300-s run 3000 evaluations.
STRIDE = 100
#: Reference rows asked of the replanned reference at a time (its planning window).
_PLAN_ROWS = 4096


def _rotvec(Rd: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``log(R_d R^T)`` row by row (K, 3) from rotation matrices (K, 3, 3), through the error
    quaternion (accurate for small angles; the errors split here are below 90 degrees)."""
    E = np.einsum("kij,klj->kil", Rd, R)
    w = 0.5 * np.sqrt(np.maximum(1.0 + E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2], 0.0))
    v = np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]],
                 axis=1) / (4.0 * w[:, None])  # fmt: skip
    s = np.linalg.norm(v, axis=1)
    fac = np.where(s > 0, 2.0 * np.arctan2(s, w) / np.where(s > 0, s, 1.0), 2.0)
    return v * fac[:, None]


def _quat_rot(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) of unit quaternions (K, 4) (w, x, y, z)."""
    q = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], axis=1).reshape(-1, 3, 3)  # fmt: skip


def _target(model: CompiledModel, base: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Target position (K, 3) and attitude (K, 3, 3) of base poses (K, 7) and joints (K, n)."""
    X = np.concatenate([base, q, np.zeros((q.shape[0], 6 + model.n_joints))], axis=1)
    P, R, _ = target_motion(model, X)
    return P, R


def split_errors(
    model: CompiledModel,
    ref_position: np.ndarray,
    ref_quaternion: np.ndarray,
    base: np.ndarray,
    q: np.ndarray,
    planned_base: np.ndarray,
    planned_q: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three parts (module docstring) of the target error at K samples.

    Parameters
    ----------
    model : CompiledModel
        The plant's model (its kinematics give ``T``).
    ref_position, ref_quaternion : ndarray, shape (K, 3), (K, 4)
        The reference target pose of Eq. 51 (w, x, y, z).
    base, planned_base : ndarray, shape (K, 7)
        Measured and planned base pose ``[p; quaternion (w, x, y, z)]``.
    q, planned_q : ndarray, shape (K, n)
        Measured and planned joint angles [rad].

    Returns
    -------
    total, relative, base_part : ndarray, shape (K, 6)
        ``ref - T(b, theta)``, ``ref - T(b_d, theta)`` and ``ref - T(b, theta_d)`` per axis x,
        y, z [m], rx, ry, rz [rad] (the rotation vector of ``R_ref R^T``, as Eq. 51).
    """
    Rref = _quat_rot(np.asarray(ref_quaternion, dtype=float))
    pref = np.asarray(ref_position, dtype=float)
    out = []
    for b, th in ((base, q), (planned_base, q), (base, planned_q)):
        P, R = _target(model, np.asarray(b, dtype=float), np.asarray(th, dtype=float))
        out.append(np.concatenate([pref - P, _rotvec(Rref, R)], axis=1))
    return out[0], out[1], out[2]


@dataclass(frozen=True)
class DriftSplit:
    """The error split of one run, window by window (the last window may be short).

    Attributes
    ----------
    t0 : (W,) s
        Start of each window ``[t0, t0 + width)``.
    rms : (3, W, 6)
        RMS per window and axis (x, y, z [m], rx, ry, rz [rad]) of the parts of
        :data:`PARTS`: total, base-relative, base part.
    base_attitude, base_position : (W,)
        RMS of the base's attitude error ``|log(R_b,d R_b^T)|`` [rad] and position error
        ``|p_b,d - p_b|`` [m] against the plan.
    slope : (3, 6)
        Least-squares slope of each part, per axis, over all the samples [m/s, rad/s]: the
        trend of a drift (a periodic error contributes little over many periods).
    base_attitude_slope : float
        The same of the base attitude error's norm [rad/s].
    n_samples : (W,) int
        Samples evaluated per window (every ``stride``-th of the run).
    fk_residual : float
        Largest difference between ``T(b, theta)`` and the recorded target (position [m] and
        rotation [rad] together): forward kinematics reproduces the measurement.
    plan_residual : float
        Largest ``|ref - T(b_d, theta_d)|``: the planned base and joints give the reference.
    replan_residual : float
        Largest difference of the replanned joint angles from the run's ``reference/q``
        [rad] (0 for a faithful replan; NaN when the result holds no ``reference/q``).
    """

    t0: np.ndarray
    rms: np.ndarray
    base_attitude: np.ndarray
    base_position: np.ndarray
    slope: np.ndarray
    base_attitude_slope: float
    n_samples: np.ndarray
    fk_residual: float
    plan_residual: float
    replan_residual: float

    def ratio(self, first: int = 0, last: int = -1) -> np.ndarray:
        """RMS of window ``last`` over window ``first`` per part and axis, (3, 6)."""
        return self.rms[:, last] / self.rms[:, first]


def _slope(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    if t.size < 2:
        return np.full(y.shape[1:], np.nan)
    tc = t - t.mean()
    return (tc @ (y - y.mean(axis=0))) / float(tc @ tc)


def split_windows(
    t: np.ndarray,
    parts: tuple[np.ndarray, np.ndarray, np.ndarray],
    base_error: tuple[np.ndarray, np.ndarray],
    *,
    width: float = 10.0,
    offset: float = 0.0,
    residuals: tuple[float, float, float] = (np.nan, np.nan, np.nan),
) -> DriftSplit:
    """Window the per-sample parts of :func:`split_errors` (at times ``t`` [s]) and the base
    errors ``(attitude (K, 3) [rad], position (K, 3) [m])`` into a :class:`DriftSplit`."""
    if not (np.isfinite(width) and width > 0):
        raise ValueError(f"width must be a positive number of seconds; got {width!r}")
    t = np.asarray(t, dtype=float)
    stack = np.stack(parts)  # (3, K, 6)
    att = np.linalg.norm(base_error[0], axis=1)
    pos = np.linalg.norm(base_error[1], axis=1)
    starts = np.arange(offset, t[-1] + 1e-9, width) if t.size else np.zeros(0)
    rms, ba, bp, counts = [], [], [], []
    for a in starts:
        sel = (t >= a - 1e-12) & (t < a + width - 1e-12)
        counts.append(int(sel.sum()))
        rms.append(np.sqrt(np.mean(np.square(stack[:, sel]), axis=1)))
        ba.append(float(np.sqrt(np.mean(att[sel] ** 2))))
        bp.append(float(np.sqrt(np.mean(pos[sel] ** 2))))
    keep = t >= offset - 1e-12
    return DriftSplit(
        t0=starts, rms=np.stack(rms, axis=1) if rms else np.zeros((3, 0, 6)),
        base_attitude=np.array(ba), base_position=np.array(bp),
        slope=np.stack([_slope(t[keep], p[keep]) for p in parts]),
        base_attitude_slope=float(_slope(t[keep], att[keep][:, None])[0]),
        n_samples=np.array(counts, dtype=int), fk_residual=residuals[0],
        plan_residual=residuals[1], replan_residual=residuals[2],
    )  # fmt: skip


def _base_error(base: np.ndarray, planned: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return quaternion_error_rotvec(planned[:, 3:7], base[:, 3:7]), planned[:, :3] - base[:, :3]


def split_arrays(
    model: CompiledModel,
    t: np.ndarray,
    recorded: tuple[np.ndarray, np.ndarray],
    reference: tuple[np.ndarray, np.ndarray],
    base: np.ndarray,
    q: np.ndarray,
    planned_base: np.ndarray,
    planned_q: np.ndarray,
    *,
    width: float = 10.0,
    offset: float = 0.0,
    replan_residual: float = float("nan"),
) -> DriftSplit:
    """:func:`split_errors` and :func:`split_windows` of sampled arrays, with the checks of
    :class:`DriftSplit`; ``recorded`` is the measured target ``(position, quaternion)``,
    ``reference`` the reference target pose."""
    parts = split_errors(model, reference[0], reference[1], base, q, planned_base, planned_q)
    rot = quaternion_error_rotvec(reference[1], recorded[1])
    measured = np.concatenate([reference[0] - recorded[0], rot], axis=1)
    fk = float(np.abs(parts[0] - measured).max()) if t.size else np.nan
    plan_parts = split_errors(model, reference[0], reference[1], planned_base, planned_q,
                              planned_base, planned_q)  # fmt: skip
    plan = float(np.abs(plan_parts[0]).max()) if t.size else np.nan
    return split_windows(t, parts, _base_error(base, planned_base), width=width, offset=offset,
                         residuals=(fk, plan, replan_residual))  # fmt: skip


def split_result(
    result: SimulationResult, reference: JointReference, model: CompiledModel, *,
    stride: int = STRIDE, width: float = 10.0, offset: float = 0.0,
) -> DriftSplit:  # fmt: skip
    """The split of an in-memory run (a result with its reference signals,
    :func:`~spacecoop.experiments.runner.with_reference`) against the joint reference it
    tracked (the planned base is its ``base``), every ``stride``-th sample."""
    r = result
    sl = slice(0, r.n_samples, int(stride))
    base = np.concatenate([r.base_position[sl], r.base_quaternion[sl]], axis=1)
    ref = r.reference
    return split_arrays(
        model, r.t[sl], (r.target_position[sl], r.target_quaternion[sl]),
        (np.asarray(ref["target_position"])[sl], np.asarray(ref["target_quaternion"])[sl]),
        base, r.q[sl], reference.base[sl], reference.q[sl], width=width, offset=offset,
    )  # fmt: skip


def drift_split(
    run_dir: str | os.PathLike[str], *, stride: int = STRIDE, width: float = 10.0,
    offsets: Sequence[float] = (0.0,),
) -> list[DriftSplit]:  # fmt: skip
    """The split of a saved run folder (``result.h5`` and ``case.toml``), every ``stride``-th
    sample, per ``width``-second window from each of ``offsets`` [s] (one
    :class:`DriftSplit` each). The planned base is planned again from the case, window by
    window (memory flat in the duration), once for all offsets."""
    from ..cases import load_case
    from ..run.runner import CASE_FILE, RESULT_FILE

    if isinstance(stride, bool) or int(stride) != stride or stride < 1:
        raise ValueError(f"stride must be a positive integer; got {stride!r}")
    d = Path(run_dir)
    h5, toml = d / RESULT_FILE, d / CASE_FILE
    for path in (h5, toml):
        if not path.is_file():
            raise ValueError(f"{d}: no {path.name}; the error split needs a saved run folder")
    case = load_case(toml)
    need = ("t", "target/position", "target/quaternion", "base/position", "base/quaternion",
            "joints/q", "reference/target_position", "reference/target_quaternion")  # fmt: skip
    with h5py.File(h5, "r") as f:
        for key in need:
            if not isinstance(f.get(key), h5py.Dataset):
                raise ValueError(f"{h5} has no dataset {key!r}; the error split needs it")
        K = int(f["t"].shape[0])
        step = int(stride)
        read = {key: f[key][0:K:step] for key in need}
        ref_q = f["reference/q"][0:K:step] if "reference/q" in f else None
    if K < 3:
        raise ValueError(f"{h5}: {K} samples; the error split needs at least 3")
    idx = np.arange(0, K, step)
    _, _, plan, _, _ = case.build(K * case.run["control_period_s"], stream=True)
    assert isinstance(plan, ReferencePlan)  # a compiled law takes the plan as it is
    pb, pq = [], []
    for k0 in range(0, K, _PLAN_ROWS):
        rows = plan.rows(k0, min(_PLAN_ROWS, K - k0))
        sel = idx[(idx >= k0) & (idx < k0 + _PLAN_ROWS)] - k0
        pb.append(rows.base[sel])
        pq.append(rows.q[sel])
    planned_base, planned_q = np.concatenate(pb), np.concatenate(pq)
    replan = float(np.abs(planned_q - ref_q).max()) if ref_q is not None else float("nan")
    base = np.concatenate([read["base/position"], read["base/quaternion"]], axis=1)
    model = compile_system(case.plant_system)
    recorded = (read["target/position"], read["target/quaternion"])
    reference = (read["reference/target_position"], read["reference/target_quaternion"])
    q = read["joints/q"]
    return [
        split_arrays(
            model,
            read["t"],
            recorded,
            reference,
            base,
            q,
            planned_base,
            planned_q,
            width=width,
            offset=float(o),
            replan_residual=replan,
        )  # fmt: skip
        for o in offsets
    ]


def format_split(name: str, early: DriftSplit, windows: DriftSplit, every: int = 5) -> str:
    """A markdown summary: the parts per axis in the 1-11 s window (``early``, the long
    horizon's yardstick), every ``every``-th window and the last, their ratio last / early,
    the slopes and the checks."""
    head = "| window | part | " + " | ".join(AXES) + " | base att. [rad] | base pos. [m] |"
    lines = [f"## {name}", "", head, "|" + "---|" * (len(AXES) + 4)]

    def rows(ds: DriftSplit, i: int, label: str) -> None:
        for p, part in enumerate(PARTS):
            vals = " | ".join(f"{v:.2e}" for v in ds.rms[p, i])
            extra = (f"{ds.base_attitude[i]:.2e} | {ds.base_position[i]:.2e}" if p == 0
                     else " | ")  # fmt: skip
            lines.append(f"| {label if p == 0 else ''} | {part} | {vals} | {extra} |")

    W = windows.t0.size
    if early.t0.size:
        rows(early, 0, f"{early.t0[0]:g}-{early.t0[0] + 10:g} s")
    show = sorted({*range(0, W, max(1, every)), W - 1}) if W else []
    for i in show:
        end = windows.t0[i + 1] if i + 1 < W else windows.t0[i] + 10
        rows(windows, i, f"{windows.t0[i]:g}-{end:g} s")
    lines += ["", "| last / 1-11 s | " + " | ".join(AXES) + " |", "|" + "---|" * 7]
    if early.t0.size and W:
        ratio = windows.rms[:, -1] / early.rms[:, 0]
        for p, part in enumerate(PARTS):
            lines.append(f"| {part} | " + " | ".join(f"{v:.2f}" for v in ratio[p]) + " |")
    lines += ["", "| slope [m/s, rad/s] | " + " | ".join(AXES) + " |", "|" + "---|" * 7]
    for p, part in enumerate(PARTS):
        lines.append(f"| {part} | " + " | ".join(f"{v:+.1e}" for v in windows.slope[p]) + " |")
    lines += [
        "",
        f"base attitude error slope {windows.base_attitude_slope:.2e} rad/s; checks: forward "
        f"kinematics vs recorded target {windows.fk_residual:.1e}, reference vs planned base "
        f"and joints {windows.plan_residual:.1e}, replanned vs stored reference/q "
        f"{windows.replan_residual:.1e} rad",
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spacecoop.experiments.analysis.drift RUN_DIR [...] [--stride N]
    [--csv PATH]``."""
    import argparse
    import csv

    parser = argparse.ArgumentParser(
        prog="python -m spacecoop.experiments.analysis.drift",
        description="Split the target error of saved runs into its base-relative and base "
        "parts per 10-s window (docs/long_horizon.md, part 7).",
    )
    parser.add_argument("runs", nargs="+", help="run folders (result.h5 and case.toml)")
    parser.add_argument("--stride", type=int, default=STRIDE, help="every N-th sample")
    parser.add_argument("--every", type=int, default=5, help="print every N-th window")
    parser.add_argument("--csv", help="write every window of every run to this CSV file")
    args = parser.parse_args(argv)
    rows: list[dict[str, float | str]] = []
    for d in map(Path, args.runs):
        windows, early = drift_split(d, stride=args.stride, offsets=(0.0, 1.0))
        print(format_split(d.name, early, windows, args.every))
        for i, t0 in enumerate(windows.t0):
            for p, part in enumerate(PARTS):
                row: dict[str, float | str] = {"run": d.name, "t0_s": float(t0), "part": part}
                row.update({a: float(v) for a, v in zip(AXES, windows.rms[p, i], strict=True)})
                row.update(base_attitude=float(windows.base_attitude[i]),
                           base_position=float(windows.base_position[i]))  # fmt: skip
                rows.append(row)
    if args.csv:
        path = Path(args.csv)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        print(f"windows: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
