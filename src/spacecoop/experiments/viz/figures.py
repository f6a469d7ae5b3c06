"""Figures of one run and of one case (the analogues of the paper's Figures 6-16).

Headless (Agg backend), PNG at :data:`DPI`. Existing files are never replaced unless
``overwrite=True``; the check runs before anything is drawn, so a refused call writes nothing.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: figures are only ever written to files

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from ...sim.result import SimulationResult  # noqa: E402
from ..analysis.metrics import fft_amplitude, pose_errors  # noqa: E402
from ..paper.values import AXES, method_order  # noqa: E402

__all__ = [
    "DPI", "DWARF_RATIO", "FIGURE_SAMPLES", "case_figures", "dwarfed", "long_figures",
    "method_label", "run_figures",
]  # fmt: skip

DPI = 110
_METHODS = {"ismc_sign": "TDE+ISMC (sign)", "ismc_sat": "TDE+ISMC (sat)", "afismc": "TDE+AFISMC",
            "pismc": "TDE+PISMC (projected)", "tsismc": "TDE+TSISMC (task space)"}  # fmt: skip
_COLORS = {"ismc_sign": "tab:blue", "ismc_sat": "tab:orange", "afismc": "tab:green",
           "pismc": "tab:purple", "tsismc": "tab:brown"}  # fmt: skip
_AXIS_UNITS = ("m", "m", "m", "rad", "rad", "rad")
_XYZ_COLORS = ("tab:red", "tab:green", "tab:blue")
_Builder = Callable[[], Figure]
_BUCKETS = 500  # decimation buckets per line, about one per horizontal pixel
#: Overlaid curves are unreadable once one peaks this many times above another (C5's sign
#: law chatters at +-40 N where the others stay within 1 N); such figures then get one
#: panel per method or a log-magnitude axis.
DWARF_RATIO = 10.0
#: Samples read from a result file for figures (``SimulationResult.load(...,
#: max_samples=...)``): a 10-s run's 10^4 samples are all read; a longer run is read at
#: every k-th sample, 40 per decimation bucket, so its figures need bounded memory.
FIGURE_SAMPLES = 20_000


def dwarfed(curves: Any, ratio: float = DWARF_RATIO) -> bool:
    """True if the largest peak |y| of ``curves`` exceeds ``ratio`` times the smallest
    (curves with no finite sample or a zero peak are ignored)."""
    peaks = []
    for c in curves:
        a = np.abs(np.asarray(c, dtype=np.float64))
        a = a[np.isfinite(a)]
        if a.size and a.max() > 0.0:
            peaks.append(float(a.max()))
    return len(peaks) >= 2 and max(peaks) > ratio * min(peaks)


def method_label(key: str) -> str:
    """Legend label for a method key: "afismc-stribeck" -> "TDE+AFISMC stribeck"."""
    for name, label in _METHODS.items():
        if key == name or key.startswith(name + "-") or key.startswith(name + "_"):
            rest = key[len(name) :].lstrip("-_").replace("-", " ").replace("_", " ")
            return f"{label} {rest}".strip()
    return key


def _color(key: str, index: int) -> str:
    return _COLORS.get(key, f"C{3 + index % 7}")


def _envelope(
    x: NDArray[np.float64], y: NDArray[np.float64], buckets: int = _BUCKETS
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Min/max decimation for drawing: per bucket of samples its smallest and largest value,
    in time order. An axes is a few hundred pixels wide, so this looks the same as all 10^4
    samples (a chattering band stays a band) while Agg draws a tenth of the vertices."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if y.size <= 2 * buckets or not np.isfinite(y).all():  # non-finite: draw as is
        return x, y
    width = -(-y.size // buckets)
    pad = buckets * width - y.size
    yy = np.concatenate([y, np.full(pad, y[-1])]).reshape(buckets, width)
    base = np.arange(buckets)[:, None] * width
    i_min, i_max = np.argmin(yy, axis=1)[:, None], np.argmax(yy, axis=1)[:, None]
    idx = np.sort(np.concatenate([i_min, i_max], axis=1), axis=1) + base
    idx = np.minimum(idx.ravel(), y.size - 1)
    return x[idx], y[idx]


def _thin(a: NDArray[np.float64], points: int = 2 * _BUCKETS) -> NDArray[np.float64]:
    """Every k-th row (and the last) for smooth curves such as the 3-D target path."""
    step = max(1, -(-a.shape[0] // points))
    return a if step == 1 else np.concatenate([a[::step], a[-1:]])


def _line(ax: Any, x: Any, y: Any, *args: Any, **kwargs: Any) -> None:
    ax.plot(*_envelope(x, y), *args, **kwargs)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "run"


def _write_all(
    out_dir: str | os.PathLike[str], builders: list[tuple[str, _Builder]], overwrite: bool
) -> list[Path]:
    """Check every destination first (FileExistsError, nothing written), then draw and save."""
    out = Path(out_dir)
    paths = [out / name for name, _ in builders]
    if not overwrite:
        for path in paths:
            if os.path.lexists(path):
                raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it")
    out.mkdir(parents=True, exist_ok=True)
    for path, (_, build) in zip(paths, builders, strict=True):
        fig = build()
        try:
            fig.savefig(path, dpi=DPI)
        finally:
            plt.close(fig)
    return paths


def _internal_reference(result: SimulationResult, f_Id: Any) -> NDArray[np.float64] | None:
    if f_Id is None:
        f_Id = result.reference.get("internal_force")
    if f_Id is None:
        return None
    return np.broadcast_to(np.asarray(f_Id, dtype=np.float64), result.internal_force.shape)


def _has_pose_reference(result: SimulationResult) -> bool:
    return "target_position" in result.reference and "target_quaternion" in result.reference


def run_figures(
    result: SimulationResult,
    out_dir: str | os.PathLike[str],
    *,
    title: str,
    stem: str | None = None,
    f_Id: Any = None,
    overwrite: bool = False,
) -> list[Path]:
    """Figures of one run: joint torques, internal forces vs f_Id and their errors, pose errors.

    Parameters
    ----------
    result : SimulationResult
        The run. Pose errors (Eq. 51) are drawn only if it carries the target pose reference;
        the internal-force reference and error only if ``f_Id`` is known.
    out_dir : path-like
        Folder for the PNG files (created if missing).
    title : str
        Figure title, e.g. "A-afismc-none".
    stem : str, optional
        File name prefix; default: ``title`` made file-name safe. Files are
        ``<stem>_torques.png``, ``<stem>_internal_force.png``,
        ``<stem>_internal_force_error.png`` and ``<stem>_pose_errors.png``.
    f_Id : array_like, shape (6m,) or (K, 6m), optional
        Reference internal wrenches; default ``result.reference.get("internal_force")``.
    overwrite : bool, default False
        Replace existing files; otherwise FileExistsError before anything is written.

    Returns
    -------
    list of Path
        The files written.
    """
    prefix = _slug(stem if stem is not None else title)
    t, m = result.t, result.n_arms
    per_arm = result.n_joints // max(m, 1)
    ref = _internal_reference(result, f_Id)

    def torques() -> Figure:
        fig, axes = plt.subplots(1, m, figsize=(5.0 * m, 3.4), squeeze=False, sharey=True)
        for a, ax in enumerate(axes[0]):
            for j in range(per_arm):
                _line(ax, t, result.tau[:, a * per_arm + j], lw=0.8, label=f"joint {j + 1}")
            ax.set(title=f"arm {a + 1}", xlabel="t (s)", ylabel="τ (N m)")
        axes[0, 0].legend(fontsize=7, ncols=2)
        fig.suptitle(f"{title}: joint torques")
        fig.tight_layout()
        return fig

    def forces(error: bool) -> Figure:
        fig, axes = plt.subplots(2, m, figsize=(5.0 * m, 5.4), squeeze=False, sharex=True)
        for a in range(m):
            for row, (what, unit) in enumerate((("f", "N"), ("n", "N m"))):
                ax = axes[row, a]
                for c in range(3):
                    col = 6 * a + 3 * row + c
                    color = _XYZ_COLORS[c]
                    if error and ref is not None:
                        y = ref[:, col] - result.internal_force[:, col]
                        _line(ax, t, y, lw=0.8, color=color, label="xyz"[c])
                    else:
                        y = result.internal_force[:, col]
                        _line(ax, t, y, lw=0.8, color=color, label="xyz"[c])
                        if ref is not None:
                            _line(ax, t, ref[:, col], lw=0.8, ls="--", color=color)
                name = f"{what}_{a + 1}I"
                ax.set(ylabel=f"{'e ' if error else ''}{name} ({unit})")
                ax.set_title(f"arm {a + 1}" if row == 0 else "")
            axes[1, a].set_xlabel("t (s)")
        axes[0, 0].legend(fontsize=7, title=None if error else "dashed: f_Id")
        what = "internal force error f_Id - f_I" if error else "internal force f_I"
        fig.suptitle(f"{title}: {what}")
        fig.tight_layout()
        return fig

    def pose() -> Figure:
        return _pose_error_figure({title: result}, f"{title}: target pose errors (Eq. 51)")

    builders: list[tuple[str, _Builder]] = [
        (f"{prefix}_torques.png", torques),
        (f"{prefix}_internal_force.png", lambda: forces(False)),
    ]
    if ref is not None:
        builders.append((f"{prefix}_internal_force_error.png", lambda: forces(True)))
    if _has_pose_reference(result):
        builders.append((f"{prefix}_pose_errors.png", pose))
    return _write_all(out_dir, builders, overwrite)


def _pose_error_figure(results: Mapping[str, SimulationResult], title: str) -> Figure:
    """Six panels, methods overlaid; |e| on a log axis where one method dwarfs another."""
    fig, axes = plt.subplots(2, 3, figsize=(12.0, 5.6), sharex=True)
    errors = {key: pose_errors(result) for key, result in results.items()}
    for c, ax in enumerate(axes.flat):
        log = dwarfed(e[:, c] for e in errors.values())
        for i, (key, e) in enumerate(errors.items()):
            y = np.abs(e[:, c]) if log else e[:, c]
            t = results[key].t
            _line(ax, t, y, lw=0.8, color=_color(key, i), label=method_label(key))
        if log:
            ax.set_yscale("log")
            ax.set(ylabel=f"|e_{AXES[c]}| ({_AXIS_UNITS[c]}), log")
        else:
            ax.set(ylabel=f"e_{AXES[c]} ({_AXIS_UNITS[c]})")
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
        if c >= 3:
            ax.set_xlabel("t (s)")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def case_figures(
    results: Mapping[str, SimulationResult],
    out_dir: str | os.PathLike[str],
    *,
    case_code: str,
    f_Id: Any = None,
    overwrite: bool = False,
) -> list[Path]:
    """Figures comparing the methods of one case, the analogues of the paper's Figures 6-16.

    Writes ``<case>_trajectory.png`` (target path vs reference in 3-D, Figure 6),
    ``<case>_pose_errors.png`` (six axes, methods overlaid; Figures 7, 10, 13, 15),
    ``<case>_internal_force.png`` (x internal force of arm 1 and its error; Figures 8, 11,
    14, 16), ``<case>_internal_force_fft.png`` (log amplitude spectrum of that error, see
    :func:`~spacecoop.experiments.analysis.metrics.fft_amplitude`; Figures 9, 12) and
    ``<case>_torques.png`` (arm 1's joint torques, one panel per method). Runs with no
    samples are left out; figures that need a reference nobody has are skipped. Where one
    method's curve peaks more than :data:`DWARF_RATIO` times above another's (:func:`dwarfed`),
    the internal-force figure gets one row per method and the pose-error panel a log |e| axis,
    so that every method stays readable.

    Parameters
    ----------
    results : mapping of str to SimulationResult
        Method key (e.g. "ismc_sign", "ismc_sat", "afismc", "afismc-stribeck") to its run.
    out_dir : path-like
        Folder for the PNG files (created if missing).
    case_code : str
        E.g. "A", "B", "C3", "C5N"; prefixes the file names.
    f_Id : array_like, shape (6m,) or (K, 6m), optional
        Reference internal wrenches; default each run's ``reference["internal_force"]``.
    overwrite : bool, default False
        Replace existing files; otherwise FileExistsError before anything is written.

    Returns
    -------
    list of Path
        The files written; a figure skipped for want of a reference is not among them.
    """
    c = _CaseRuns.of(results, case_code, f_Id)
    code = _slug(case_code)
    builders: list[tuple[str, _Builder]] = []
    if c.posed:
        builders += [(f"{code}_trajectory.png", c.trajectory),
                     (f"{code}_pose_errors.png", c.pose)]  # fmt: skip
    if c.runs:
        builders.append((f"{code}_internal_force.png", c.force))
    if c.forced:
        builders.append((f"{code}_internal_force_fft.png", c.fft))
    if c.runs:
        builders.append((f"{code}_torques.png", c.torques))
    return _write_all(out_dir, builders, overwrite)


@dataclasses.dataclass(frozen=True)
class _CaseRuns:
    """The runs of one case that :func:`case_figures` draws, one method per figure builder."""

    case_code: str
    #: method key -> run, the runs with samples
    runs: Mapping[str, SimulationResult]
    #: ... those with a target pose reference
    posed: Mapping[str, SimulationResult]
    #: method key -> internal-force reference (K, 6m), the runs that have one
    forced: Mapping[str, NDArray[np.float64]]

    @classmethod
    def of(cls, results: Mapping[str, SimulationResult], case_code: str, f_Id: Any) -> _CaseRuns:
        runs = {k: r for k, r in results.items() if r.n_samples > 0}
        posed = {k: r for k, r in runs.items() if _has_pose_reference(r)}
        refs = {k: _internal_reference(r, f_Id) for k, r in runs.items()}
        forced = {k: f for k, f in refs.items() if f is not None}
        return cls(case_code, runs, posed, forced)

    def label(self, key: str) -> str:
        status = self.runs[key].status
        return method_label(key) + ("" if status == "ok" else f" ({status})")

    def trajectory(self) -> Figure:
        fig = plt.figure(figsize=(6.4, 5.6))
        ax: Any = fig.add_subplot(projection="3d")
        for i, (key, r) in enumerate(self.posed.items()):
            p = _thin(r.target_position)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0, color=_color(key, i), label=self.label(key))
        p_d = _thin(next(iter(self.posed.values())).reference["target_position"])
        ax.plot(p_d[:, 0], p_d[:, 1], p_d[:, 2], "k--", lw=1.0, label="reference")
        ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
        ax.legend(fontsize=7)
        fig.suptitle(f"case {self.case_code}: target trajectory")
        fig.tight_layout()
        return fig

    def pose(self) -> Figure:
        return _pose_error_figure(
            dict(self.posed), f"case {self.case_code}: target pose errors (Eq. 51)"
        )

    def force(self) -> Figure:
        runs, forced = self.runs, self.forced
        errors = {k: forced[k][:, 0] - runs[k].internal_force[:, 0] for k in forced}
        if dwarfed(errors.values()):
            return self.force_per_method(errors)
        fig, (ax_f, ax_e) = plt.subplots(2, 1, figsize=(8.0, 5.6), sharex=True)
        for i, (key, r) in enumerate(runs.items()):
            color = _color(key, i)
            _line(ax_f, r.t, r.internal_force[:, 0], lw=0.8, color=color, label=self.label(key))
            if key in errors:
                _line(ax_e, r.t, errors[key], lw=0.8, color=color)
        if forced:
            key, ref = next(iter(forced.items()))
            _line(ax_f, runs[key].t, ref[:, 0], "k--", lw=1.0, label="f_Id")
        ax_f.set(ylabel="f_1I,x (N)", title=f"case {self.case_code}: internal force x of arm 1")
        ax_e.set(ylabel="f_1Id,x - f_1I,x (N)", xlabel="t (s)")
        ax_f.legend(fontsize=7)
        fig.tight_layout()
        return fig

    def force_per_method(self, errors: Mapping[str, NDArray[np.float64]]) -> Figure:
        """One row per method, each with its own y scale: force (with f_Id) and error."""
        k = len(self.runs)
        fig, axes = plt.subplots(k, 2, figsize=(11.0, 2.2 * k + 0.8), squeeze=False, sharex=True)
        for row, (i, (key, r)) in zip(axes, enumerate(self.runs.items()), strict=True):
            color = _color(key, i)
            _line(row[0], r.t, r.internal_force[:, 0], lw=0.8, color=color)
            if key in self.forced:
                _line(row[0], r.t, self.forced[key][:, 0], "k--", lw=1.0)
                _line(row[1], r.t, errors[key], lw=0.8, color=color)
            row[0].set(ylabel="f_1I,x (N)", title=f"{self.label(key)}: f_1I,x (dashed: f_Id)")
            row[1].set(ylabel="error (N)", title=f"{self.label(key)}: f_1Id,x - f_1I,x")
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        fig.suptitle(f"case {self.case_code}: internal force x of arm 1, one row per method "
                     "(scales differ)")  # fmt: skip
        fig.tight_layout()
        return fig

    def fft(self) -> Figure:
        fig, ax = plt.subplots(figsize=(8.0, 4.0))
        for i, (key, ref) in enumerate(self.forced.items()):
            r = self.runs[key]
            dt = float(np.median(np.diff(r.t)))
            freq, amp = fft_amplitude(ref[:, 0] - r.internal_force[:, 0], dt)
            # DC left out: it is the mean error, not chattering; floor keeps log scale finite
            amp = np.maximum(amp[1:], max(float(amp.max()) * 1e-16, 1e-300))
            _line(ax, freq[1:], amp, lw=0.7, color=_color(key, i), label=self.label(key))
        ax.set_yscale("log")
        ax.set(xlabel="frequency (Hz)", ylabel="amplitude (N)")
        ax.set_title(f"case {self.case_code}: FFT of the x internal-force error of arm 1")
        ax.legend(fontsize=7)
        fig.tight_layout()
        return fig

    def torques(self) -> Figure:
        k = len(self.runs)
        fig, axes = plt.subplots(k, 1, figsize=(8.0, 2.4 * k + 0.6), squeeze=False, sharex=True)
        for ax, (key, r) in zip(axes[:, 0], self.runs.items(), strict=True):
            per_arm = r.n_joints // max(r.n_arms, 1)
            for j in range(per_arm):
                _line(ax, r.t, r.tau[:, j], lw=0.7, label=f"joint {j + 1}")
            ax.set(ylabel="τ (N m)", title=self.label(key))
        axes[0, 0].legend(fontsize=7, ncols=3)
        axes[-1, 0].set_xlabel("t (s)")
        fig.suptitle(f"case {self.case_code}: joint torques of arm 1")
        fig.tight_layout()
        return fig


#: Panels of :func:`long_figures`: title, y label, and the per-window values of a run.
_LONG_PANELS: tuple[tuple[str, str, Callable[[Any], NDArray[np.float64]]], ...] = (
    ("pose position (largest of x, y, z)", "RMS per window [m]",
     lambda wm: wm.pose_rms[:, :3].max(axis=1)),
    ("pose rotation (largest of rx, ry, rz)", "RMS per window [rad]",
     lambda wm: wm.pose_rms[:, 3:].max(axis=1)),
    ("internal-force error |f_Id - f_I|", "RMS per window [N, N m]", lambda wm: wm.force_rms),
    ("closure-inconsistent part |P s|", "RMS per window [rad/s]",
     lambda wm: wm.s_inconsistent_rms),
)  # fmt: skip


def long_figures(
    runs: Sequence[Any], out_dir: str | os.PathLike[str], *, overwrite: bool = False
) -> dict[str, Path]:
    """``<code>_windows.png`` per case code of long-horizon runs: the per-window RMS curves
    (log scale) of every method, one panel per quantity, a dotted line where a run diverged.

    Parameters
    ----------
    runs : sequence of :class:`~spacecoop.experiments.analysis.windows.LongRun`
        Runs without windows (failed) are left out.
    out_dir : path-like
    overwrite : bool, default False

    Returns
    -------
    dict of str to Path
        Per case code, its figure.
    """
    by_code: dict[str, list[Any]] = {}
    for r in runs:
        if r.windows is not None and r.windows.t0.size:
            by_code.setdefault(r.code, []).append(r)
    builders: list[tuple[str, _Builder]] = []
    for code, group in sorted(by_code.items()):
        order = method_order(r.method for r in group)
        group = sorted(group, key=lambda r: (order.index(r.method), r.name))
        builders.append((f"{_slug(code)}_windows.png", _long_builder(code, group)))
    paths = _write_all(out_dir, builders, overwrite)
    return {code: p for code, p in zip(sorted(by_code), paths, strict=True)}


def _long_builder(code: str, runs: Sequence[Any]) -> _Builder:
    def build() -> Figure:
        fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, layout="constrained")
        for ax, (title, ylabel, values) in zip(axes.ravel(), _LONG_PANELS, strict=True):
            drawn = False
            for i, r in enumerate(runs):
                wm = r.windows
                y = np.asarray(values(wm), dtype=np.float64)
                # a window ends where the next starts, the last at the run's last sample
                ends = np.append(wm.t0[1:], max(float(wm.t_end), float(wm.t0[-1])))
                mid = 0.5 * (wm.t0 + ends)
                ok = np.isfinite(y) & (y > 0)
                if not ok.any():
                    continue
                color = _color(r.method, i)
                label = method_label(r.method)
                if wm.divergence_time is not None:
                    label += f" (diverged at {wm.divergence_time:.4g} s)"
                ax.plot(mid[ok], y[ok], "o-", ms=3, color=color, label=label)
                if wm.divergence_time is not None:
                    ax.axvline(wm.divergence_time, color=color, ls=":", lw=1)
                drawn = True
            if drawn:
                ax.set_yscale("log")
            else:
                ax.text(0.5, 0.5, "no run has a joint-space s" if "P s" in title else "no data",
                        ha="center", va="center", transform=ax.transAxes)  # fmt: skip
            ax.set_title(title, fontsize=10)
            ax.set_ylabel(ylabel)
            ax.grid(True, which="both", alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel("window centre t [s]")
        handles, labels = axes[0, 0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncol=min(3, len(labels)))
        fig.suptitle(f"case {code}: RMS per window over the long run")
        return fig

    return build
