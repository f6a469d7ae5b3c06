"""Tests of spacecoop.experiments.analysis.metrics (Eq. 51, FFT of Figures 9/12, chattering)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from _helpers import quat_to_rot
from hypothesis import given, settings
from hypothesis import strategies as st

from spacecoop.experiments.analysis.metrics import (
    METRIC_COLUMNS,
    chattering_index,
    fft_amplitude,
    internal_force_errors,
    metrics_rows,
    pose_errors,
    quaternion_error_rotvec,
    summary,
    write_metrics_csv,
)
from spacecoop.experiments.paper.values import reported_errors
from spacecoop.sim.result import SimulationResult

DT = 1e-3
REF = {"target_position": (3,), "target_quaternion": (4,), "internal_force": (12,)}


def quat_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.r_[math.cos(angle / 2), math.sin(angle / 2) * axis]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return np.r_[aw * bw - av @ bv, aw * bv + bw * av + np.cross(av, bv)]


def helix_result(K: int = 2001) -> SimulationResult:
    """A run whose target sits exactly on an Eq. 50 helix with a fixed tilted attitude."""
    r = SimulationResult.allocate(K, n=12, m=2, reference_shapes=REF)
    t = np.arange(K) * DT
    r.t[:] = t
    p_d = np.c_[0.1 * np.sin(2 * t), 0.01 * t, 0.1 * np.cos(2 * t) + 0.5]
    r.reference["target_position"][:] = p_d
    r.target_position[:] = p_d
    q_d = quat_axis_angle([1.0, 2.0, -0.5], 0.7)
    r.reference["target_quaternion"][:] = q_d
    r.target_quaternion[:] = q_d
    return r


def test_constant_offset_and_small_z_rotation_give_exactly_those_errors() -> None:
    r = helix_result()
    offset = np.array([1e-3, -2e-4, 3e-5])
    r.target_position[:] -= offset  # actual = reference - offset, so e = x_d - x = +offset
    alpha = 2e-4
    q_d = r.reference["target_quaternion"][0]
    # R = Rz(-alpha) R_d gives R_d R^T = Rz(alpha) in the inertial frame
    r.target_quaternion[:] = quat_mul(quat_axis_angle([0, 0, 1], -alpha), q_d)
    e = pose_errors(r)
    assert e.shape == (r.n_samples, 6)
    np.testing.assert_allclose(e[:, :3], np.broadcast_to(offset, (r.n_samples, 3)), atol=1e-16)
    want = np.broadcast_to([0.0, 0.0, alpha], (r.n_samples, 3))
    np.testing.assert_allclose(e[:, 3:], want, rtol=1e-10, atol=1e-15)
    stats = summary(e)
    np.testing.assert_allclose(stats["mean"], np.r_[offset, 0, 0, alpha], rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(stats["rms"], np.abs(stats["mean"]), rtol=1e-10, atol=1e-15)


def test_zero_error_on_the_reference() -> None:
    np.testing.assert_allclose(pose_errors(helix_result()), 0.0, atol=1e-15)


def test_attitude_error_large_angle_and_quaternion_sign() -> None:
    axis = np.array([0.3, -0.4, 0.5])
    angle = 2.9  # beyond pi/2 where the skew part alone would underestimate
    q_err = quat_axis_angle(axis, angle)
    q = quat_axis_angle([0.0, 1.0, 0.0], 0.4)
    q_d = quat_mul(q_err, q)
    want = axis / np.linalg.norm(axis) * angle
    for sign_d, sign in ((1, 1), (-1, 1), (1, -1)):
        got = quaternion_error_rotvec((sign_d * q_d)[None], (sign * q)[None])[0]
        np.testing.assert_allclose(got, want, rtol=1e-12)


@settings(derandomize=True, max_examples=50, deadline=None)
@given(
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 1e-3
    ),
    st.floats(1e-8, 1e-3),
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
        lambda v: np.linalg.norm(v) > 1e-2
    ),
)
def test_small_angle_error_is_vee_of_skew_part(axis: list, angle: float, q_raw: list) -> None:
    q = np.array(q_raw) / np.linalg.norm(q_raw)
    q_d = quat_mul(quat_axis_angle(axis, angle), q)
    A = quat_to_rot(q_d) @ quat_to_rot(q).T
    S = 0.5 * (A - A.T)
    vee = np.array([S[2, 1], S[0, 2], S[1, 0]])
    got = quaternion_error_rotvec(q_d[None], q[None])[0]
    np.testing.assert_allclose(got, vee, atol=angle**3 + 1e-15)
    assert np.linalg.norm(got) == pytest.approx(angle, rel=1e-6)


def test_missing_reference_raises() -> None:
    r = SimulationResult.allocate(5, n=12, m=2)
    with pytest.raises(ValueError, match="target_position"):
        pose_errors(r)
    r = SimulationResult.allocate(5, n=12, m=2, reference_shapes={"target_position": (3,)})
    with pytest.raises(ValueError, match="target_quaternion"):
        pose_errors(r)


def test_summary_of_a_sinusoid() -> None:
    t = np.arange(4000) * DT  # 4 s: whole periods of 2 Hz
    c, A = 3e-5, 2e-5
    e = np.c_[A * np.sin(2 * np.pi * 2 * t), c + A * np.sin(2 * np.pi * 2 * t)]
    stats = summary(e)
    np.testing.assert_allclose(stats["mean"], [0.0, c], atol=1e-18)
    np.testing.assert_allclose(stats["rms"], [A / math.sqrt(2), math.sqrt(c**2 + A**2 / 2)])
    assert np.isnan(summary(np.zeros((0, 6)))["rms"]).all()


@pytest.mark.parametrize("N", [1000, 1001])
def test_fft_amplitude_of_a_pure_sinusoid(N: int) -> None:
    k, A, dc = 50, 0.7, 0.25
    f = k / (N * DT)  # on a bin
    t = np.arange(N) * DT
    freq, amp = fft_amplitude(dc + A * np.sin(2 * np.pi * f * t + 0.3), DT)
    assert freq.shape == amp.shape == (N // 2 + 1,)
    assert freq[k] == pytest.approx(f)
    assert amp[k] == pytest.approx(A, rel=1e-12)
    assert amp[0] == pytest.approx(dc, rel=1e-12)
    others = np.delete(amp, [0, k])
    assert others.max() < 1e-12


def test_fft_amplitude_nyquist_bin_is_not_doubled() -> None:
    N = 64
    x = np.cos(np.pi * np.arange(N))  # +1, -1, ...: unit amplitude at Nyquist
    freq, amp = fft_amplitude(x, DT)
    assert freq[-1] == pytest.approx(0.5 / DT)
    assert amp[-1] == pytest.approx(1.0)


def test_chattering_index_of_square_waves() -> None:
    # used by the study rows (experiments/study.py): a switching law scores 2G per step
    G = 3.0
    K = 1000
    every_step = G * (-1.0) ** np.arange(K)  # a sign law switching every control step
    slow = G * np.where((np.arange(K) // 50) % 2 == 0, 1.0, -1.0)  # switches every 50 steps
    tau = np.c_[every_step, slow, np.full(K, 7.0)]
    got = chattering_index(tau)
    switches = K // 50 - 1
    np.testing.assert_allclose(got, [2 * G, 2 * G * switches / (K - 1), 0.0])
    assert np.isnan(chattering_index(np.zeros((1, 2)))).all()


def test_internal_force_errors_after_t_from() -> None:
    r = helix_result(K=3001)
    f_Id = np.zeros(12)
    f_Id[0], f_Id[6] = 20.0, -20.0
    r.internal_force[:] = f_Id
    r.internal_force[r.t < 1.0, 0] += 5.0  # transient before 1 s
    r.internal_force[r.t >= 1.0, 0] -= 0.5
    out = internal_force_errors(r, f_Id, t_from=1.0)
    assert out["error"].shape == (r.n_samples, 12)
    assert out["error"][0, 0] == pytest.approx(-5.0)
    np.testing.assert_allclose(out["mean"], np.r_[0.5, np.zeros(11)], atol=1e-12)
    np.testing.assert_allclose(out["rms"], np.r_[0.5, np.zeros(11)], atol=1e-12)
    full = internal_force_errors(r, np.broadcast_to(f_Id, (r.n_samples, 12)))
    assert full["rms"][0] > 1.0


def test_metrics_rows_columns_and_values() -> None:
    r = helix_result()
    r.target_position[:, 1] += 1e-5
    rows = metrics_rows(r, case="A", method="afismc", friction="none")
    paper_columns = [c for c in reported_errors()[0] if c != "table"]
    assert list(METRIC_COLUMNS) == paper_columns
    assert [list(row) for row in rows] == [paper_columns, paper_columns]
    assert [row["stat"] for row in rows] == ["mean", "rms"]
    assert rows[0]["y"] == pytest.approx(-1e-5)
    assert rows[1]["y"] == pytest.approx(1e-5)
    assert all(isinstance(row["x"], float) for row in rows)


def test_write_metrics_csv_round_trip_and_refuses_overwrite(tmp_path) -> None:
    r = helix_result()
    r.target_position[:, 0] += 1.2345678901234567e-5
    rows = metrics_rows(r, case="B", method="ismc_sat", friction="linear")
    path = write_metrics_csv(rows, tmp_path / "metrics.csv")
    with path.open(encoding="utf-8", newline="") as fh:
        back = list(csv.DictReader(fh))
    assert list(back[0]) == list(METRIC_COLUMNS)
    assert float(back[0]["x"]) == rows[0]["x"]  # exact
    before = path.read_bytes()
    with pytest.raises(FileExistsError):
        write_metrics_csv(rows[:1], path)
    assert path.read_bytes() == before
    write_metrics_csv(rows[:1], path, overwrite=True)
    assert len(path.read_text().splitlines()) == 2
    with pytest.raises(ValueError, match="columns"):
        write_metrics_csv([{**rows[0], "table": 4}], tmp_path / "bad.csv")
