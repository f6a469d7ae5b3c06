"""Headless animation of a run: the viewer's 3-D scene as a GIF (Pillow) or an MP4 (ffmpeg).

The MP4 writer uses the ffmpeg binary that the ``imageio-ffmpeg`` package ships (extra
``video``); GIFs need only matplotlib and Pillow.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: frames are only ever written to files

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from ...sim.result import SimulationResult  # noqa: E402
from ._files import check_free, write_atomic  # noqa: E402
from .scene import Scene, arrow_segments, build_scene, find_system  # noqa: E402
from .viewer import _ARM_COLORS, BOX_FACES, _result_file, _run_name  # noqa: E402

__all__ = ["ANIMATION_FILE", "FORMATS", "render_animation", "write_animation"]

ANIMATION_FILE = "animation.gif"
FORMATS = (".gif", ".mp4")


def _faces(corners: np.ndarray) -> list[np.ndarray]:
    return [corners[list(face)] for face in BOX_FACES]


def _set_line(line: Any, pts: np.ndarray) -> None:
    line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])


def render_animation(
    scene: Scene,
    path: Path,
    *,
    fps: int,
    size_px: tuple[int, int] = (640, 540),
    axes: bool = True,
    progress: Callable[[float], None] | None = None,
) -> None:
    """Draw every frame of ``scene`` into ``path`` (.gif or .mp4) at ``fps`` frames per s.

    ``axes=False`` leaves out the axes, ticks and grid: for thumbnails, where their labels
    are unreadable anyway and their text is over half of matplotlib's drawing time."""
    dpi = 80
    fig = plt.figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi)
    try:
        ax: Any = fig.add_subplot(projection="3d")
        lo, hi = scene.bounds()
        ax.set(
            xlim=(lo[0], hi[0]),
            ylim=(lo[1], hi[1]),
            zlim=(lo[2], hi[2]),
            xlabel="x (m)",
            ylabel="y (m)",
            zlabel="z (m)",
        )
        ax.set_box_aspect((1, 1, 1))
        if axes:
            ax.locator_params(nbins=5)
        else:
            ax.set_axis_off()
        ax.view_init(elev=22, azim=-58)
        if np.isfinite(scene.planned_path).any():
            p = scene.planned_path
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "k--", lw=0.8, label="planned")
        p = scene.target_path
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color="#17becf", lw=0.8, label="actual")
        arms = [
            ax.plot(
                [], [], [], "-o", color=_ARM_COLORS[a % 6], lw=2.5, ms=3, mfc="black", mec="black"
            )[0]
            for a in range(scene.arms.shape[1])
        ]
        base = Poly3DCollection(_faces(scene.base[0]), facecolor="0.6", edgecolor="0.3", alpha=0.4)
        ax.add_collection3d(base)
        target = None
        if np.isfinite(scene.target).all():
            target = Poly3DCollection(
                _faces(scene.target[0]), facecolor="#bcbd22", edgecolor="0.3", alpha=0.5
            )
            ax.add_collection3d(target)
        force = ax.plot(
            [], [], [], color="#9400d3", lw=1.5, label=f"force, {scene.force_scale:.3g} m/N"
        )[0]
        ax.legend(loc="upper left", fontsize=7)
        stamp = fig.text(0.02, 0.02, "", fontsize=9)
        status = "" if scene.status == "ok" else f" ({scene.status})"
        fig.suptitle(f"{scene.name}{status}", fontsize=10)
        fig.subplots_adjust(left=0, right=1, bottom=0, top=0.95)
        if path.suffix == ".mp4":
            import imageio_ffmpeg

            matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
            writer: animation.AbstractMovieWriter = animation.FFMpegWriter(fps=fps)
        else:
            writer = animation.PillowWriter(fps=fps)
        with writer.saving(fig, str(path), dpi):
            for f in range(scene.n_frames):
                for a, line in enumerate(arms):
                    _set_line(line, scene.arms[f, a])
                base.set_verts(_faces(scene.base[f]))
                if target is not None:
                    target.set_verts(_faces(scene.target[f]))
                arrows = arrow_segments(scene.ee[f], scene.force[f], scene.force_scale)
                _set_line(force, arrows if arrows.size else np.full((1, 3), np.nan))
                last = f == scene.n_frames - 1 and scene.status != "ok"
                stamp.set_text(f"t = {scene.t[f]:.2f} s" + ("  stopped" if last else ""))
                writer.grab_frame()
                if progress is not None:
                    progress((f + 1) / scene.n_frames)
    finally:
        plt.close(fig)


def write_animation(
    run_dir: str | os.PathLike[str],
    *,
    out: str | os.PathLike[str] | None = None,
    fps: int = 15,
    speed: float = 1.0,
    system: str | None = None,
    size_px: tuple[int, int] = (640, 540),
    overwrite: bool = False,
    progress: Callable[[float], None] | None = None,
) -> Path:
    """Animate the run in ``run_dir`` into ``out`` (default ``run_dir/animation.gif``).

    Parameters
    ----------
    run_dir : path-like
        A run folder holding ``result.h5`` (or the file itself).
    out : path-like, optional
        ``.gif`` or ``.mp4`` (the latter needs ``imageio-ffmpeg``).
    fps : int, default 15
        Frames per second of the file.
    speed : float, default 1
        Simulated seconds per second of playback (2: twice as fast as real time); the frame
        count is ``duration / speed * fps + 1``.
    system : str, optional
        Preset or system file of the plant, if the one the result names cannot be found.
    size_px : (int, int), default (640, 540)
        Width and height of the frames in pixels.
    overwrite : bool, default False
        Replace an existing file; otherwise FileExistsError before anything is drawn.
    progress : callable, optional
        Called with the fraction of frames drawn.

    Raises
    ------
    ValueError
        Bad ``fps``, ``speed`` or file extension; ``imageio-ffmpeg`` missing for ``.mp4``.
    """
    if isinstance(fps, bool) or not isinstance(fps, int) or fps < 1:
        raise ValueError(f"fps must be a whole number >= 1; got {fps!r}")
    if isinstance(speed, bool) or not np.isfinite(speed) or speed <= 0:
        raise ValueError(f"speed must be a positive number; got {speed!r}")
    h5 = _result_file(run_dir)
    path = Path(out) if out is not None else h5.parent / ANIMATION_FILE
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"animation file {path} must end in {' or '.join(FORMATS)}")
    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as exc:
            raise ValueError(
                "an .mp4 needs the ffmpeg that imageio-ffmpeg ships: pip install "
                "'spacecoop[video]' (or write a .gif)"
            ) from exc
    check_free(path, overwrite)
    result = SimulationResult.load(h5)
    duration = float(result.t[-1] - result.t[0]) if result.n_samples else 0.0
    frames = max(2, int(round(duration / speed * fps)) + 1)
    scene = build_scene(
        result, system=find_system(result, system), frames=frames, name=_run_name(result, h5)
    )
    return write_atomic(
        path,
        lambda tmp: render_animation(scene, tmp, fps=fps, size_px=size_px, progress=progress),
        overwrite,
    )
