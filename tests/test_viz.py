"""The 3-D scene, ``spacecoop view``, ``spacecoop animate`` and the HTML report, headless.

The pages themselves are opened in Chromium by ``test_browser.py``.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from _helpers import quat_to_rot
from _viz_runs import DURATION_S, short_run
from numpy.testing import assert_allclose
from PIL import Image

from spacecoop.cli import main
from spacecoop.experiments.cases import case_names, load_case
from spacecoop.experiments.run.runner import simulate_case
from spacecoop.experiments.viz.figures import dwarfed
from spacecoop.experiments.viz.scene import (
    arrow_segments,
    body_box,
    box_corners,
    build_scene,
    find_system,
)
from spacecoop.experiments.viz.viewer import scene_figure, write_view
from spacecoop.model.io import dumps_system, loads_system
from spacecoop.model.presets import load_preset
from spacecoop.model.system import Base, ValidationError
from spacecoop.sim import SimulationResult


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return short_run(tmp_path_factory.mktemp("viz"))


@pytest.fixture(scope="module")
def result(run_dir: Path) -> SimulationResult:
    return SimulationResult.load(run_dir / "result.h5")


def _corner_set(c: np.ndarray) -> set[tuple[float, ...]]:
    return {tuple(np.round(row, 9)) for row in c}


def test_box_from_inertia_is_the_uniform_box() -> None:
    # solid box of edges (a, b, c): I_xx = m (b^2 + c^2) / 12, cyclically (any statics text)
    m, edges = 2.0, np.array([0.3, 0.5, 0.7])
    a, b, c = edges
    inertia = m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    size, R = body_box(Base(mass=m, inertia=inertia))
    assert_allclose(np.sort(size), edges, rtol=1e-12)
    # the same box turned by R0: its inertia is R0 I R0^T and its corners turn with it
    ang = 0.7
    R0 = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    size_r, R_r = body_box(Base(mass=m, inertia=R0 @ inertia @ R0.T))
    got = box_corners(np.eye(4), np.zeros(3), size_r, R_r)
    want = box_corners(np.eye(4), np.zeros(3), edges, R0)
    assert _corner_set(got) == _corner_set(want)


def test_box_given_in_the_system_file() -> None:
    paper = load_preset("paper")
    assert_allclose(paper.base.box, [1.0, 1.0, 0.6])
    size, R = body_box(paper.base)
    assert_allclose(size, [1.0, 1.0, 0.6]) and assert_allclose(R, np.eye(3))
    assert paper.target is not None and paper.target.box is None
    assert loads_system(dumps_system(paper)) == paper  # box survives the TOML round trip
    assert loads_system(dumps_system(paper)).base.box is not None


@pytest.mark.parametrize(
    ("box", "expect"),
    [([1.0, 0.0, 1.0], "box must be three positive edge lengths"), ([1.0, 2.0], "box must be")],
)
def test_bad_box_is_refused_naming_the_field(box: list[float], expect: str) -> None:
    with pytest.raises(ValidationError, match=expect):
        Base(mass=1.0, inertia=np.eye(3), box=box)
    text = dumps_system(load_preset("paper"))
    bad, n = re.subn(r"^box = .*$", f"box = {box}", text, count=1, flags=re.M)
    assert n == 1
    with pytest.raises(ValueError, match=r"base: .*box"):
        loads_system(bad, source="bad.toml")


def test_scene_geometry(result: SimulationResult) -> None:
    scene = build_scene(result, frames=20)
    assert scene.n_frames == 20 and scene.index[-1] == result.n_samples - 1
    # Table 1's initial joint angles put the end effectors at (+-0.2991, 0.0008, 0.6024) m
    # (README, "Choices": modified DH); the run starts on the reference with the base at rest
    ee0 = scene.arms[0, :, -1]
    assert_allclose(np.sort(ee0[:, 0]), [-0.2991, 0.2991], atol=2e-3)
    assert_allclose(ee0[:, 1:], [[0.0008, 0.6024]] * 2, atol=2e-3)
    # links are rigid: every drawn segment keeps its length while the joints move
    seg = np.linalg.norm(np.diff(scene.arms, axis=2), axis=3)
    assert np.ptp(seg, axis=0).max() < 1e-9
    assert np.abs(scene.arms[-1] - scene.arms[0]).max() > 1e-4  # but the arms do move
    # the target box is centred on the stored target frame (com at the frame origin)
    assert_allclose(scene.target.mean(axis=1), result.target_position[scene.index], atol=1e-12)
    assert_allclose(scene.base.mean(axis=1), result.base_position[scene.index], atol=1e-12)
    # the stated arrow scale draws the largest force at most 0.3 m, and not below 0.03 m
    peak = np.linalg.norm(result.ee_wrench[:, :, :3], axis=2).max() * scene.force_scale
    assert 0.03 <= peak <= 0.3
    assert scene.pose_error is not None and scene.pose_error.shape == (result.n_samples, 6)
    assert scene.force_error is not None and scene.force_error.shape == (result.n_samples, 12)
    # the panels' values, from the stored signals by hand: position = planned - measured
    # target position; attitude = the vee of the skew part of R_d R^T (equal to the rotation
    # vector to O(angle^3): the angles here are < 1e-3 rad); force = the case's f_Id - f_I
    ref = result.reference
    assert_allclose(
        scene.pose_error[:, :3], ref["target_position"] - result.target_position, rtol=0, atol=0
    )
    for k in (0, result.n_samples // 2, result.n_samples - 1):
        R = quat_to_rot(ref["target_quaternion"][k]) @ quat_to_rot(result.target_quaternion[k]).T
        vee = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        assert_allclose(scene.pose_error[k, 3:], vee, rtol=0, atol=1e-12)
    assert 1e-9 < np.abs(scene.pose_error).max() < 1e-3  # the run tracks, with some error
    f_Id = load_case("A-afismc-none").f_Id
    assert_allclose(scene.force_error, f_Id[None, :] - result.internal_force, rtol=0, atol=0)


def test_arrow_segments_point_along_the_vector() -> None:
    pts = arrow_segments(np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, 10.0, 0.0]]), 0.01)
    assert_allclose(pts[0], [1, 2, 3]) and assert_allclose(pts[1], [1, 2.1, 3])
    assert np.isnan(pts[2]).all()
    assert_allclose(pts[4], [1, 2.1, 3])  # the head's strokes meet at the tip
    assert arrow_segments(np.zeros((1, 3)), np.zeros((1, 3)), 1.0).shape == (0, 3)


def test_dwarfed() -> None:
    t = np.linspace(0, 1, 100)
    small, big = 0.5 * np.sin(9 * t), 40.0 * np.sign(np.sin(90 * t))
    assert dwarfed([small, big]) and not dwarfed([small, 2 * small])
    assert not dwarfed([big]) and not dwarfed([big, np.zeros(100)])


def test_find_system_from_config_or_given(result: SimulationResult, tmp_path: Path) -> None:
    assert find_system(result) == load_preset("paper")
    bad = dataclasses.replace(result, config='[case.plant]\nsystem = "gone.toml"\n')
    with pytest.raises(ValueError, match=r"'gone.toml' is neither a preset .*--system"):
        find_system(bad)
    assert find_system(bad, "paper") == load_preset("paper")
    with pytest.raises(ValueError, match="has 12 joints on 2 arms but the result has"):
        find_system(dataclasses.replace(result, q=result.q[:, :6], qd=result.qd[:, :6],
                                        tau=result.tau[:, :6]), "paper")  # fmt: skip


def test_view_command(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", str(run_dir), "--frames", "12"]) == 0
    page = run_dir / "view.html"
    text = page.read_text(encoding="utf-8")
    # self-contained: plotly.js inline, nothing fetched from a server
    assert "plotly.js v" in text and not re.search(r'<script[^>]*src="https?:', text)
    assert text.count('"name":"11"') == 1 and '"name":"12"' not in text  # 12 frames
    assert "EE force (" in text and " m per N)" in text
    assert main(["view", str(run_dir)]) == 2  # never silently replaced
    assert "already exists; pass --force" in capsys.readouterr().err
    assert main(["view", str(run_dir), "--frames", "5", "--force"]) == 0
    assert '"name":"5"' not in page.read_text(encoding="utf-8")
    assert main(["view", str(run_dir / "nowhere")]) == 2
    assert "expected a run folder holding result.h5" in capsys.readouterr().err


def test_animate_command(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gif = tmp_path / "a.gif"
    argv = ["animate", str(run_dir), "--out", str(gif), "--fps", "10", "--speed", "0.1"]
    assert main(argv) == 0
    with Image.open(gif) as im:
        # duration / speed * fps + 1 frames: the run's 0.299 s at 0.1 s per s and 10 frames/s
        duration = DURATION_S - 0.001
        assert im.n_frames == round(duration / 0.1 * 10) + 1
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"), dtype=int)
    assert (np.abs(first - last).sum(axis=2) > 30).sum() > 20  # the robot moved
    assert main(argv) == 2 and "already exists" in capsys.readouterr().err
    assert main(["animate", str(run_dir), "--out", str(tmp_path / "a.avi")]) == 2
    assert "must end in .gif or .mp4" in capsys.readouterr().err
    assert main(["animate", str(run_dir), "--out", str(tmp_path / "b.gif"), "--fps", "0"]) == 2
    assert "fps must be a whole number >= 1" in capsys.readouterr().err


def test_animate_mp4(run_dir: Path, tmp_path: Path) -> None:
    pytest.importorskip("imageio_ffmpeg", reason="the video extra is not installed")
    mp4 = tmp_path / "a.mp4"
    argv = ["animate", str(run_dir), "--out", str(mp4), "--fps", "5", "--speed", "0.3"]
    assert main(argv) == 0
    assert mp4.read_bytes()[4:8] == b"ftyp"  # an ISO media file


def test_viewer_shows_where_a_diverged_run_stopped(
    result: SimulationResult, tmp_path: Path
) -> None:
    k = result.n_samples // 2
    msg = f"loop closure 2.1 mm at t = {result.t[k - 1]:.6g} s"
    part = dataclasses.replace(result.truncated(k), status="diverged", message=msg)
    run = tmp_path / "div"
    run.mkdir()
    part.save(run / "result.h5")
    scene = build_scene(part, frames=50)
    assert scene.index[-1] == k - 1 and scene.status == "diverged"
    text = write_view(run, frames=8).read_text(encoding="utf-8")
    assert "DIVERGED: " + msg in text and "stopped at t = " in text


@pytest.mark.slow
@pytest.mark.parametrize("name", case_names())
def test_scene_of_every_registered_case(name: str) -> None:
    case = load_case(name)
    res = simulate_case(case, 0.02)
    scene = build_scene(res, frames=5)
    assert np.isfinite(scene.arms).all() and np.isfinite(scene.base).all()
    fig = scene_figure(scene)
    assert len(fig.frames) == scene.n_frames


def test_dwarfed_methods_get_their_own_panels(tmp_path: Path) -> None:
    from test_report import K, fake_result

    from spacecoop.experiments.paper.html_report import case_plots
    from spacecoop.experiments.viz.figures import case_figures

    # the sign law chatters at +-40 N, AFISMC at +-0.1 N: overlaid, AFISMC would be a flat line
    results = {"ismc_sign": fake_result(0, 40.0), "afismc": fake_result(1, 0.1)}
    pose, force, fft, torques = case_plots("C5", results)
    assert "one row per method" in force.layout.title.text
    assert {t.xaxis for t in force.data} >= {"x", "x2", "x3", "x4"}  # 2 methods x 2 panels
    for fig in (pose, force, fft, torques):
        assert all(len(t.x) <= 2 * 300 < K for t in fig.data), fig.layout.title.text
    similar = {"ismc_sign": fake_result(0, 0.2), "afismc": fake_result(1, 0.1)}
    assert "methods overlaid" in case_plots("B", similar)[1].layout.title.text
    # the PNG of the case splits the same way: one row per method is the wider figure
    (split,) = [p for p in case_figures(results, tmp_path, case_code="C5") if "force.png" in p.name]
    (overlaid,) = [p for p in case_figures(similar, tmp_path, case_code="B")
                   if "force.png" in p.name]  # fmt: skip
    with Image.open(split) as a, Image.open(overlaid) as b:
        assert a.size[0] > b.size[0]
