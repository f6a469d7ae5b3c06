"""The simulated plant (``spacecoop.sim``): invariants of the closed chain under simulation.

* Joint torques are internal: the total momentum (about the inertial origin) is constant.
* The grasp loops stay closed (position and rotation) under the constrained dynamics.
* A passive frictionless chain conserves kinetic energy; RK4 and Heun converge at order 4, 2.
* The compiled and the Python controller paths agree; failures stop the run with a partial
  result that can be saved; the result file round-trips; bad arguments are refused.
* With one arm the target is a payload and the wrist wrench is the target's inertial wrench.

State layout (see :mod:`spacecoop.dynamics.tree`): ``q = [p_b, (w, x, y, z), theta]``,
``nu = [v_b, w, theta_dot]`` with the base twist in the inertial frame.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from _claims import held
from _helpers import loop_jacobian, quat_to_rot, rotation_angle

from spacecoop.control import JointPD, Measurement, ZeroTorque
from spacecoop.control.laws.ctc import CTC
from spacecoop.dynamics import (
    compile_system,
    end_effector_poses,
    gjm,
    mass_matrix,
    momentum,
    target_pose,
)
from spacecoop.dynamics.closed_chain import BAUMGARTE
from spacecoop.dynamics.compiled import CompiledModel
from spacecoop.model.dh import DHLink, dh_arm
from spacecoop.model.system import Arm, Base, DHRow, System, Target, rigid_transform
from spacecoop.planning.joint_reference import JointReference
from spacecoop.sim import Plant, SimulationDiverged, SimulationResult, simulate

# ----------------------------------------------------------------------------- helpers


def moving_state(
    model: CompiledModel, seed: int, joint_scale: float, base_scale: float
) -> np.ndarray:
    """``x0 = [q0; nu]`` at the initial configuration with random loop-consistent velocities.

    ``nu`` is projected onto the null space of ``J_c``; the base columns of ``J_c`` are zero
    (both loop ends are moved by the base alike), so the base twist is kept as drawn.
    """
    rng = np.random.default_rng(seed)
    q = model.initial_configuration()
    v = np.concatenate(
        [base_scale * rng.normal(size=6), joint_scale * rng.normal(size=model.n_joints)]
    )
    J = loop_jacobian(model, q)
    v -= np.linalg.pinv(J) @ (J @ v)
    assert np.abs(J @ v).max() < 1e-14 * max(1.0, np.abs(v).max())
    return np.concatenate([q, v])


def states(r: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """Configurations (K, nq) and velocities (K, nv) of a result."""
    Q = np.column_stack([r.base_position, r.base_quaternion, r.q])
    V = np.column_stack([r.base_twist, r.qd])
    return Q, V


def kinetic_energy(model: CompiledModel, q: np.ndarray, v: np.ndarray) -> float:
    """``0.5 nu^T M(q) nu``; the plant model's M includes the target (merged into arm 1)."""
    return float(0.5 * v @ mass_matrix(model, q) @ v)


def joint_momentum_scale(model: CompiledModel, r: SimulationResult, every: int = 100) -> float:
    """Largest momentum the joint motion alone carries over the run, ``max |H2 theta_dot|``.

    Momentum is ``H1 nu_b + H2 theta_dot`` (Eq. 7). From rest it stays zero, so its drift
    needs a scale other than itself: the base's momentum ``H1 nu_b`` and the arms' (joint
    motion) momentum ``H2 theta_dot`` cancel, and their size is the momentum the bodies
    actually exchange, and a relative drift is a fraction of that.
    """
    Q, V = states(r)
    scale = 0.0
    for k in range(0, r.n_samples, every):
        g = gjm(model, Q[k])
        scale = max(scale, float(np.linalg.norm(g["H2"] @ V[k, 6:])))
    return scale


def momentum_drift(r: SimulationResult) -> float:
    return float(np.linalg.norm(r.momentum - r.momentum[0], axis=1).max())


class SineTorque:
    """A Python controller (the :class:`Controller` protocol, no ``compiled``): joint j gets
    ``amplitude sin(2 t + j)`` N m."""

    def __init__(self, amplitude: float) -> None:
        self.amplitude = amplitude

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._j = np.arange(model.n_joints)

    def step(self, meas: Measurement) -> np.ndarray:
        return self.amplitude * np.sin(2.0 * meas.t + self._j)


class ConstantTorque:
    """A Python controller holding constant joint torques."""

    def __init__(self, value: float) -> None:
        self.value = value

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._n = model.n_joints

    def step(self, meas: Measurement) -> np.ndarray:
        return np.full(self._n, self.value)


class NaNAfter:
    """Zero torque, then NaN from ``t_fail`` on; remembers the first failing sample time."""

    def __init__(self, t_fail: float) -> None:
        self.t_fail = t_fail
        self.first_nan: float | None = None

    def reset(self, model: CompiledModel, dt: float) -> None:
        self._n = model.n_joints

    def step(self, meas: Measurement) -> np.ndarray:
        if meas.t >= self.t_fail:
            if self.first_nan is None:
                self.first_nan = meas.t
            return np.full(self._n, np.nan)
        return np.zeros(self._n)


_NOT_ARRAYS = {"reference", "controller", "units", "config", "status", "message", "meta"}
FIXED_FIELDS = [f.name for f in dataclasses.fields(SimulationResult) if f.name not in _NOT_ARRAYS]


def assert_same_arrays(a: SimulationResult, b: SimulationResult, atol: float = 0.0) -> None:
    for name in FIXED_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        err = float(np.max(np.abs(x - y), initial=0.0))
        assert err <= atol, f"{name}: max difference {err:.3g} > {atol:g}"


# ----------------------------------------------------------------------------- bounds

#: Per run: momentum drift over 10 s relative to the momentum the bodies exchange, and the
#: largest loop-closure error [m] (also the bound on the grasp frames' angle [rad]); about
#: 100x what the run measures (printed by each test). PD: 3.0e-13 and 4.0e-14 m; sine (joint
#: swings of 1.5 rad): 4.6e-12 and 2.5e-12 m (grasp frames 1.3e-12 m, 3.3e-12 rad).
BOUNDS = {"pd_run": (3e-11, 4e-12), "sine_run": (5e-10, 3e-10)}
#: Largest loop-closure error [m] of a PD run from another start (measured 6.1e-14 m) and in
#: the friction runs of test_forces (4.0e-14 m): 100x.
LOOP_M = 6e-12

# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def posture(plant: Plant) -> tuple[float, ...]:
    return tuple(plant.model.initial_configuration()[7:] + 0.05)


@pytest.fixture(scope="module")
def pd_run(plant: Plant, posture: tuple[float, ...]) -> SimulationResult:
    """10 s of joint PD from rest to the initial posture + 0.05 rad (compiled path)."""
    return simulate(plant, JointPD(kp=50.0, kd=10.0, posture=posture), duration=10.0)


@pytest.fixture(scope="module")
def sine_run(plant: Plant) -> SimulationResult:
    """10 s of sinusoidal torques from a Python controller (one control period per call).

    0.1 N m: joint swings of ~1.5 rad and rates of ~0.5 rad/s (0.5 N m drives the light wrist
    joints to ~17 rad/s, far outside the paper's operating range).
    """
    return simulate(plant, SineTorque(0.1), duration=10.0, compiled=False)


# ----------------------------------------------------------------------------- 1. momentum


@pytest.mark.parametrize("run", ["pd_run", "sine_run"])
def test_momentum_from_rest_stays_zero(
    run: str, plant: Plant, request: pytest.FixtureRequest
) -> None:
    # No external force on the free-floating system (no gravity, no friction/disturbance
    # here, and those are joint torques anyway): joint torques act in equal and opposite
    # pairs, so d/dt [P; L_O] = 0 (momentum conservation behind Eq. 7). From rest it is 0.
    r: SimulationResult = request.getfixturevalue(run)
    assert r.status == "ok" and r.n_samples == 10_000
    scale = joint_momentum_scale(plant.model, r)
    assert scale > 1e-2  # the arms really moved (PD: ~0.06, sine: ~1.5 kg m/s, kg m^2/s)
    assert np.abs(r.momentum[0]).max() < 1e-14
    rel = momentum_drift(r) / scale
    print(f"\n{run}: momentum drift {rel:.2e} of the exchanged momentum {scale:.3g}")
    assert rel <= BOUNDS[run][0]
    if run == "pd_run":  # the README's figure (docs/claims.toml) is this measurement
        held("pd_momentum_drift", rel)


def test_momentum_nonzero_initial_is_conserved(plant: Plant, posture: tuple[float, ...]) -> None:
    # Same invariant with a drifting, tumbling base: h(t) = h(0) != 0. x0 has a base twist
    # and loop-consistent joint rates (J_c nu = 0).
    model = plant.model
    x0 = moving_state(model, seed=1, joint_scale=0.3, base_scale=0.03)
    h0 = momentum(model, x0[: model.nq], x0[model.nq :])
    r = simulate(plant, JointPD(posture=posture), duration=10.0, x0=x0)
    np.testing.assert_allclose(r.momentum[0], h0, rtol=0, atol=1e-13 * np.linalg.norm(h0))
    assert np.linalg.norm(h0) > 1.0
    assert np.linalg.norm(r.base_position[-1] - r.base_position[0]) > 0.01  # the base drifted
    rel = momentum_drift(r) / np.linalg.norm(h0)
    print(f"\ntumbling base: momentum drift {rel:.2e} of |h0|, loops {r.loop_closure.max():.2e} m")
    assert rel <= 5e-13  # measured 4.8e-15
    assert r.loop_closure.max() <= LOOP_M


# ----------------------------------------------------------------------------- 2. loops


@pytest.mark.parametrize("run", ["pd_run", "sine_run"])
def test_loops_stay_closed(run: str, plant: Plant, request: pytest.FixtureRequest) -> None:
    # Rigid grasps (the closed-chain constraints of paper Eq. 10-16, integrated at velocity
    # level with Baumgarte feedback): every end effector holds the target, so T_e,a G_a is
    # the same target frame for every arm a (G_a = model.grasps[a], fixed at the grasp).
    r: SimulationResult = request.getfixturevalue(run)
    model = plant.model
    worst_angle = worst_position = 0.0
    print(f"\n{run}: loop closure {r.loop_closure.max():.2e} m", end="")
    loop_bound = BOUNDS[run][1]
    assert r.loop_closure.max() <= loop_bound
    if run == "pd_run":  # the README's figure (docs/claims.toml) is this measurement
        held("pd_loop_closure", float(r.loop_closure.max()))
    Q, _ = states(r)
    for k in (0, r.n_samples // 2, r.n_samples - 1):
        ee = end_effector_poses(model, Q[k])
        frames = [ee[a] @ model.grasps[a] for a in range(model.n_arms)]
        for a in range(1, model.n_arms):
            angle = rotation_angle(frames[0][:3, :3].T @ frames[a][:3, :3])
            worst_angle = max(worst_angle, angle)
            worst_position = max(
                worst_position, np.linalg.norm(frames[a][:3, 3] - frames[0][:3, 3])
            )
        # The recorded target pose is that frame.
        np.testing.assert_allclose(r.target_position[k], frames[0][:3, 3], rtol=0, atol=1e-12)
        R_rec = quat_to_rot(r.target_quaternion[k])
        assert rotation_angle(R_rec.T @ frames[0][:3, :3]) <= 1e-12
    print(f", grasp frames {worst_position:.2e} m, {worst_angle:.2e} rad")
    assert worst_position <= loop_bound and worst_angle <= loop_bound
    # The target moved: the check is not trivially at the initial pose.
    assert np.linalg.norm(r.target_position[-1] - r.target_position[0]) > 1e-3


# ----------------------------------------------------------------------------- 3. energy


@pytest.mark.parametrize(
    "integrator, baumgarte, lo, hi, max_rel",
    [
        ("rk4", (0.0, 0.0), 10.0, 22.0, 1e-11),
        ("heun", (0.0, 0.0), 3.0, 5.5, 1e-6),
        # Default Baumgarte gains: see the comment below.
        ("rk4", BAUMGARTE, 10.0, 22.0, 1e-9),
    ],
)
def test_energy_conservation_and_order(
    system: System,
    integrator: str,
    baumgarte: tuple[float, float],
    lo: float,
    hi: float,
    max_rel: float,
) -> None:
    # Passive (tau = 0), frictionless, no gravity: the constraint forces do no work on
    # loop-consistent velocities (lam^T J_c nu = 0), so T = 0.5 nu^T M nu is constant and the
    # only error is the integrator's, O(h^p) over a fixed time: halving h divides it by
    # 2^p = 16 (RK4) or 4 (Heun). The control period stays 4 ms (sampling at the same times,
    # last sample at 0.996 s) and the integrator sub-steps it: 1, 2, 4 steps per period.
    #
    # Baumgarte: with (0, 0) the index-3 solution is exact, J_c nu = 0 is kept by the
    # dynamics and energy is conserved in exact arithmetic. The default (50, 50) adds the
    # feedback -2 alpha (J_c nu) - beta^2 e, which vanishes on the constraint manifold but
    # not at the RK stages just off it; its 50 1/s rate enters the error constants as
    # (alpha h)^k. Seen here: still 4th order (ratios 16.7, 16.3), but the energy error is
    # ~50x larger (6.5e-9 vs 1.2e-10 relative at h = 4 ms) and the loop error too
    # (3e-8 vs 4e-10 m): the stabilisation pays off only on long runs, where unstabilised
    # drift would grow. At 2x these velocities the Baumgarte case is pre-asymptotic at
    # h = 8 ms (ratio ~8), hence 4 ms as the coarsest step.
    plant = Plant(system, baumgarte=baumgarte)
    model = plant.model
    x0 = moving_state(model, seed=0, joint_scale=1.0, base_scale=0.1)
    e0 = kinetic_energy(model, x0[: model.nq], x0[model.nq :])
    assert e0 > 1.0  # joint rates up to ~1.2 rad/s
    errors = []
    for h in (4e-3, 2e-3, 1e-3):
        r = simulate(
            plant, ZeroTorque(), duration=1.0, dt_control=4e-3, dt_integrator=h,
            integrator=integrator, x0=x0,
        )  # fmt: skip
        assert r.t[-1] == pytest.approx(0.996)
        Q, V = states(r)
        errors.append(abs(kinetic_energy(model, Q[-1], V[-1]) - e0) / e0)
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(lo < ratio < hi for ratio in ratios), (errors, ratios)
    assert errors[-1] < max_rel  # and small in absolute terms at 1 ms


# ----------------------------------------------------------------------------- 4. paths


def test_compiled_and_python_paths_agree(plant: Plant, posture: tuple[float, ...]) -> None:
    # The same law (tau = Kp (theta_0 - theta) - Kd theta_dot, held over each period) run
    # inside numba or stepped from Python through the Controller protocol gives the same run.
    ctl = JointPD(kp=50.0, kd=10.0, posture=posture)
    a = simulate(plant, ctl, duration=1.0)
    b = simulate(plant, JointPD(kp=50.0, kd=10.0, posture=posture), duration=1.0, compiled=False)
    assert "e" in a.controller and not b.controller  # the paths really differ
    assert np.abs(a.tau).max() > 1.0
    assert_same_arrays(a, b, atol=1e-12)


# ----------------------------------------------------------------------------- 5. failures


def test_nan_torque_stops_with_partial_result(plant: Plant) -> None:
    ctl = NaNAfter(0.05)
    with pytest.raises(SimulationDiverged, match="non-finite torque") as info:
        simulate(plant, ctl, duration=1.0, compiled=False)
    part = info.value.result
    assert ctl.first_nan is not None
    k_fail = int(round(ctl.first_nan / 1e-3))
    assert k_fail == 50
    # Every sample before the failing one is kept; the failing one is not (its torque is bad).
    assert part.status == "diverged" and part.n_samples == k_fail
    assert "non-finite torque" in part.message and part.message == str(info.value)
    assert part.t[-1] == pytest.approx(0.049)
    for name in FIXED_FIELDS:
        assert np.all(np.isfinite(getattr(part, name))), name


def test_blow_up_stops_with_partial_result_that_saves(system: System, tmp_path) -> None:
    # 20 N m on every joint spins the light wrist joints past the plant's blow-up bound (set
    # to 20 here, from 1e6) within a quarter second, the loops still closed to ~2e-9 m
    plant = Plant(system, blowup=20.0)
    with pytest.raises(SimulationDiverged) as info:
        simulate(plant, ConstantTorque(20.0), duration=1.0, compiled=False)
    part = info.value.result
    msg = str(info.value)
    assert msg.startswith("the state blew up") and "loop" not in msg
    assert f"at t = {part.n_samples * 1e-3:.6g} s" in msg  # the step after the last sample
    assert part.status == "diverged" and 1 <= part.n_samples < 1000
    assert np.abs(part.qd).max() < 20.0 <= np.abs(part.qd).max() * 1.1  # it was getting there
    assert part.loop_closure.max() < plant.loop_tolerance
    assert part.message == str(info.value)
    for name in FIXED_FIELDS:
        assert np.all(np.isfinite(getattr(part, name))), name
    path = part.save(tmp_path / "diverged.h5")
    back = SimulationResult.load(path)
    assert back.status == "diverged" and back.message == part.message
    assert back.n_samples == part.n_samples
    assert_same_arrays(part, back)


def test_loop_opening_is_told_from_a_blow_up(system: System, posture: tuple[float, ...]) -> None:
    # The same PD run as pd_run (loops within 4e-14 m over 10 s) on a plant whose loop
    # tolerance is 1e-14 m: it stops at the first sample whose grasp error exceeds it, keeps
    # that sample (its state is good, only the loop is out of tolerance) and says so.
    plant = Plant(system, loop_tolerance=1e-14)
    with pytest.raises(SimulationDiverged) as info:
        simulate(plant, JointPD(kp=50.0, kd=10.0, posture=posture), duration=1.0)
    part = info.value.result
    msg = str(info.value)
    print(f"\n{msg}")
    assert msg.startswith("a grasp loop opened") and "blew up" not in msg
    assert part.loop_closure[-1] > 1e-14 and np.all(part.loop_closure[:-1] <= 1e-14)
    assert f"at t = {part.t[-1]:.6g} s" in msg
    assert f"grasp position error {part.loop_closure[-1]:.3g} m > 1e-14 m" in msg


def _planar_arm(name: str, x: float, alpha: float) -> Arm:
    """Three links whose joint axes are all vertical when ``alpha`` = 0 (a planar arm)."""
    links = [
        DHLink(
            DHRow(alpha=alpha if k == 1 else 0.0, a=0.3 if k else 0.0, d=0.0, theta=0.0),
            2.0,
            np.array([0.1, 0.0, 0.0]),
            np.diag([0.01, 0.02, 0.02]),
        )
        for k in range(3)
    ]
    return dh_arm(
        name, links, "modified",
        mount=rigid_transform(np.eye(3), np.array([x, 0.0, 0.4])),
        ee=rigid_transform(np.eye(3), np.array([0.3, 0.0, 0.0])),
        q0=np.array([0.5, -1.0, 0.5]) * np.sign(x),
    )  # fmt: skip


def _two_arm(name: str, alpha: float) -> System:
    return System(
        name=name,
        base=Base(mass=200.0, inertia=np.diag([20.0, 20.0, 20.0]), com=np.zeros(3)),
        arms=(_planar_arm("left", -0.3, alpha), _planar_arm("right", 0.3, alpha)),
        target=Target(mass=2.0, inertia=np.diag([0.01, 0.01, 0.01]), com=np.zeros(3)),
    )


def test_planar_loop_has_singular_constraints() -> None:
    # Two planar arms holding one target: the loop's out-of-plane rows (v_z, w_x, w_y) of
    # J_c are exactly zero, so J_c M^-1 J_c^T is singular and the plant cannot solve for the
    # grasp wrenches. The run stops at once, naming the reason and the joint angles.
    planar = _two_arm("planar", 0.0)
    with pytest.raises(SimulationDiverged) as info:
        simulate(Plant(planar), JointPD(posture=tuple(planar.q0 + 0.1)), duration=0.05)
    msg = str(info.value)
    assert msg.startswith("the grasp constraints became singular") and "at t = 0 s" in msg
    assert f"joint angles {np.round(planar.q0, 6).tolist()} rad" in msg
    assert info.value.result.n_samples == 0
    # tilting one axis of each arm by 0.3 rad makes the same loop regular
    tilted = _two_arm("tilted", 0.3)
    r = simulate(Plant(tilted), JointPD(posture=tuple(tilted.q0 + 0.1)), duration=0.05)
    assert r.status == "ok" and r.loop_closure.max() < 1e-12


def _hold(system: System, K: int, dt: float = 1e-3) -> JointReference:
    """A reference that holds the initial configuration (three joints per arm cannot follow
    the helix's pose)."""
    model = compile_system(system)
    q = model.initial_configuration()
    n = model.n_joints
    T0 = target_pose(model, q)
    return JointReference(
        t=np.arange(K) * dt, q=np.tile(q[7:], (K, 1)), qd=np.zeros((K, n)),
        qdd=np.zeros((K, n)), base=np.tile(q[:7], (K, 1)), base_twist=np.zeros((K, 6)),
        target_position=np.tile(T0[:3, 3], (K, 1)),
        target_quaternion=np.tile([1.0, 0.0, 0.0, 0.0], (K, 1)),
        target_velocity=np.zeros((K, 3)), target_acceleration=np.zeros((K, 3)),
        planned_on=system.name,
    )  # fmt: skip


def test_singular_controller_model_is_its_own_status() -> None:
    # Computed torque on the planar model drives the regular (tilted) plant: the controller's
    # closed-chain solve fails at the first sample, and the message says it is the
    # controller's model, not the plant.
    planar, tilted = _two_arm("planar", 0.0), _two_arm("tilted", 0.3)
    ref = _hold(tilted, 60)
    with pytest.raises(SimulationDiverged) as info:
        simulate(Plant(tilted), CTC.controller(planar, ref), duration=0.05)
    msg = str(info.value)
    assert msg == "the controller model's GJM or closed chain is singular at the measured " \
        "state at t = 0 s"  # fmt: skip
    assert info.value.result.n_samples == 0
    r = simulate(Plant(tilted), CTC.controller(tilted, ref), duration=0.05)
    assert r.status == "ok"


# ----------------------------------------------------------------------------- 6. file


def test_result_file_round_trip(plant: Plant, posture: tuple[float, ...], tmp_path) -> None:
    r = simulate(plant, JointPD(posture=posture), duration=0.1, config={"case": {"name": "t"}})
    assert r.n_samples == 100 and r.status == "ok" and r.message == ""
    path = r.save(tmp_path / "run.h5")
    back = SimulationResult.load(path)
    assert_same_arrays(r, back)
    assert back.controller.keys() == r.controller.keys() == {"e"}
    assert np.array_equal(back.controller["e"], r.controller["e"])
    assert back.units == r.units and back.meta == r.meta and back.status == "ok"
    cfg = tomllib.loads(back.config)
    assert cfg["plant"]["system"] == "paper"
    assert cfg["run"]["control_period_s"] == 1e-3
    assert cfg["controller"]["class"] == "JointPD"
    assert cfg["case"] == {"name": "t"}
    # No silent overwrite: the existing file is left as it was.
    before = path.read_bytes()
    with pytest.raises(FileExistsError):
        r.save(path)
    assert path.read_bytes() == before


# ----------------------------------------------------------------------------- 7. arguments


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"duration": 0.0105}, "duration"),
        ({"duration": 0.0}, "duration"),
        ({"duration": -1.0}, "duration"),
        ({"integrator": "euler"}, "integrator"),
        ({"x0": np.zeros(5)}, "x0"),
        ({"x0": np.zeros((2, 37))}, "x0"),
    ],
)
def test_bad_arguments_are_refused(plant: Plant, kwargs: dict, match: str) -> None:
    args = {"duration": 0.01, **kwargs}
    with pytest.raises(ValueError, match=match):
        simulate(plant, ZeroTorque(), **args)


@pytest.mark.parametrize(
    "steps, match",
    [
        ({"dt_integrator": 3e-4}, "dt_integrator"),
        ({"dt_integrator": 2e-3}, "dt_integrator"),
        ({"dt_integrator": -1e-3}, "dt_integrator"),
        ({"dt_integrator": 0.0}, "dt_integrator"),
        ({"dt_control": 3e-3}, "dt_control"),  # 0.01 s is not a whole number of periods
        ({"dt_control": 0.0}, "dt_control"),
    ],
)
def test_bad_steps_are_refused(plant: Plant, steps: dict, match: str) -> None:
    # dt_integrator must divide dt_control (1 ms) a whole number of times, and dt_control the
    # duration; the message names the offending step (a zero step must not divide by zero).
    with pytest.raises(ValueError, match=match):
        simulate(plant, ZeroTorque(), duration=0.01, **steps)


def test_configuration_only_x0_starts_at_rest(plant: Plant) -> None:
    # x0 of shape (nq,) is a configuration: the run starts from rest there.
    model = plant.model
    r = simulate(plant, ZeroTorque(), duration=0.01, x0=model.initial_configuration())
    assert np.all(r.qd[0] == 0.0) and np.all(r.base_twist[0] == 0.0)
    # Passive and at rest, it stays at rest (up to the Baumgarte response to the ~1e-16
    # loop error of the initial configuration).
    assert np.abs(r.qd).max() < 1e-12 and np.abs(r.base_twist).max() < 1e-12


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"loop_tolerance": 0.0}, "loop_tolerance"),
        ({"blowup": np.nan}, "blowup"),
        ({"baumgarte": (-1.0, 50.0)}, "baumgarte"),
        ({"baumgarte": (50.0,)}, "baumgarte"),
    ],
)
def test_bad_plant_is_refused(system: System, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Plant(system, **kwargs)


# ----------------------------------------------------------------------------- 8. one arm


def test_single_arm_carries_target_as_payload(system: System) -> None:
    # One arm: no loop; the target is a payload merged into the arm's last body. The only
    # force on the target is the wrist wrench, so by Newton-Euler it equals the rate of change
    # of the target's own momentum, d/dt [m v_c; c x m v_c + I_c w] (about O), here by a
    # central difference of the recorded target motion (error O(dt^2): constant torques, no
    # jump at the samples).
    one = system.replace(arms=system.arms[:1])
    plant = Plant(one)
    model = plant.model
    assert model.n_arms == 1 and model.n_joints == 6 and model.with_target
    dt = 1e-3
    r = simulate(plant, ConstantTorque(0.05), duration=1.0, dt_control=dt, compiled=False)
    assert r.status == "ok" and r.ee_wrench.shape == (1000, 1, 6)
    assert np.all(r.loop_closure == 0.0)  # no loops to close
    assert np.abs(r.internal_force).max() < 1e-12  # one grasp: nothing is internal (Eq. 17)
    scale = joint_momentum_scale(model, r)
    print(f"\none arm: momentum drift {momentum_drift(r) / scale:.2e} of {scale:.3g}")
    assert scale > 1e-2 and momentum_drift(r) <= 1e-12 * scale  # measured 6.5e-15

    tgt = one.target
    assert tgt is not None
    mt, com, inertia = tgt.mass, np.asarray(tgt.com), np.asarray(tgt.inertia)
    h = np.empty((r.n_samples, 6))
    for k in range(r.n_samples):
        R = quat_to_rot(r.target_quaternion[k])
        c = r.target_position[k] + R @ com
        v, w = r.target_twist[k, :3], r.target_twist[k, 3:]
        p = mt * (v + np.cross(w, c - r.target_position[k]))
        h[k] = np.concatenate([p, np.cross(c, p) + R @ inertia @ R.T @ w])
    dh = (h[2:] - h[:-2]) / (2 * dt)
    Q, _ = states(r)
    W = np.empty((r.n_samples - 2, 6))
    for k in range(1, r.n_samples - 1):
        pe = end_effector_poses(model, Q[k])[0, :3, 3]
        f, n_e = r.ee_wrench[k, 0, :3], r.ee_wrench[k, 0, 3:]
        W[k - 1] = np.concatenate([f, n_e + np.cross(pe, f)])  # moment about O
    assert np.all(np.isfinite(r.ee_wrench))
    size = np.abs(W).max()
    assert size > 0.05  # nonzero under motion
    assert np.abs(W - dh).max() <= 1e-5 * size
