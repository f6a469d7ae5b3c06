"""The interactive viewer of a run: ``RUN_DIR/view.html``, one self-contained plotly page.

Left, the 3-D scene (:mod:`.scene`): the base and the target as boxes, each arm as a chain
of segments with its joints, the end-effector forces and moments as arrows at a stated
scale, the planned and the actual target path. A time slider and play/pause step through
the frames. Right, the Eq. 51 pose errors and the internal-force errors f_Id - f_I (Eq.
17-19) over the whole run, with a cursor at the current frame. plotly.js is inlined, so the
page opens with no network. A run that diverged is drawn up to its last sample and marked.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from ...sim.result import SimulationResult
from ..paper.values import AXES
from ._files import check_free, write_atomic
from .figures import _envelope
from .scene import DEFAULT_FRAMES, Scene, arrow_segments, build_scene, find_system

__all__ = ["VIEW_FILE", "scene_figure", "write_view"]

VIEW_FILE = "view.html"
BOX_FACES = ((0, 2, 6, 4), (1, 3, 7, 5), (0, 1, 5, 4), (2, 3, 7, 6), (0, 1, 3, 2), (4, 5, 7, 6))
#: Triangles (i, j, k) of the 6 box faces, corners numbered as in :func:`.scene.box_corners`.
_TRI = np.array([(a, b, c) for a, b, c, d in BOX_FACES] + [(a, c, d) for a, b, c, d in BOX_FACES])
_ARM_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")
_XYZ = ("#d62728", "#2ca02c", "#1f77b4")
_BUCKETS = 600  # min/max buckets per 2-D curve: about one per pixel of the panel


def _line3d(p: np.ndarray, **kw: Any) -> go.Scatter3d:
    return go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], **kw)


def _arms(scene: Scene, f: int) -> list[go.Scatter3d]:
    return [
        _line3d(
            scene.arms[f, a],
            mode="lines+markers",
            name=f"arm {a + 1}",
            line={"width": 6, "color": _ARM_COLORS[a % 6]},
            marker={"size": 4, "color": "black"},
            legendgroup="arms",
        )
        for a in range(scene.arms.shape[1])
    ]


def _box(corners: np.ndarray, name: str, color: str) -> go.Mesh3d:
    return go.Mesh3d(
        x=corners[:, 0],
        y=corners[:, 1],
        z=corners[:, 2],
        i=_TRI[:, 0],
        j=_TRI[:, 1],
        k=_TRI[:, 2],
        color=color,
        opacity=0.45,
        flatshading=True,
        name=name,
        showlegend=True,
    )


def _arrows(scene: Scene, f: int, moment: bool) -> go.Scatter3d:
    vec, scale = (scene.moment, scene.moment_scale) if moment else (scene.force, scene.force_scale)
    pts = arrow_segments(scene.ee[f], vec[f], scale)
    if pts.size == 0:  # keep the trace (frames address it by index) but draw nothing
        pts = np.full((1, 3), np.nan)
    unit = "N m" if moment else "N"
    what = "moment" if moment else "force"
    return _line3d(
        pts,
        mode="lines",
        name=f"EE {what} ({_num(scale)} m per {unit})",
        line={"width": 5, "color": "#ff7f0e" if moment else "#9400d3"},
    )


def _num(x: float) -> str:
    return f"{x:.3g}"


def _dynamic(scene: Scene, f: int) -> list[Any]:
    """The traces a frame replaces, in the order of :func:`scene_figure`'s ``dynamic``."""
    out: list[Any] = _arms(scene, f) + [_box(scene.base[f], "base", "#7f7f7f")]
    if np.isfinite(scene.target).all():
        out.append(_box(scene.target[f], "target", "#bcbd22"))
    out += [_arrows(scene, f, False), _arrows(scene, f, True)]
    return out


def _panels(scene: Scene) -> list[tuple[str, np.ndarray, list[str], str]]:
    """Right-hand panels: (title, columns (K, c), trace names, unit)."""
    out = []
    if scene.pose_error is not None:
        out.append(
            (
                "target position error x_d - x (x red, y green, z blue)",
                scene.pose_error[:, :3],
                list(AXES[:3]),
                "m",
            )
        )
        out.append(
            (
                "target attitude error, rotation vector (x red, y green, z blue)",
                scene.pose_error[:, 3:],
                list(AXES[3:]),
                "rad",
            )
        )
    if scene.force_error is not None:
        m = scene.force_error.shape[1] // 6
        for what, off, unit in (("force", 0, "N"), ("moment", 3, "N m")):
            cols = [6 * a + off + c for a in range(m) for c in range(3)]
            names = [f"arm {a + 1} {'xyz'[c]}" for a in range(m) for c in range(3)]
            title = f"internal {what} error f_Id - f_I (arm 1 solid, arm 2 dotted)"
            out.append((title, scene.force_error[:, cols], names, unit))
    return out


def _range(y: np.ndarray) -> list[float]:
    finite = y[np.isfinite(y)]
    if not finite.size:
        return [-1.0, 1.0]
    lo, hi = float(finite.min()), float(finite.max())
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1e-12)
    return [lo - pad, hi + pad]


def _cursor(t: float, yr: list[float]) -> go.Scatter:
    return go.Scatter(
        x=[t, t],
        y=yr,
        mode="lines",
        line={"color": "black", "width": 1},
        showlegend=False,
        hoverinfo="skip",
        name="now",
    )


def scene_figure(scene: Scene) -> go.Figure:
    """The viewer's plotly figure with one animation frame per scene frame."""
    panels = _panels(scene)
    fig = _grid(panels)
    _add_paths(fig, scene)
    first = len(fig.data)
    for tr in _dynamic(scene, 0):
        fig.add_trace(tr, 1, 1)
    dynamic = list(range(first, len(fig.data)))
    yranges = _add_panels(fig, scene, panels)
    cursor_at = len(fig.data)
    for r, yr in enumerate(yranges, start=1):
        fig.add_trace(_cursor(float(scene.t[0]), yr), r, 2)
    cursors = list(range(cursor_at, len(fig.data)))
    fig.update_xaxes(title_text="t (s)", row=max(len(panels), 1), col=2)
    frames = []
    for f in range(scene.n_frames):
        t = float(scene.t[f])
        data = _dynamic(scene, f) + [_cursor(t, yr) for yr in yranges]
        frames.append(go.Frame(name=str(f), data=data, traces=dynamic + cursors))
    fig.frames = frames
    lo, hi = scene.bounds()
    axes = {
        k: {"range": [float(lo[i]), float(hi[i])], "title": f"{k[0]} (m)"}
        for i, k in enumerate(("xaxis", "yaxis", "zaxis"))
    }
    fig.update_scenes(aspectmode="cube", camera={"eye": {"x": 1.4, "y": -1.6, "z": 0.9}}, **axes)
    _add_controls(fig, scene)
    return fig


def _grid(panels: list[tuple[str, np.ndarray, list[str], str]]) -> go.Figure:
    """The empty figure: the 3-D scene on the left over all rows, one panel per row right."""
    rows = max(len(panels), 1)
    specs: list[list[dict[str, Any] | None]] = [[{"type": "scene", "rowspan": rows}, {}]]
    specs += [[None, {}] for _ in range(rows - 1)]
    titles = [""] + [p[0] for p in panels] if panels else ["", "no reference stored"]
    return make_subplots(
        rows=rows,
        cols=2,
        column_widths=[0.55, 0.45],
        specs=specs,
        subplot_titles=titles,
        shared_xaxes=True,
        horizontal_spacing=0.06,
        vertical_spacing=0.07,
    )


def _add_paths(fig: go.Figure, scene: Scene) -> None:
    """The planned (if stored) and the actual target path, and where a failed run stopped."""
    planned = scene.planned_path
    if np.isfinite(planned).any():
        fig.add_trace(
            _line3d(
                planned,
                mode="lines",
                name="planned target path",
                line={"color": "black", "width": 3, "dash": "dash"},
            ),
            1,
            1,
        )
    fig.add_trace(
        _line3d(
            scene.target_path,
            mode="lines",
            name="actual target path",
            line={"color": "#17becf", "width": 3},
        ),
        1,
        1,
    )
    if scene.status != "ok":
        end = scene.target_path[-1:]
        fig.add_trace(
            _line3d(
                end,
                mode="markers+text",
                text=[f"stopped at t = {scene.sample_t[-1]:.4g} s"],
                name=f"run {scene.status}",
                marker={"size": 8, "color": "red", "symbol": "x"},
            ),
            1,
            1,
        )


def _add_panels(
    fig: go.Figure, scene: Scene, panels: list[tuple[str, np.ndarray, list[str], str]]
) -> list[list[float]]:
    """The error curves of every panel (min/max envelopes); returns each panel's y range."""
    yranges = []
    for r, (_, cols, names, unit) in enumerate(panels, start=1):
        for c, nm in enumerate(names):
            x, y = _envelope(scene.sample_t, cols[:, c], _BUCKETS)
            color = _XYZ[c % 3]
            dash = "solid" if c < 3 else ("dot" if c < 6 else "dash")
            fig.add_trace(
                go.Scatter(
                    x=x,
                    y=y,
                    mode="lines",
                    name=nm,
                    legendgroup=f"p{r}",
                    line={"width": 1, "color": color, "dash": dash},
                    showlegend=False,
                ),
                r,
                2,
            )
        yr = _range(cols)
        yranges.append(yr)
        fig.update_yaxes(title_text=unit, range=yr, exponentformat="e", row=r, col=2)
    return yranges


def _add_controls(fig: go.Figure, scene: Scene) -> None:
    """Title, legend, the time slider and the play / pause buttons."""
    anim = {
        "mode": "immediate",
        "frame": {"duration": 0, "redraw": True},
        "transition": {"duration": 0},
    }
    steps = [
        {"method": "animate", "label": f"{float(t):.3g}", "args": [[str(f)], anim]}
        for f, t in enumerate(scene.t)
    ]
    play = {**anim, "frame": {"duration": 60, "redraw": True}, "fromcurrent": True}
    status = "" if scene.status == "ok" else f" — {scene.status.upper()}: {scene.message}"
    fig.update_layout(
        title={"text": f"{scene.name}{status}", "x": 0.01, "y": 0.99},
        height=760,
        margin={"l": 10, "r": 10, "t": 90, "b": 10},
        uirevision="view",
        legend={"orientation": "h", "x": 0.0, "y": 1.0, "yanchor": "bottom", "font": {"size": 11}},
        # one label per frame would be an unreadable row: hide them, show the current time
        sliders=[
            {
                "active": 0,
                "steps": steps,
                "x": 0.02,
                "len": 0.5,
                "y": -0.02,
                "font": {"color": "rgba(0,0,0,0)"},
                "tickcolor": "rgba(0,0,0,0)",
                "currentvalue": {
                    "prefix": "t = ",
                    "suffix": " s",
                    "font": {"size": 13, "color": "#333"},
                },
                "pad": {"t": 30},
            }
        ],
        updatemenus=[
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.02,
                "y": -0.02,
                "xanchor": "right",
                "yanchor": "top",
                "showactive": False,
                "buttons": [
                    {"label": "play", "method": "animate", "args": [None, play]},
                    {
                        "label": "pause",
                        "method": "animate",
                        "args": [[None], {**anim, "mode": "immediate"}],
                    },
                ],
            }
        ],
    )


def write_view(
    run_dir: str | os.PathLike[str],
    *,
    out: str | os.PathLike[str] | None = None,
    system: str | None = None,
    frames: int = DEFAULT_FRAMES,
    overwrite: bool = False,
) -> Path:
    """Write the viewer page of the run in ``run_dir`` (which holds ``result.h5``).

    Parameters
    ----------
    run_dir : path-like
        A run folder, or a ``result.h5`` file.
    out : path-like, optional
        Page to write; default ``run_dir/view.html``.
    system : str, optional
        Preset name or system file of the plant, if the one the result names cannot be found.
    frames : int, default :data:`.scene.DEFAULT_FRAMES`
        Animation frames, spread evenly over the run.
    overwrite : bool, default False
        Replace an existing page; otherwise FileExistsError before anything is computed.

    Returns
    -------
    Path
        The page.
    """
    h5 = _result_file(run_dir)
    path = Path(out) if out is not None else h5.parent / VIEW_FILE
    check_free(path, overwrite)
    result = SimulationResult.load(h5)
    scene = build_scene(
        result, system=find_system(result, system), frames=frames, name=_run_name(result, h5)
    )
    fig = scene_figure(scene)

    def write(tmp: Path) -> None:
        fig.write_html(
            tmp,
            include_plotlyjs=True,
            include_mathjax=False,
            full_html=True,
            div_id="view",
            auto_play=False,
            config={"responsive": True},
        )

    return write_atomic(path, write, overwrite)


def _result_file(run_dir: str | os.PathLike[str]) -> Path:
    """``run_dir/result.h5`` (or ``run_dir`` if it is the file); FileNotFoundError if absent."""
    p = Path(run_dir)
    h5 = p if p.is_file() else p / "result.h5"
    if not h5.is_file():
        raise FileNotFoundError(f"{h5} not found: expected a run folder holding result.h5")
    return h5


def _run_name(result: SimulationResult, h5: Path) -> str:
    case = result.config_dict().get("case")
    return str(case.get("name")) if isinstance(case, dict) and case.get("name") else h5.parent.name
