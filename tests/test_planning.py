"""The references (``spacecoop.planning``): the Eq. 50 helix and the joint references of
Eq. 8-9.

* PaperHelix's closed-form velocity and acceleration against finite differences.
* The planned reference keeps the target on x_d(t) (forward kinematics), both grasps
  closed and zero total momentum; the base pose integrates the planned base twist.
* theta_ddot_d (central differences of theta_dot_d) against a reference planned on a 4x
  finer grid: the h^2 law and its size.
* The model the reference is planned on matters (paper vs paper_uncertain).
* Singular trajectories: SingularReference naming the time and the configuration reached,
  never NaN.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from _helpers import quat_to_rot

from spacecoop.dynamics import compile_system, end_effector_poses, gjm, momentum
from spacecoop.model.presets import load_preset
from spacecoop.planning import (
    PaperHelix,
    ReferencePlan,
    SingularReference,
    initial_state,
    plan_joint_reference,
)
from spacecoop.planning.joint_reference import SINGULAR_RATIO
from spacecoop.sim import Plant

DT = 1e-3


@pytest.fixture(scope="module")
def model(system):
    return compile_system(system)


@pytest.fixture(scope="module")
def ref(system):
    return plan_joint_reference(system, np.arange(10_001) * DT)


# ----------------------------------------------------------------------------- helix


def test_helix_is_eq50_relative_to_start():
    """x(t) - x(0) with x(t) = [0.1 sin 2t, 0.01 t, 0.1 cos 2t + 0.5] (Eq. 50)."""
    t = np.linspace(0.0, 10.0, 101)
    x = np.stack([0.1 * np.sin(2 * t), 0.01 * t, 0.1 * np.cos(2 * t) + 0.5], axis=-1)
    np.testing.assert_allclose(PaperHelix().displacement(t), x - x[0], atol=1e-15)
    assert PaperHelix().displacement(0.0).shape == (3,)


@pytest.mark.parametrize("helix", [PaperHelix(), PaperHelix(0.3, 1.3, -0.02, 0.0)])
def test_helix_closed_forms_match_finite_differences(helix):
    t = np.linspace(0.0, 10.0, 57)
    h = 1e-5
    v_fd = (helix.displacement(t + h) - helix.displacement(t - h)) / (2 * h)
    a_fd = (helix.velocity(t + h) - helix.velocity(t - h)) / (2 * h)
    np.testing.assert_allclose(helix.velocity(t), v_fd, atol=1e-9)
    np.testing.assert_allclose(helix.acceleration(t), a_fd, atol=1e-9)


@pytest.mark.parametrize("name", ["amplitude", "omega", "rate", "z0"])
def test_helix_refuses_non_finite(name):
    with pytest.raises(ValueError, match=f"PaperHelix.{name}"):
        PaperHelix(**{name: float("nan")})


# ----------------------------------------------------------------------------- reference


def test_reference_keeps_target_on_trajectory(ref, model):
    """FK of every planned configuration puts the target on x_d(t) with the start attitude
    (5e-10 m / rad); both end effectors sit on their grasps (loop closure)."""
    x_d = model.target_pose0[:3, 3] + PaperHelix().displacement(ref.t)
    np.testing.assert_allclose(ref.target_position, x_d, atol=1e-15)
    R0 = model.target_pose0[:3, :3]
    np.testing.assert_allclose(quat_to_rot(ref.target_quaternion[0]), R0, atol=1e-15)
    worst_p = worst_r = worst_loop = 0.0
    for k in range(0, ref.t.size, 5):
        q = ref.configuration(k)
        ee = end_effector_poses(model, q)
        T = [ee[a] @ model.grasps[a] for a in range(model.n_arms)]
        worst_p = max(worst_p, np.abs(T[0][:3, 3] - x_d[k]).max())
        worst_r = max(worst_r, np.abs(T[0][:3, :3] - R0).max())
        worst_loop = max(worst_loop, np.abs(T[1] - T[0]).max())
    print(
        f"\nplanned target: position {worst_p:.2e} m, attitude {worst_r:.2e}, loop {worst_loop:.2e}"
    )
    # measured 2.9e-12 m, 4.0e-12, 5.5e-12: 100x above the largest
    assert worst_p < 5e-10 and worst_r < 5e-10 and worst_loop < 5e-10


def test_reference_has_zero_momentum_and_consistent_base(ref, model):
    """Total momentum of the planned configuration and velocity (base twist = J_bm
    theta_dot) is zero; the planned base pose integrates the planned base twist."""
    worst = 0.0
    for k in range(0, ref.t.size, 50):
        worst = max(worst, np.abs(momentum(model, ref.configuration(k), ref.velocity(k))).max())
        Jbm = gjm(model, ref.configuration(k))["Jbm"]
        np.testing.assert_allclose(ref.base_twist[k], Jbm @ ref.qd[k], atol=1e-14)
    assert worst < 1e-10
    assert np.abs(ref.base_twist).max() > 1e-5  # the base does move
    # base position: central difference of the planned pose vs the planned twist
    v_fd = np.gradient(ref.base[:, :3], ref.t, axis=0)
    np.testing.assert_allclose(v_fd[1:-1], ref.base_twist[1:-1, :3], atol=1e-7)  # h^2 v''/6
    # joint angles integrate the joint rates (trapezoid, O(h^2))
    dq = np.diff(ref.q, axis=0)
    np.testing.assert_allclose(dq, 0.5 * DT * (ref.qd[1:] + ref.qd[:-1]), atol=1e-8)


def test_initial_state_zero_momentum_on_another_plant(ref):
    """initial_state gives the plant's own base reaction: zero momentum on the uncertain
    plant for a reference planned on the nominal model."""
    plant = Plant(load_preset("paper_uncertain"))
    x0 = initial_state(plant.model, ref)
    nq = plant.model.nq
    assert np.abs(momentum(plant.model, x0[:nq], x0[nq:])).max() < 1e-12
    np.testing.assert_array_equal(x0[nq + 6 :], ref.qd[0])
    assert np.abs(x0[nq : nq + 6] - ref.base_twist[0]).max() > 1e-7  # a different reaction


def _plan(system, h: float, T: float):
    return plan_joint_reference(system, np.arange(int(round(T / h)) + 1) * h)


def test_theta_ddot_is_the_derivative_along_the_flow(system):
    """theta_ddot_d is d/dt theta_dot_d along the planned flow (a +-1e-6 s central
    difference inside the planner), not a difference over the samples: it agrees with a
    reference planned on a 4x finer grid to far better than the O(h^2) ~2e-5 rad/s^2 error of
    a sample-wise central difference at 1 ms, whatever the step; and the sample-wise
    central difference of theta_dot_d converges to it as h^2."""
    T = 1.2
    fine = _plan(system, 0.25e-3, T)
    errs = {}
    cd_errs = {}
    for h, step in ((2e-3, 8), (1e-3, 4), (0.5e-3, 2)):
        r = _plan(system, h, T)
        np.testing.assert_allclose(r.t, fine.t[::step], atol=1e-12)
        np.testing.assert_allclose(r.qd, fine.qd[::step], atol=1e-7)  # the same motion
        errs[h] = np.abs(r.qdd - fine.qdd[::step]).max()
        cd = (r.qd[2:] - r.qd[:-2]) / (2 * h)
        cd_errs[h] = np.abs(cd - r.qdd[1:-1]).max()
    print(f"\ntheta_ddot_d vs 4x finer grid: {errs}; sample-wise difference: {cd_errs}")
    assert max(errs.values()) < 1e-6
    assert 3.6 < cd_errs[2e-3] / cd_errs[1e-3] < 4.4
    assert 3.6 < cd_errs[1e-3] / cd_errs[0.5e-3] < 4.4


def test_planned_on_matters(system):
    """Planning on the nominal and on the uncertain model: same target path, different base
    motions and joint references (NOTES.md: the planned-on model decides cases B/C)."""
    t = np.arange(1001) * DT
    a = plan_joint_reference(system, t)
    b = plan_joint_reference(load_preset("paper_uncertain"), t)
    assert (a.planned_on, b.planned_on) == ("paper", "paper_uncertain")
    np.testing.assert_allclose(a.target_position, b.target_position, atol=1e-15)
    dbase = np.abs(a.base[:, :3] - b.base[:, :3]).max()
    dq = np.abs(a.q - b.q).max()
    print(f"\nplanned on paper vs paper_uncertain: base {dbase:.2e} m, joints {dq:.2e} rad")
    assert dbase > 1e-5 and dq > 1e-4
    np.testing.assert_array_equal(a.q[0], b.q[0])  # same start


def test_bad_sample_times_refused(system):
    with pytest.raises(ValueError, match="increasing"):
        plan_joint_reference(system, np.array([0.0, 0.002, 0.001]))
    with pytest.raises(ValueError, match="clik_gain"):
        plan_joint_reference(system, np.arange(3) * DT, clik_gain=-1.0)


# ----------------------------------------------------------------------------- singular


def _heavy_base(system):
    """The paper system on an (almost) immovable base: J_g -> J_m, whose singularities are
    the kinematic ones (on the 500 kg base the straight elbow leaves J_g at a singular-value
    ratio of ~1e-6, right at the planner's threshold)."""
    big = 1e12
    return system.replace(name="heavy", base=system.base.replace(mass=big, inertia=np.eye(3) * big))


def test_stretched_arm_raises_singular_reference(system):
    """Arm 1 with its elbow straight (theta_4 = 0: axes 3 and 5 in line, full stretch):
    SingularReference at t = 0 naming the system, the time and the (finite) joint angles."""
    heavy = _heavy_base(system)
    arm = heavy.arms[0]
    q0 = np.array(arm.q0, dtype=float)
    q0[3] = 0.0
    stretched = heavy.replace(arms=(arm.replace(q0=q0), heavy.arms[1]))
    cm = compile_system(stretched)
    sv = np.linalg.svd(gjm(cm, cm.initial_configuration())["Jg"])[1]
    assert sv[-1] / sv[0] < 1e-12  # singular indeed
    with pytest.raises(SingularReference) as info:
        plan_joint_reference(stretched, np.arange(100) * DT)
    msg = str(info.value)
    print(f"\n{msg}")
    assert "singular" in msg and "'heavy'" in msg and "t = 0 s" in msg
    assert f"{np.round(q0[1], 4)}" in msg and "nan" not in msg.lower()


_STOP = re.compile(r"singular at t = ([0-9.e+-]+) s \(joint angles \[([^\]]*)\] rad\)")


def _stop(system, amplitude: float, t: np.ndarray) -> tuple[float, np.ndarray]:
    """Plan the helix of ``amplitude``; expect SingularReference and return the time and
    joint angles its message names."""
    with pytest.raises(SingularReference) as info:
        plan_joint_reference(system, t, PaperHelix(amplitude=amplitude))
    msg = str(info.value)
    found = _STOP.search(msg)
    assert found is not None, msg
    assert "nan" not in msg.lower() and "'paper'" in msg
    return float(found.group(1)), np.array([float(x) for x in found.group(2).split(",")])


@pytest.mark.parametrize("amplitude", [0.2, 0.3, 1.0, 2.0, 5.0])
def test_large_helix_stops_with_a_real_configuration(system, model, amplitude):
    """A helix wider than the paper's 0.1 m drives the arms into a singularity: the planner
    raises SingularReference (never NaN, never a reference off the trajectory) naming the time
    and the joint angles the motion reached there. Those angles are a real planned
    configuration: either the planner over the samples up to that time returns them as its
    last row (the motion stopped following the trajectory just after), or J_g is below the
    singular-value ratio at them (the periodic check caught it)."""
    t = np.arange(1201) * DT
    t_stop, angles = _stop(system, amplitude, t)
    print(f"\namplitude {amplitude} m: stops at t = {t_stop} s")
    k = int(round(t_stop / DT))
    assert 0 <= k < t.size and t[k] == pytest.approx(t_stop, abs=1e-6)
    assert np.abs(angles).max() > 0.1  # not the zero row of an unwritten sample
    try:
        prefix = plan_joint_reference(system, t[: k + 1], PaperHelix(amplitude=amplitude))
    except SingularReference:
        q = model.initial_configuration().copy()
        q[7:] = angles  # J_g's singular values do not depend on the base pose
        sv = np.linalg.svd(gjm(model, q)["Jg"])[1]
        assert sv[-1] / sv[0] < SINGULAR_RATIO
    else:
        np.testing.assert_allclose(prefix.q[-1], angles, rtol=0, atol=5e-5)  # 4 decimals


def test_wider_helix_stops_earlier(system):
    """The singularity is the edge of the arms' reach: the wider the helix, the sooner the
    target gets there (amplitude 0.15 m still plans through 1.2 s)."""
    t = np.arange(1201) * DT
    plan_joint_reference(system, t, PaperHelix(amplitude=0.15))
    stops = [_stop(system, a, t)[0] for a in (0.2, 0.3, 1.0, 2.0, 5.0)]
    assert all(a > b for a, b in zip(stops, stops[1:], strict=False)), stops


def test_two_samples_plan(system):
    r = plan_joint_reference(system, np.array([0.0, DT]))
    assert r.qdd.shape == (2, 12)


# ------------------------------------------------------------------ planned window by window

_ROWS = ("t", "q", "qd", "qdd", "base", "base_twist", "target_position", "target_quaternion",
         "target_velocity", "target_acceleration")  # fmt: skip


@pytest.mark.parametrize("window", [7, 1000])
def test_reference_plan_windows_equal_the_whole_run_bit_for_bit(system, ref, window):
    """A run planned window by window (the ODE state carried across) gives exactly the rows
    of the whole-run planning, whatever the window (7 does not divide the singular-value
    check period of 10) and in any order of requests; a request before the kept windows
    plans again from t = 0."""
    plan = ReferencePlan(system, 2500, DT, window=window)
    requests = [(0, 1), (0, 300), (300, 1700), (2000, 500), (2499, 1), (5, 20), (1999, 2)]
    for k0, count in requests:
        rows = plan.rows(k0, count)
        for name in _ROWS:
            np.testing.assert_array_equal(
                getattr(rows, name), getattr(ref, name)[k0 : k0 + count], err_msg=name
            )
    assert len(plan._windows) <= ReferencePlan.KEEP  # bounded, whatever was asked
    with pytest.raises(ValueError, match="outside the run's 2500 samples"):
        plan.rows(2400, 101)


def test_reference_plan_raises_where_the_whole_run_does(system):
    """A singularity inside a later window is raised when that window is planned, with the
    whole-run planner's message (time and joint angles)."""
    t = np.arange(1201) * DT
    with pytest.raises(SingularReference) as whole:
        plan_joint_reference(system, t, PaperHelix(amplitude=0.3))
    plan = ReferencePlan(system, t.size, DT, PaperHelix(amplitude=0.3), window=100,
                         explain=lambda exc: f"case.toml: {exc}")  # fmt: skip
    plan.rows(0, 100)  # the first window plans
    with pytest.raises(SingularReference) as windowed:
        plan.rows(0, t.size)
    assert str(windowed.value) == f"case.toml: {whole.value}"
