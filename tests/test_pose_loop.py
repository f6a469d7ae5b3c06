"""The slow outer loop on the measured target pose (control/laws/pose_loop.py) and the error split
of a long run (experiments/drift.py), docs/long_horizon.md part 7.

* Off (the default of every law), pismc is today's law bit for bit: a fingerprint of 0.3 s
  of A, B and C5 taken on the code before the loop existed.
* The case key: built from ``[controller.pose_loop]``, validated naming the key, refused by
  the laws that do not take it.
* The compiled shift against a numpy rebuild: ``dtheta_dot = J_g^-1 J_te K_x e_x`` from the
  recorded state and reference, integrated by explicit Euler.
* The mechanism over 60 s of LA: with the loop off the total target error has the slope of
  its base part (the base leaving its plan); with it on the base still leaves its plan, but
  the total error no longer drifts.
* The split tool on a saved run folder, and (opt-in, ``SPACECOOP_LONG_TESTS=1``) the 300-s
  criterion of issue 24 on LA and LB.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from _helpers import long_run

from spacecoop.control import LawController
from spacecoop.control.laws.pismc import PISMC
from spacecoop.control.laws.pose_loop import KX_DEFAULT
from spacecoop.control.registry import build_controller
from spacecoop.dynamics.closure import grasp_map
from spacecoop.dynamics.compiled import compile_system
from spacecoop.dynamics.kinematics import gjm, target_pose
from spacecoop.experiments.analysis import drift
from spacecoop.experiments.analysis.metrics import pose_errors, quaternion_error_rotvec
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import (
    force_reference,
    run_case,
    simulate_case,
    with_reference,
)
from spacecoop.sim.kernels import rot_to_quat
from spacecoop.sim.loop import simulate

DT = 1e-3

#: SHA-256 of tau, q, theta_dot, s and r over 0.3 s (simulate_case), computed on the code
#: before the outer loop was added (same machine class as the registered metrics).
FINGERPRINTS = {
    "A-pismc-none": "0b4d865da3f078e98175b74a8826a6cf8bb43b666aa6a0f37b027dd187659995",
    "B-pismc-linear": "f8d224da248731d8c5603ae0b36cd5232b1cf13f4050435a92fb0b955ef93118",
    "C5-pismc-linear": "81d849cd06da7d284915e7564b72b1143b67543fb2ac5e89af9323add69e441c",
}


def _fingerprint(res) -> str:
    h = hashlib.sha256()
    for a in (res.tau, res.q, res.qd, res.controller["s"], res.controller["r"]):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(FINGERPRINTS))
def test_outer_loop_off_is_the_law_without_it_bit_for_bit(name: str) -> None:
    case = load_case(name)
    assert "pose_loop" not in case.controller
    res = simulate_case(case, 0.3)
    assert res.status == "ok"
    assert "dtheta" not in res.controller
    assert _fingerprint(res) == FINGERPRINTS[name]


def test_case_key_builds_and_validates() -> None:
    case = load_case("LA-pismc-none")
    assert case.controller["pose_loop"]["Kx"] == KX_DEFAULT
    _, ctl, ref, _, _ = case.build(0.01)
    assert isinstance(ctl, LawController) and ctl.law is PISMC
    np.testing.assert_array_equal(ctl.values["pose_loop.Kx"], [KX_DEFAULT] * 6)
    spec = {k: v for k, v in load_case("A-pismc-none").controller.items() if k != "model"}
    system = case.controller_system

    def kx(table: dict) -> object:
        return build_controller(table, system, ref).values["pose_loop.Kx"]

    # the table alone turns it on with the default K_x; absent: off
    np.testing.assert_array_equal(kx({**spec, "pose_loop": {}}), [KX_DEFAULT] * 6)
    assert kx(spec) is None
    six = [0.1, 0.1, 0.1, 0.2, 0.2, 0.2]
    np.testing.assert_array_equal(kx({**spec, "pose_loop": {"Kx": six}}), six)
    bads = (({"Kx": -1.0}, r"controller\.pose_loop\.Kx: got -1\.0"),
            ({"Kx": [0.1, 0.1]}, r"controller\.pose_loop\.Kx: 2 values"),
            ({"Kx": 0.1, "Ki": 1.0}, r"controller\.pose_loop\.Ki: unknown key"))  # fmt: skip
    for bad, match in bads:
        with pytest.raises(ValueError, match=match):
            build_controller({**spec, "pose_loop": bad}, system, ref)
    afismc = {k: v for k, v in load_case("A-afismc-none").controller.items() if k != "model"}
    with pytest.raises(ValueError, match=r"controller\.pose_loop: unknown key"):
        build_controller({**afismc, "pose_loop": {"Kx": 0.1}}, system, ref)
    # a case file with a bad value fails when loaded and built, naming the key
    with pytest.raises(ValueError, match="controller.pose_loop.Kx"):
        case.derive({"controller.pose_loop.Kx": 0.0}).build(0.01)


def _run(name: str, duration: float, changes: dict | None = None, off: bool = False):
    case = load_case(name)
    if changes:
        case = case.derive(changes)
    plant, ctl, ref, _, kw = case.build(duration)
    if off:  # the case's controller without its outer loop
        table = {k: v for k, v in case.controller.items() if k not in ("model", "pose_loop")}
        ctl = build_controller(table, case.controller_system, ref)
    res = simulate(plant, ctl, **kw)
    return case, plant, ref, with_reference(res, ref, force_reference(case, res))


def test_shift_matches_numpy_rebuild() -> None:
    """dtheta(k) = dtheta(k-1) + h J_g^-1 J_te K_x e_x at sample k - 1, with J_g, J_te and
    the measured target pose rebuilt from the recorded configuration (the controller's
    model; case A's plant is that model) and e_x of Eq. 51 against the reference pose."""
    kx = np.array([0.3, 0.2, 0.1, 0.3, 0.2, 0.1])
    case, _, ref, res = _run("A-pismc-none", 0.2, {"controller.pose_loop.Kx": kx.tolist()})
    model = compile_system(case.controller_system)
    dq = res.controller["dtheta"]
    np.testing.assert_array_equal(dq[0], 0.0)
    qf = np.concatenate([res.base_position, res.base_quaternion, res.q], axis=1)
    worst = scale = 0.0
    for k in (1, 50, 120, 199):
        q = qf[k - 1]
        T = target_pose(model, q)
        quat = np.zeros(4)
        rot_to_quat(np.ascontiguousarray(T[:3, :3]), quat)
        rot = quaternion_error_rotvec(ref.target_quaternion[k - 1], quat)[0]
        ex = np.concatenate([ref.target_position[k - 1] - T[:3, 3], rot])
        Jte = grasp_map(model, q)
        rate = np.linalg.solve(gjm(model, q)["Jg"], Jte @ (kx * ex))
        got = (dq[k] - dq[k - 1]) / DT
        worst = max(worst, float(np.abs(got - rate).max()))
        scale = max(scale, float(np.abs(rate).max()))
    assert scale > 1e-9  # the pose error is not zero: the check is not trivial
    assert worst < 1e-6 * scale, (worst, scale)


def _slopes(name: str, duration: float, on: bool):
    case, plant, ref, res = _run(name, duration, off=not on)
    assert res.status == "ok", res.message
    split = drift.split_result(res, ref, plant.model, stride=20, offset=1.0)
    return split, res


@pytest.mark.slow
def test_outer_loop_removes_the_drift_of_the_target_not_of_the_base() -> None:
    """60 s of LA-pismc-none, the loop off and on, errors split every 20th sample from 1 s
    (least-squares slopes over 1-60 s, 19 periods of the circle).

    Off: the base part (the measured base with the planned joints) drifts along ry and rz
    (measured -7.8e-9 and +5.2e-9 rad/s), and the total error has the same slope: the joints
    hold their plan while the base leaves it. On: the base leaves its plan at the same rate
    (the loop moves the joints, not the base's geometric phase) and the base-relative part
    takes the opposite slope (+6.6e-9, -5.8e-9), so the total error's slope falls to at most
    1.2e-9 on every axis (the loop's 10-s settling to r / K_x in the first seconds), and the
    first 10 s are as accurate as without it."""
    off, res_off = _slopes("LA-pismc-none", 60.0, on=False)
    on, res_on = _slopes("LA-pismc-none", 60.0, on=True)
    total, rel, base = 0, 1, 2
    print("off slopes", off.slope, "on slopes", on.slope)
    drift_axes = [4, 5]  # ry, rz
    assert np.all(np.abs(off.slope[base, drift_axes]) > 4e-9)
    np.testing.assert_allclose(off.slope[total, drift_axes], off.slope[base, drift_axes], rtol=0.2)
    np.testing.assert_allclose(on.slope[base, drift_axes], off.slope[base, drift_axes], rtol=0.2)
    np.testing.assert_allclose(on.slope[rel, drift_axes], -on.slope[base, drift_axes], rtol=0.3)
    assert np.abs(on.slope[total]).max() < 2e-9
    assert np.all(np.abs(on.slope[total, drift_axes]) < 0.25 * np.abs(off.slope[total, drift_axes]))
    # the slow loop leaves the first 10 s as they were (within 10 % per axis)
    first = [np.sqrt(np.mean(pose_errors(r.truncated(10000)) ** 2, axis=0))
             for r in (res_off, res_on)]  # fmt: skip
    print("first 10 s, off", first[0], "on", first[1])
    assert np.all(first[1] <= 1.1 * first[0]), first


def test_split_tool_on_a_saved_run(tmp_path, capsys) -> None:
    """The split of a run folder: forward kinematics reproduces the recorded target, the
    planned base and joints reproduce the reference, the replan reproduces the stored
    reference/q, and to first order total = base-relative + base part."""
    run_case(load_case("LA-pismc-none"), tmp_path, duration=3.0)
    d = tmp_path / "LA-pismc-none"
    split, early = drift.drift_split(d, stride=10, width=1.0, offsets=(0.0, 0.5))
    assert split.rms.shape == (3, 3, 6) and early.t0[0] == 0.5
    assert split.fk_residual < 1e-12 and split.plan_residual < 1e-10
    assert split.replan_residual == 0.0
    assert np.all(split.rms[0] > 0)
    assert drift.main([str(d), "--stride", "50", "--csv", str(tmp_path / "d.csv")]) == 0
    out = capsys.readouterr().out
    assert "base part" in out and "last / 1-11 s" in out
    assert (tmp_path / "d.csv").read_text().count("\n") == 1 + 3 * 1  # one window, 3 parts
    with pytest.raises(ValueError, match="no result.h5"):
        drift.drift_split(tmp_path)


def test_split_of_synthetic_parts_is_additive() -> None:
    """On the paper's start pose: a base turned by 1e-6 rad about y and a joint offset of
    1e-6 rad give base and base-relative parts whose sum is the total to second order."""
    model = compile_system(load_case("A-pismc-none").plant_system)
    q0 = model.initial_configuration()
    T0 = target_pose(model, q0)
    quat = np.zeros(4)
    rot_to_quat(np.ascontiguousarray(T0[:3, :3]), quat)
    base_d, th_d = q0[None, :7], q0[None, 7:]
    a = 1e-6
    base = base_d.copy()
    base[0, 3:7] = [np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]
    th = th_d + 1e-6
    tot, rel, bas = drift.split_errors(model, T0[None, :3, 3], quat[None], base, th, base_d, th_d)
    assert np.abs(bas).max() > 1e-7 and np.abs(rel).max() > 1e-7
    np.testing.assert_allclose(tot, rel + bas, rtol=0, atol=1e-11)


@pytest.mark.slow
@pytest.mark.long  # two 300-s runs: make test-long (conftest: SPACECOOP_LONG_TESTS=1)
@pytest.mark.parametrize("name", ["LA-pismc-none", "LB-pismc-linear"])
def test_three_hundred_seconds_hold_the_pose(name: str, tmp_path) -> None:
    """The 300-s long cases with their outer loop (docs/long_horizon.md, part 7).

    Issue 24's 1.3x of the last 10-s window over the 1-11 s one holds on x, y, rx and ry
    (measured 0.97-1.15 on LA and LB, against 2.1-4.2 on x and ry without the loop), and no
    axis keeps a trend (least-squares slope of the total error <= 5e-10 m/s or rad/s, against
    up to 6.3e-9 without). It does not hold on z and rz (measured 2.59 / 2.25 and 1.51 / 1.62):
    there the periodic joint tracking error itself grows at 3-5 times the circle's frequency,
    which the loop cannot reach; the bounds below hold that level. The internal-force error
    stays flat (0.060-0.066 N in every window; held: every window within 0.05-0.08 N), no run
    diverges and the grasps hold to 2.2e-11 m (docs/long_horizon.md, part 5; held: 7e-11 m,
    3x)."""
    _, wm, early, loops = long_run(name, tmp_path)
    ratio = wm.pose_rms[-1] / early.pose_rms[0]
    (split,) = drift.drift_split(tmp_path / name, offsets=(1.0,))
    print(name, "last / 1-11 s", ratio, "force", wm.force_rms, "slopes", split.slope[0])
    assert np.all(ratio[[0, 1, 3, 4]] <= 1.3), ratio
    assert ratio[2] <= 3.0 and ratio[5] <= 2.0, ratio
    assert np.abs(split.slope[0]).max() <= 5e-10
    assert wm.force_rms.max() <= 0.1
    assert wm.divergence_time is None
    assert np.all((wm.force_rms >= 0.05) & (wm.force_rms <= 0.08)), wm.force_rms  # flat
    print(name, "loop closure", loops)
    assert loops <= 7e-11
