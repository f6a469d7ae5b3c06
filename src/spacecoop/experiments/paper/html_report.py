"""``report.html``: the reproduction report as one self-contained page with interactive figures.

The same sections as ``report.md`` (:func:`~spacecoop.experiments.paper.report.report_sections`),
rendered from its Markdown, except the figures: per case the methods' pose errors, internal
force and torques as plotly figures (zoom, hover values, legend toggles), the case's
animation GIF and the 3-D trajectory PNG. Where one method dwarfs the others
(:func:`~spacecoop.experiments.viz.figures.dwarfed`) the figure gets one panel per method, or
for the pose errors a log |e| axis. plotly.js is inlined once, so the page needs no network;
the run figures, GIFs and ``case.toml`` files are linked relative to the report folder.
"""

from __future__ import annotations

import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import markdown
import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from ...sim.result import SimulationResult
from ..analysis.metrics import fft_amplitude, pose_errors
from ..viz._files import write_atomic
from ..viz.figures import _envelope, dwarfed, method_label
from .report import RunRecord, report_sections
from .values import AXES

__all__ = ["HTML_REPORT", "case_plots", "write_html_report"]

HTML_REPORT = "report.html"
_COLORS = {"ismc_sign": "#1f77b4", "ismc_sat": "#ff7f0e", "afismc": "#2ca02c"}
_OTHER = ("#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
_UNITS = ("m", "m", "m", "rad", "rad", "rad")
_BUCKETS = 300  # min/max buckets per curve: ~one per pixel of a panel, keeps the page small
_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 1em auto; padding: 0 1em;
       color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; }
td:not(:first-child) { font-variant-numeric: tabular-nums; }
tr:nth-child(even) { background: #f6f6f6; }
img { max-width: 100%; }
code { background: #f2f2f2; padding: 0 2px; }
.plot { width: 100%; }
.gif { display: inline-block; vertical-align: top; margin-right: 1em; }
"""


def _color(key: str, index: int) -> str:
    """The method's colour of the PNG figures; variants (e.g. "afismc-stribeck") get others."""
    return _COLORS.get(key, _OTHER[index % len(_OTHER)])


def _xy(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min/max decimated curve as float32: plotly ships it as a compact typed array.

    Non-finite samples (a log axis's zeros) are dropped first: the envelope would otherwise
    keep every sample."""
    ok = np.isfinite(y)
    x, yy = _envelope(t[ok], y[ok], _BUCKETS)
    return x.astype(np.float32), yy.astype(np.float32)


def _curve(t: np.ndarray, y: np.ndarray, name: str, color: str, **kw: Any) -> go.Scatter:
    """A decimated line trace (``kw``: legendgroup, showlegend, dash)."""
    x, yy = _xy(t, y)
    dash = kw.pop("dash", None)
    line = {"width": 1, "color": color, **({"dash": dash} if dash else {})}
    return go.Scatter(x=x, y=yy, mode="lines", name=name, line=line, **kw)


def _pose_figure(code: str, runs: Mapping[str, SimulationResult]) -> go.Figure:
    errors = {k: pose_errors(r) for k, r in runs.items()}
    logs = [dwarfed(e[:, c] for e in errors.values()) for c in range(6)]
    titles = [
        f"{'|e|' if log else 'e'} {a} ({u}){', log' if log else ''}"
        for a, u, log in zip(AXES, _UNITS, logs, strict=True)
    ]
    fig = make_subplots(rows=2, cols=3, shared_xaxes=True, subplot_titles=titles)
    for i, (key, e) in enumerate(errors.items()):
        for c in range(6):
            y = np.abs(e[:, c]) if logs[c] else e[:, c]
            if logs[c]:  # zeros cannot be drawn on a log axis
                y = np.where(y > 0, y, np.nan)
            trace = _curve(runs[key].t, y, method_label(key), _color(key, i),
                           legendgroup=key, showlegend=c == 0)  # fmt: skip
            fig.add_trace(trace, row=c // 3 + 1, col=c % 3 + 1)
    for c, log in enumerate(logs):
        fig.update_yaxes(
            type="log" if log else "linear", exponentformat="e", row=c // 3 + 1, col=c % 3 + 1
        )
    fig.update_xaxes(title_text="t (s)", row=2)
    fig.update_layout(title=f"case {code}: target pose errors (Eq. 51)", height=520)
    return fig


def _force_figure(code: str, runs: Mapping[str, SimulationResult]) -> go.Figure:
    refs = {
        k: r.reference["internal_force"][:, 0]
        for k, r in runs.items()
        if "internal_force" in r.reference
    }
    errors = {k: refs[k] - r.internal_force[:, 0] for k, r in runs.items() if k in refs}
    split = dwarfed(errors.values())
    keys = list(runs)
    rows = len(keys) if split else 2
    titles = (
        [
            t
            for k in keys
            for t in (f"{method_label(k)}: f_1I,x (N)", f"{method_label(k)}: f_1Id,x - f_1I,x (N)")
        ]
        if split
        else ["f_1I,x (N)", "f_1Id,x - f_1I,x (N)"]
    )
    cols = 2 if split else 1
    fig = make_subplots(
        rows=rows, cols=cols, shared_xaxes=True, subplot_titles=titles, vertical_spacing=0.25 / rows
    )
    for i, (key, r) in enumerate(runs.items()):
        color = _color(key, i)
        cell_f = (i + 1, 1) if split else (1, 1)
        cell_e = (i + 1, 2) if split else (2, 1)
        name = method_label(key)
        fig.add_trace(_curve(r.t, r.internal_force[:, 0], name, color, legendgroup=key), *cell_f)
        if key in errors:
            trace = _curve(r.t, errors[key], name, color, legendgroup=key, showlegend=False)
            fig.add_trace(trace, *cell_e)
    if refs:
        key = next(iter(refs))
        fig.add_trace(_curve(runs[key].t, refs[key], "f_Id", "black", dash="dash"), 1, 1)
    what = "one row per method (scales differ)" if split else "methods overlaid"
    fig.update_layout(
        title=f"case {code}: internal force x of arm 1, {what}", height=max(420, 190 * rows)
    )
    return fig


def _torque_figure(code: str, runs: Mapping[str, SimulationResult]) -> go.Figure:
    keys = list(runs)
    fig = make_subplots(
        rows=len(keys),
        cols=1,
        shared_xaxes=True,
        subplot_titles=[f"{method_label(k)}: τ arm 1 (N m)" for k in keys],
        vertical_spacing=0.25 / len(keys),
    )
    for row, key in enumerate(keys, start=1):
        r = runs[key]
        per_arm = r.n_joints // max(r.n_arms, 1)
        for j in range(per_arm):
            color = _OTHER[j] if j < len(_OTHER) else "#17becf"
            trace = _curve(r.t, r.tau[:, j], f"joint {j + 1}", color, legendgroup=f"j{j}",
                           showlegend=row == 1)  # fmt: skip
            fig.add_trace(trace, row, 1)
    fig.update_layout(
        title=f"case {code}: joint torques of arm 1, one panel per method",
        height=max(360, 170 * len(keys)),
    )
    return fig


def _fft_figure(code: str, runs: Mapping[str, SimulationResult]) -> go.Figure | None:
    fig = go.Figure()
    for i, (key, r) in enumerate(runs.items()):
        if "internal_force" not in r.reference or r.n_samples < 4:
            continue
        err = r.reference["internal_force"][:, 0] - r.internal_force[:, 0]
        freq, amp = fft_amplitude(err, float(np.median(np.diff(r.t))))
        # DC left out: it is the mean error, not chattering; log axis needs amp > 0
        amp = np.where(amp[1:] > 0, amp[1:], np.nan)
        fig.add_trace(_curve(freq[1:], amp, method_label(key), _color(key, i)))
    if not fig.data:
        return None
    fig.update_yaxes(type="log", title_text="amplitude (N)", exponentformat="e")
    fig.update_xaxes(title_text="frequency (Hz)")
    fig.update_layout(title=f"case {code}: FFT of the x internal-force error of arm 1", height=380)
    return fig


def case_plots(code: str, runs: Mapping[str, SimulationResult]) -> list[go.Figure]:
    """The interactive figures of one case: pose errors, internal force, FFT, torques."""
    runs = {k: r for k, r in runs.items() if r.n_samples > 0}
    if not runs:
        return []
    posed = {
        k: r
        for k, r in runs.items()
        if {"target_position", "target_quaternion"} <= r.reference.keys()
    }
    out = [_pose_figure(code, posed)] if posed else []
    out.append(_force_figure(code, runs))
    fft = _fft_figure(code, runs)
    out += [fft] if fft is not None else []
    out.append(_torque_figure(code, runs))
    return out


def _figure_html(fig: go.Figure, div_id: str) -> str:
    fig.update_layout(margin={"l": 50, "r": 10, "t": 60, "b": 40}, hovermode="x unified")
    return pio.to_html(
        fig,
        include_plotlyjs=False,
        full_html=False,
        div_id=div_id,
        config={"responsive": True},
        default_width="100%",
    )


def _img(path: str | os.PathLike[str], cls: str = "") -> str:
    p = html.escape(Path(path).as_posix(), quote=True)
    alt = html.escape(Path(path).stem, quote=True)
    return f'<img src="{p}" alt="{alt}" loading="lazy"{f" class={cls!r}" if cls else ""}>'


def _figures_html(
    runs: Sequence[RunRecord],
    results: Mapping[str, Mapping[str, SimulationResult]],
    case_figures: Mapping[str, Sequence[str | os.PathLike[str]]],
) -> str:
    out = [
        "<h2>Figures</h2>",
        "<p>Interactive: drag to zoom, double-click to reset, hover for values, click a "
        "legend entry to hide a method. <code>spacecoop view RUN_DIR</code> opens the 3-D "
        "viewer of any run.</p>",
    ]
    for code in dict.fromkeys([*case_figures, *results]):
        out.append(f"<h3>Case {html.escape(code)}</h3>")
        files = [Path(p) for p in case_figures.get(code, [])]
        pictures = [p for p in files if p.suffix == ".gif" or p.stem.endswith("_trajectory")]
        if pictures:
            out.append(
                "<div>"
                + "".join(f'<span class="gif">{_img(p)}</span>' for p in pictures)
                + "</div>"
            )
        plots = case_plots(code, results.get(code, {}))
        for k, fig in enumerate(plots):
            out.append(f'<div class="plot">{_figure_html(fig, f"fig-{code}-{k}")}</div>')
        if not plots:  # no result to plot: the static figures at least
            out += [_img(p) for p in files if p not in pictures]
    for r in runs:
        if r.figures:
            out.append(f"<details><summary>Figures of {html.escape(r.name)}</summary>")
            out += [_img(p) for p in r.figures]
            out.append("</details>")
    return "\n".join(out)


def write_html_report(
    out_dir: str | os.PathLike[str],
    runs: Sequence[RunRecord],
    results: Mapping[str, Mapping[str, SimulationResult]],
    *,
    extra_sections: list[str] | None = None,
    case_figures: Mapping[str, Sequence[str | os.PathLike[str]]] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``out_dir/report.html``.

    Parameters
    ----------
    out_dir : path-like
        Report folder; figure and case-file paths are relative to it.
    runs : sequence of RunRecord
        As for :func:`~spacecoop.experiments.paper.report.write_report`.
    results : mapping of case code to mapping of method key to SimulationResult
        The runs of each case to plot (method keys as in the case figures).
    extra_sections : list of str, optional
        Markdown appended at the end (the Φ sweep).
    case_figures : mapping of case code to paths, optional
        The case's static figures (PNG, GIF) relative to ``out_dir``: the GIF and the 3-D
        trajectory are shown, the rest are replaced by the interactive figures.
    overwrite : bool, default False
        Replace an existing page; otherwise FileExistsError.
    """
    path = Path(out_dir) / HTML_REPORT
    case_figures = case_figures or {}
    body = []
    for key, md in report_sections(runs, extra_sections=extra_sections, case_figures=case_figures):
        if key == "figures":
            body.append(_figures_html(runs, results, case_figures))
        else:
            body.append(markdown.markdown(md, extensions=["tables"], output_format="html"))
    page = "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            "<title>spacecoop: reproduction of Li et al., Sensors 2024</title>",
            f"<style>{_STYLE}</style>",
            f'<script type="text/javascript">{get_plotlyjs()}</script>',
            "</head><body>",
            *body,
            "</body></html>",
        ]
    )

    def write(tmp: Path) -> None:
        tmp.write_text(page, encoding="utf-8")

    return write_atomic(path, write, overwrite)
