"""Real-time factor of the closed-chain plant: spacecoop against Pinocchio and MuJoCo.

Run as ``python benchmarks/bench_plant.py [--duration S] [--quick]`` (default 10 s of
simulated time; ``--quick`` is 1 s). Scenario, the same in all three simulators: the
``paper`` preset, both arms holding the common target (closed chain), joint PD torques
``tau = 50 (q0 + 0.05 rad - theta) - 10 theta_dot`` computed once per 1 ms control period and
held over it (zero-order hold), classic RK4 with one 1 ms step per control period, from rest
at the preset's initial configuration, no gravity, friction or disturbance.

(a) spacecoop: ``simulate(Plant(system), JointPD(...), duration=...)``; the whole loop
    (control law, four closed-chain derivatives, sampling) runs in numba. A short run first
    loads (or compiles) the numba cache; its time is reported separately as ``first call``.
(b) Pinocchio ``constraintDynamics`` driven from Python: the model of ``tests/_pinocchio.py``
    (target inertia merged into arm 1's last joint, as in spacecoop), the second grasp as a
    6-D ``RigidConstraintModel`` between the two last joints (as in the cross-check tests),
    Baumgarte gains ``Kp = beta^2``, ``Kd = 2 alpha`` from the plant's ``(alpha, beta)``
    through the constraint's corrector. State ``(q, v)`` in Pinocchio's free-flyer
    conventions (body-frame base twist); RK4 stages and the update go through
    ``pin.integrate``, with the stage velocities used as they are (no ``dexp^-1``
    correction: formally second order in the base rotation, but the base turns at
    < 3e-4 rad/s here, so this is far below the agreement printed).
(c) MuJoCo: an MJCF written here from the same Pinocchio model (joint placements and body
    inertias of ``tests/_pinocchio.py`` built without the target), the target a separate
    free body held by two ``weld`` equalities between end-effector sites and grasp sites,
    ``integrator="RK4"``, ``timestep=0.001``, no gravity, no contacts, no damping, one
    ``motor`` per hinge, ``ctrl`` set every step from the same PD law in Python. MuJoCo's
    welds are soft (default ``solref``/``solimp``), so its trajectory only agrees roughly;
    one extra run with much stiffer welds shows the gap is the compliance, not the model.

Wall times are ``time.perf_counter`` around the simulation only (spacecoop: the whole
``simulate`` call, set-up and result assembly included; Pinocchio and MuJoCo: their step
loops, model building excluded), best of 3 repeats (a single repeat if one takes over
20 s). ``rtf = simulated time / wall time``; ratios are
spacecoop's rtf over the other's (above 1: spacecoop is faster). Agreement: the joint
angles of the last sample (t = duration - 1 ms) and the largest difference over all
samples. Then spacecoop's time is broken down by calling its compiled kernels in small
numba loops written here (per call, best of 5): one plant derivative, and inside it
``prepare`` (FK, joint axes and world inertias), ``tree_terms`` (velocities, bias, CRBA,
factorisation) and the constraint solve (``constrained_dynamics`` minus ``tree_terms``);
then a control period (the compiled loop's own wall time from the result's meta, over the
steps) against four derivatives plus ``record`` (sample outputs).

(d) Closed loop: the same ``paper`` plant tracking the Eq. 50 reference with TDE + AFISMC
    and the algebraic PI internal-force loop (``AFISMC.controller(system,
    plan_joint_reference(system, t))``, Table 3's gains), 1 kHz, RK4, from
    ``x0 = initial_state(plant.model, ref)``; next to it ``ZeroTorque`` from the same x0.
    Both are warmed by a short run first, then timed alternately (best of 5 each, the whole
    ``simulate`` call: the closed loop's set-up packs the law and its warm-start rows).
    ``ratio_afismc_zero`` is the closed-loop wall time over the zero-torque one (the cost of
    the control law, its GJM and the algebraic loop's extra plant derivative per period).
    The projected law (``PISMC``, same gains, the closure basis rebuilt every period) is
    timed the same way in the same alternation: ``rtf_pismc`` and ``ratio_pismc_afismc``
    (its wall time over AFISMC's; target <= 1.2, issue 12).
    TDE + task-space ISMC (``TSISMC``, its default gains) is timed in the same rotation:
    ``rtf_tsismc`` and ``ratio_tsismc_afismc``, its wall time over AFISMC's (issue 12:
    <= 1.2).

The last line is machine-readable. Targets (reported, never asserted): ``rtf >= 100``,
``ratio_pin >= 3.5``, ``ratio_mujoco >= 3.5``, ``ratio_afismc_zero <= 1.5``,
``ratio_pismc_afismc <= 1.2``, ``ratio_tsismc_afismc <= 1.2``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numba
import numpy as np
import pinocchio as pin
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import _pinocchio as P  # noqa: E402  (test helper: independent Pinocchio builder)
import _timing  # noqa: E402  (this folder: the shared timing loop)

from spacecoop.control import (  # noqa: E402
    JointPD,
    ZeroTorque,
)
from spacecoop.control import loop as closed_loop_kernels  # noqa: E402
from spacecoop.control.internal_force import paper_f_id  # noqa: E402
from spacecoop.control.laws.afismc import AFISMC  # noqa: E402
from spacecoop.control.laws.pismc import PISMC  # noqa: E402
from spacecoop.control.laws.tsismc import TSISMC  # noqa: E402
from spacecoop.dynamics import entry  # noqa: E402
from spacecoop.dynamics.closed_chain_kernels import constrained_dynamics  # noqa: E402
from spacecoop.model.presets import load_preset  # noqa: E402
from spacecoop.planning import initial_state, plan_joint_reference  # noqa: E402
from spacecoop.sim import Plant, simulate  # noqa: E402
from spacecoop.sim import kernels as K  # noqa: E402
from spacecoop.sim.loop import plant_data, plant_model  # noqa: E402

KP, KD, OFFSET = 50.0, 10.0, 0.05  # PD gains [N m/rad], [N m s/rad]; posture offset [rad]
DT = 1e-3  # control period = integrator step [s]
REPEATS = 3
LONG_RUN_S = 20.0  # above this wall time per repeat, do not repeat
WARM_S = 0.01  # warm-up run of spacecoop [s simulated]
STIFF_WELD = 'solref="0.002 1" solimp="0.999 0.9999 0.001"'
CLOSED_LOOP_REPEATS = 5  # alternating repeats of the closed-loop and zero-torque runs
RATIO_AFISMC_MAX = 1.5  # requirement: the closed-loop run costs at most this x zero torque
RATIO_PISMC_MAX = 1.2  # requirement (issue 12): pismc costs at most this x AFISMC
RATIO_TSISMC_MAX = 1.2  # issue 12: a tsismc control period costs at most this x AFISMC's


def best_of(fn: Callable[[], tuple[float, Any]]) -> tuple[float, Any]:
    """Smallest wall time of up to ``REPEATS`` calls of ``fn`` (returns ``(wall, output)``)."""
    best, out = fn()
    for _ in range(REPEATS - 1):
        if best > LONG_RUN_S:
            break
        w, o = fn()
        if w < best:
            best, out = w, o
    return best, out


# --------------------------------------------------------------------------- (a) spacecoop


def run_spacecoop(plant: Plant, ctrl: JointPD, duration: float) -> tuple[float, Any]:
    t0 = time.perf_counter()
    res = simulate(plant, ctrl, duration=duration, dt_control=DT, integrator="rk4")
    return time.perf_counter() - t0, res


# --------------------------------------------------------------------------- (b) Pinocchio


def set_baumgarte(cmod: Any, kp: float, kd: float) -> str:
    """Set the constraint's Baumgarte corrector (Pinocchio 3 or 4 API); describe what was set."""
    try:
        if hasattr(cmod, "corrector"):  # Pinocchio 3: per-direction gain vectors
            cmod.corrector.Kp = np.full(6, kp)
            cmod.corrector.Kd = np.full(6, kd)
            got = (float(np.max(cmod.corrector.Kp)), float(np.max(cmod.corrector.Kd)))
        elif hasattr(cmod, "setBaumgarteCorrectorParameters"):  # Pinocchio 4: scalar gains
            cmod.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(kp, kd))
            bp = cmod.m_baumgarte_parameters
            got = (float(bp.Kp), float(bp.Kd))
        else:
            return "none (no corrector in this Pinocchio)"
    except (AttributeError, TypeError) as exc:
        return f"none (could not set the corrector: {exc})"
    if not np.allclose(got, (kp, kd)):
        return f"none (corrector reads back {got})"
    return f"Kp = {got[0]:g} 1/s^2, Kd = {got[1]:g} 1/s"


def pinocchio_setup(plant: Plant) -> dict[str, Any]:
    model = plant.model
    pm, _, ef, lj = P.build(plant.system, with_target=True, target_in_ee1=model.grasps[0])
    pd = pm.createData()
    qp0 = P.q_to_pin(model.initial_configuration())
    pin.framesForwardKinematics(pm, pd, qp0)
    # grasp 2: arm 2's end-effector frame (on its last joint) held to the matching frame on
    # arm 1's last joint (which carries the target), 6-D, LOCAL
    fr2 = pm.frames[ef[1]].placement
    pl1 = pd.oMi[lj[0]].inverse() * pd.oMi[lj[1]] * fr2
    cmod = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_6D, pm, lj[1], fr2, lj[0], pl1, pin.ReferenceFrame.LOCAL
    )
    alpha, beta = plant.baumgarte
    corrector = set_baumgarte(cmod, beta * beta, 2.0 * alpha)
    cms = pin.StdVec_RigidConstraintModel()
    cms.append(cmod)
    cds = pin.StdVec_RigidConstraintData()
    cds.append(cmod.createData())
    pin.initConstraintDynamics(pm, pd, cms, cds)
    prox = pin.ProximalSettings(1e-14, 1e-12, 1)  # mu = 1e-12, one iteration: exact KKT
    loop = (lj, fr2, pl1)
    return dict(pm=pm, pd=pd, cms=cms, cds=cds, prox=prox, q0=qp0, corrector=corrector, loop=loop)


def run_pinocchio(s: dict[str, Any], post: np.ndarray, duration: float) -> tuple[float, Any]:
    pm, pd, cms, cds, prox = s["pm"], s["pd"], s["cms"], s["cds"], s["prox"]
    fd, integrate = pin.constraintDynamics, pin.integrate
    n_steps = int(round(duration / DT))
    h, h2, h6 = DT, 0.5 * DT, DT / 6.0
    n = post.size
    qs = np.zeros((n_steps, n))
    q = s["q0"].copy()
    v = np.zeros(pm.nv)
    tau = np.zeros(pm.nv)
    t0 = time.perf_counter()
    for k in range(n_steps):
        th = q[7:]
        qs[k] = th
        tau[6:] = KP * (post - th) - KD * v[6:]  # held over the step
        a1 = fd(pm, pd, q, v, tau, cms, cds, prox)
        v2 = v + h2 * a1
        a2 = fd(pm, pd, integrate(pm, q, h2 * v), v2, tau, cms, cds, prox)
        v3 = v + h2 * a2
        a3 = fd(pm, pd, integrate(pm, q, h2 * v2), v3, tau, cms, cds, prox)
        v4 = v + h * a3
        a4 = fd(pm, pd, integrate(pm, q, h * v3), v4, tau, cms, cds, prox)
        q = integrate(pm, q, h6 * (v + 2.0 * (v2 + v3) + v4))
        v = v + h6 * (a1 + 2.0 * (a2 + a3) + a4)
    wall = time.perf_counter() - t0
    return wall, (qs, q, v)


def pinocchio_loop_error(s: dict[str, Any], q: np.ndarray) -> float:
    """Largest entry of the 6-D grasp-2 error (log6, LOCAL) at Pinocchio configuration q."""
    pm, pd = s["pm"], s["pd"]
    lj, fr2, pl1 = s["loop"]
    pin.forwardKinematics(pm, pd, q)
    err = pin.log6((pd.oMi[lj[0]] * pl1).inverse() * pd.oMi[lj[1]] * fr2)
    return float(np.abs(err.vector).max())


# --------------------------------------------------------------------------- (c) MuJoCo


def _num(x: Any) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(x))


def _quat(R: np.ndarray) -> np.ndarray:
    c = pin.Quaternion(np.asarray(R)).coeffs()  # x, y, z, w
    return np.array([c[3], c[0], c[1], c[2]])


def _inertial(inertia: Any) -> str:
    J = inertia.inertia  # about the CoM, body frame
    full = [J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]
    return (
        f'<inertial pos="{_num(inertia.lever)}" mass="{inertia.mass:.17g}" '
        f'fullinertia="{_num(full)}"/>'
    )


def mjcf(plant: Plant, weld_options: str = "") -> str:
    """MJCF of the closed chain from the Pinocchio model of ``tests/_pinocchio.py``."""
    system, model = plant.system, plant.model
    pm, _, ef, _ = P.build(system, with_target=False)
    pd = pm.createData()
    q0 = model.initial_configuration()
    pin.framesForwardKinematics(pm, pd, P.q_to_pin(q0))
    children: dict[int, list[int]] = {i: [] for i in range(pm.njoints)}
    for i in range(2, pm.njoints):
        children[pm.parents[i]].append(i)

    def body(i: int, ind: str) -> list[str]:
        pl = pm.jointPlacements[i]
        name = pm.names[i]
        out = [
            f'{ind}<body name="{name}" pos="{_num(pl.translation)}" '
            f'quat="{_num(_quat(pl.rotation))}">',
            f'{ind}  <joint name="{name}" type="hinge" axis="0 0 1"/>',
            f"{ind}  {_inertial(pm.inertias[i])}",
        ]
        for fid in ef:
            fr = pm.frames[fid]
            if fr.parentJoint == i:
                fp = fr.placement
                out.append(
                    f'{ind}  <site name="{fr.name}" pos="{_num(fp.translation)}" '
                    f'quat="{_num(_quat(fp.rotation))}"/>'
                )
        for c in children[i]:
            out += body(c, ind + "  ")
        out.append(f"{ind}</body>")
        return out

    tgt = system.target
    assert tgt is not None
    T_t = pd.oMf[ef[0]].homogeneous @ model.grasps[0]  # target pose at q0
    t_inertia = pin.Inertia(tgt.mass, np.array(tgt.com), np.array(tgt.inertia))
    xml = [
        f'<mujoco model="{system.name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.001" integrator="RK4" gravity="0 0 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        '  <default><joint damping="0" armature="0"/><geom contype="0" conaffinity="0"/></default>',
        "  <worldbody>",
        f'    <body name="base" pos="{_num(q0[:3])}" quat="{_num(q0[3:7])}">',
        '      <freejoint name="base"/>',
        f"      {_inertial(pm.inertias[1])}",
    ]
    for c in children[1]:
        xml += body(c, "      ")
    xml += [
        "    </body>",
        f'    <body name="target" pos="{_num(T_t[:3, 3])}" quat="{_num(_quat(T_t[:3, :3]))}">',
        '      <freejoint name="target"/>',
        f"      {_inertial(t_inertia)}",
    ]
    for a in range(len(ef)):
        G = np.linalg.inv(model.grasps[a])  # end-effector a's frame in the target frame
        xml.append(
            f'      <site name="grasp{a + 1}" pos="{_num(G[:3, 3])}" '
            f'quat="{_num(_quat(G[:3, :3]))}"/>'
        )
    xml += ["    </body>", "  </worldbody>", "  <equality>"]
    for a, fid in enumerate(ef):
        xml.append(f'    <weld site1="{pm.frames[fid].name}" site2="grasp{a + 1}" {weld_options}/>')
    xml += ["  </equality>", "  <actuator>"]
    xml += [f'    <motor joint="{pm.names[i]}"/>' for i in range(2, pm.njoints)]
    xml += ["  </actuator>", "</mujoco>"]
    return "\n".join(xml)


def run_mujoco(
    mm: Any, q0: np.ndarray, post: np.ndarray, duration: float
) -> tuple[float, np.ndarray]:
    dd = mujoco.MjData(mm)
    n = post.size
    dd.qpos[: 7 + n] = q0  # base (p, w x y z) and joints; the target keeps its qpos0
    mujoco.mj_forward(mm, dd)
    n_steps = int(round(duration / DT))
    qs = np.zeros((n_steps, n))
    qpos, qvel, ctrl = dd.qpos, dd.qvel, dd.ctrl
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for k in range(n_steps):
        th = qpos[7 : 7 + n]
        qs[k] = th
        ctrl[:] = KP * (post - th) - KD * qvel[6 : 6 + n]
        step(mm, dd)
    return time.perf_counter() - t0, qs


# --------------------------------------------------------------------------- (d) closed loop


def closed_loop(plant: Plant, duration: float) -> dict[str, Any]:
    """TDE + AFISMC, TDE + pismc (algebraic PI) and zero torque from the same on-reference
    x0, warm, timed alternately."""
    system = plant.system
    n_steps = int(round(duration / DT))
    ref = plan_joint_reference(system, np.arange(n_steps) * DT)
    x0 = initial_state(plant.model, ref)

    def afismc() -> Any:
        return AFISMC.controller(system, ref)

    def pismc() -> Any:
        return PISMC.controller(system, ref)

    def tsismc() -> Any:
        return TSISMC.controller(system, ref)

    def timed(make: Callable[[], Any], d: float) -> tuple[float, Any]:
        ctrl = make()
        t0 = time.perf_counter()
        res = simulate(plant, ctrl, duration=d, dt_control=DT, integrator="rk4", x0=x0)
        return time.perf_counter() - t0, res

    laws = (("afismc", afismc), ("pismc", pismc), ("tsismc", tsismc), ("zero", ZeroTorque))
    for _, make in laws:  # load the numba caches, build the dispatchers
        timed(make, WARM_S)
    walls: dict[str, float] = {name: np.inf for name, _ in laws}
    results: dict[str, Any] = {}
    for _ in range(CLOSED_LOOP_REPEATS):
        for name, make in laws:
            w, res = timed(make, duration)
            if w < walls[name]:
                walls[name], results[name] = w, res
    res = results["afismc"]
    e_pos = ref.target_position - res.target_position
    f_id = np.array(paper_f_id(plant.model.n_arms))
    k1 = min(1000, n_steps - 1)
    return {
        "wall_afismc": walls["afismc"],
        "wall_pismc": walls["pismc"],
        "wall_tsismc": walls["tsismc"],
        "wall_zero": walls["zero"],
        "loop_afismc": float(res.meta.get("wall_time_s", walls["afismc"])),
        "loop_pismc": float(results["pismc"].meta.get("wall_time_s", walls["pismc"])),
        "loop_tsismc": float(results["tsismc"].meta.get("wall_time_s", walls["tsismc"])),
        "loop_zero": float(results["zero"].meta.get("wall_time_s", walls["zero"])),
        "pose_rms": np.sqrt(np.mean(e_pos**2, axis=0)),
        "fi_rms": float(np.sqrt(np.mean((res.internal_force[k1:] - f_id) ** 2))),
    }


# --------------------------------------------------------------------------- breakdown


@njit
def _loop_derivative(count, pm, pd, x, tau, dx):
    s = 0
    for _ in range(count):
        s += K.derivative(pm, pd, x, 0.0, tau, dx)
    return s


@njit
def _loop_prepare(count, mf, mi, q, kdata):
    for _ in range(count):
        entry.prepare_views(mf, mi, q, kdata)
    return 0


@njit
def _loop_tree(count, mf, mi, q, v, ws):
    kdata = entry.prepare(mf, mi, q, ws)
    s = 0
    for _ in range(count):
        s += entry.tree_terms(mf, mi, q, v, kdata)
    return s


@njit
def _loop_constrained(count, mf, mi, clf, q, v, g, alpha, beta, ws, a, lam):
    kdata = entry.prepare(mf, mi, q, ws)
    s = 0
    for _ in range(count):
        s += constrained_dynamics((mf, mi, clf), q, v, g, alpha, beta, kdata, a, lam)
    return s


@njit
def _loop_record(count, pm, pd, x, tau, dx, out):
    K.derivative(pm, pd, x, 0.0, tau, dx)
    s = 0.0
    for _ in range(count):
        s += K.record(pm, pd, x, out, 0)
    return s


per_call = _timing.per_call


def _py_loop(fn: Callable[..., Any]) -> Callable[..., Any]:
    def loop(count: int, *args: Any) -> None:
        for _ in range(count):
            fn(*args)

    return loop


def breakdown(plant: Plant, x: np.ndarray, tau: np.ndarray) -> dict[str, float]:
    """Per-call times [s] of spacecoop's kernels at state ``x`` under joint torques ``tau``."""
    m = plant.model
    mf, mi, clf = m.mf, m.mi, m.clf
    nb, na, nq = m.n_joints, m.n_arms, m.nq
    pm = plant_model(plant, DT, 1, "rk4")
    pd = plant_data(plant)
    alpha, beta = plant.baumgarte
    ws = m.new_workspace()
    lam = np.zeros(6 * max(na - 1, 0))
    dx = np.zeros(x.size)
    q, v = x[:nq].copy(), x[nq:].copy()
    g = np.zeros(6 + nb)
    g[6:] = tau
    a = np.zeros(6 + nb)
    out = {"derivative": per_call(_loop_derivative, pm, pd, x, tau, dx)}
    out["prepare"] = per_call(_loop_prepare, mf, mi, q, pd.kdata)
    out["tree_terms"] = per_call(_loop_tree, mf, mi, q, v, ws)
    out["constrained"] = per_call(_loop_constrained, mf, mi, clf, q, v, g, alpha, beta, ws, a, lam)
    samples = K.Samples(
        np.zeros(1), np.zeros((1, x.size)), np.zeros((1, nb)), np.zeros((1, na, 6)),
        np.zeros((1, na, 6)), np.zeros((1, 3)), np.zeros((1, 4)), np.zeros((1, 6)),
        np.zeros((1, 6)), np.zeros(1), np.zeros((1, 0)),
    )  # fmt: skip
    out["record"] = per_call(_loop_record, pm, pd, x, tau, dx, samples)
    return out


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    ap.add_argument("--quick", action="store_true", help="1 s of simulated time")
    args = ap.parse_args(argv)
    duration = 1.0 if args.quick else args.duration
    n_steps = int(round(duration / DT))
    if n_steps < 1 or abs(n_steps * DT - duration) > 1e-9 * max(1.0, duration):
        ap.error(f"--duration must be a positive whole number of {DT} s")
    t_script = time.perf_counter()

    print(
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"pinocchio {pin.__version__}, mujoco {mujoco.__version__}"
    )
    print(f"cpu: {platform.processor() or platform.machine()}, {os.cpu_count()} logical cores")
    system = load_preset("paper")
    plant = Plant(system)
    m = plant.model
    q0 = m.initial_configuration()
    post = q0[7:] + OFFSET
    ctrl = JointPD(kp=KP, kd=KD, posture=tuple(post))
    print(
        f"system {system.name!r}: {m.n_arms} arms, {m.n_joints} joints, closed chain; "
        f"JointPD kp={KP:g} kd={KD:g} posture=q0+{OFFSET:g} rad; RK4, dt = {DT * 1e3:g} ms; "
        f"{duration:g} s simulated = {n_steps} steps; Baumgarte (alpha, beta) = {plant.baumgarte}"
    )

    # (a) spacecoop
    t0 = time.perf_counter()
    simulate(plant, ctrl, duration=WARM_S, dt_control=DT)
    first = time.perf_counter() - t0
    loop = closed_loop_kernels.run
    hits, misses = sum(loop.stats.cache_hits.values()), sum(loop.stats.cache_misses.values())
    wall_sc, res = best_of(lambda: run_spacecoop(plant, ctrl, duration))
    rtf = duration / wall_sc
    print("\n(a) spacecoop simulate (compiled loop)")
    print(
        f"  first call ({WARM_S:g} s run, numba cache load or compile): {first:.3f} s "
        f"(loop kernel cache hits {hits}, misses {misses})"
    )
    loop_wall = float(res.meta.get("wall_time_s", wall_sc))
    print(
        f"  wall {wall_sc:.4f} s (best of {REPEATS}), {wall_sc / n_steps * 1e6:.2f} us/step, "
        f"rtf {rtf:.1f}; max loop closure error {res.loop_closure.max():.2e} m"
    )
    print(
        f"  of which the compiled loop {loop_wall:.4f} s (result meta), simulate() set-up and "
        f"result assembly {(wall_sc - loop_wall) * 1e3:.1f} ms"
    )

    # (b) Pinocchio
    s = pinocchio_setup(plant)
    wall_pin, (qs_pin, q_pin_end, _) = best_of(lambda: run_pinocchio(s, post, duration))
    rtf_pin = duration / wall_pin
    print("\n(b) Pinocchio constraintDynamics, RK4 loop in Python")
    print(f"  Baumgarte corrector: {s['corrector']}")
    print(
        f"  wall {wall_pin:.4f} s (best of {REPEATS}), {wall_pin / n_steps * 1e6:.2f} us/step, "
        f"rtf {rtf_pin:.1f}; final grasp-2 error (log6) {pinocchio_loop_error(s, q_pin_end):.2e}"
    )
    qv = (s["q0"], np.zeros(s["pm"].nv), np.r_[np.zeros(6), KP * OFFSET * np.ones(m.n_joints)])
    t_cd = per_call(
        _py_loop(pin.constraintDynamics),
        *(s["pm"], s["pd"], *qv, s["cms"], s["cds"], s["prox"]),
    )
    print(f"  one constraintDynamics call from Python: {t_cd * 1e6:.2f} us")

    # (c) MuJoCo
    xml = mjcf(plant)
    mm = mujoco.MjModel.from_xml_string(xml)
    assert mm.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and mm.nu == m.n_joints
    dd0 = mujoco.MjData(mm)
    dd0.qpos[: m.nq] = q0
    mujoco.mj_forward(mm, dd0)
    weld0 = float(np.abs(dd0.efc_pos[: dd0.nefc]).max()) if dd0.nefc else 0.0
    wall_mj, qs_mj = best_of(lambda: run_mujoco(mm, q0, post, duration))
    rtf_mj = duration / wall_mj
    mm_stiff = mujoco.MjModel.from_xml_string(mjcf(plant, STIFF_WELD))
    wall_mjs, qs_mjs = run_mujoco(mm_stiff, q0, post, duration)
    print("\n(c) MuJoCo mj_step (RK4, 2 welds), PD in Python")
    print(
        f"  model: nq {mm.nq}, nv {mm.nv}, nu {mm.nu}, {mm.neq} welds, "
        f"{len(xml.splitlines())} MJCF lines; initial weld violation {weld0:.1e}"
    )
    print(
        f"  wall {wall_mj:.4f} s (best of {REPEATS}), {wall_mj / n_steps * 1e6:.2f} us/step, "
        f"rtf {rtf_mj:.1f}  [default soft welds]"
    )
    print(
        f"  wall {wall_mjs:.4f} s (1 run), rtf {duration / wall_mjs:.1f}  "
        f"[stiff welds: {STIFF_WELD}]"
    )

    # agreement
    q_sc = res.q
    print(
        f"\nagreement, joint angles [rad] (spacecoop moves the joints by up to "
        f"{np.abs(q_sc[-1] - q_sc[0]).max():.4f} rad):"
    )
    for name, qs in (
        ("Pinocchio", qs_pin),
        ("MuJoCo (default welds)", qs_mj),
        ("MuJoCo (stiff welds)", qs_mjs),
    ):
        d = np.abs(q_sc - qs)
        print(
            f"  |spacecoop - {name}|: last sample (t = {duration - DT:g} s) {d[-1].max():.2e}, "
            f"max over the run {d.max():.2e}"
        )

    # breakdown of spacecoop's time
    nq = m.nq
    x = np.concatenate(
        [res.base_position[-1], res.base_quaternion[-1], q_sc[-1], res.base_twist[-1], res.qd[-1]]
    )
    tau = KP * (post - x[7:nq]) - KD * x[nq + 6 :]
    b = breakdown(plant, x, tau)
    d = b["derivative"]
    solve = b["constrained"] - b["tree_terms"]
    other = d - b["prepare"] - b["constrained"]
    period = loop_wall / n_steps
    rest = period - 4 * d - b["record"]
    print("\nspacecoop breakdown (state at the last sample, per call, numba loops, best of 5):")
    print(f"  derivative: {d * 1e6:.2f} us")
    for label, t in (
        ("prepare (FK, joint axes, world inertias)", b["prepare"]),
        ("tree_terms (velocities, bias, CRBA, LTL)", b["tree_terms"]),
        ("constraint solve (J_c, Schur, KKT)", solve),
        ("rest (friction, disturbance, rates)", other),
    ):
        print(f"    {label:<42s} {t * 1e6:7.2f} us  {t / d:6.1%}")
    print(f"  control period (compiled loop wall / steps): {period * 1e6:.2f} us")
    for label, t in (
        ("4 derivatives (RK4)", 4 * d),
        ("record (wrenches, momentum, loop error)", b["record"]),
        ("rest (control law, RK4 updates, storage)", rest),
    ):
        print(f"    {label:<42s} {t * 1e6:7.2f} us  {t / period:6.1%}")

    # (d) closed loop
    cl = closed_loop(plant, duration)
    rtf_af = duration / cl["wall_afismc"]
    rtf_ts = duration / cl["wall_tsismc"]
    ratio_af = cl["wall_afismc"] / cl["wall_zero"]
    rtf_pi = duration / cl["wall_pismc"]
    ratio_pi = cl["wall_pismc"] / cl["wall_afismc"]
    ratio_ts = cl["wall_tsismc"] / cl["wall_afismc"]
    print(
        "\n(d) closed loop: TDE + AFISMC + PI (algebraic) vs zero torque, same x0 on the reference"
    )
    for label, w, lw in (
        ("TDE + AFISMC", cl["wall_afismc"], cl["loop_afismc"]),
        ("TDE + pismc", cl["wall_pismc"], cl["loop_pismc"]),
        ("tsismc", cl["wall_tsismc"], cl["loop_tsismc"]),
        ("zero torque", cl["wall_zero"], cl["loop_zero"]),
    ):
        print(
            f"  {label:<13s} wall {w:.4f} s (best of {CLOSED_LOOP_REPEATS}), "
            f"{w / n_steps * 1e6:.2f} us/step, rtf {duration / w:.1f}; compiled loop {lw:.4f} s"
        )
    print(
        f"  ratio closed loop / zero torque: {ratio_af:.2f} (requirement <= "
        f"{RATIO_AFISMC_MAX:g}: {'met' if ratio_af <= RATIO_AFISMC_MAX else 'NOT met'}); "
        f"loops only {cl['loop_afismc'] / cl['loop_zero']:.2f}"
    )
    print(
        f"  ratio pismc / AFISMC: {ratio_pi:.2f} (requirement <= {RATIO_PISMC_MAX:g}: "
        f"{'met' if ratio_pi <= RATIO_PISMC_MAX else 'NOT met'}); "
        f"loops only {cl['loop_pismc'] / cl['loop_afismc']:.2f}"
    )
    print(
        f"  tsismc / AFISMC: {ratio_ts:.2f} (requirement <= {RATIO_TSISMC_MAX:g}: "
        f"{'met' if ratio_ts <= RATIO_TSISMC_MAX else 'NOT met'}); loops only "
        f"{cl['loop_tsismc'] / cl['loop_afismc']:.2f}"
    )
    print(
        f"  tracking: target position RMS {np.array2string(cl['pose_rms'], precision=2)} m, "
        f"internal-force error RMS after 1 s {cl['fi_rms']:.3f} N"
    )

    print(
        f"\ntargets (not asserted): rtf >= 100: {rtf:.1f}; ratio_pin >= 3.5: "
        f"{rtf / rtf_pin:.2f}; ratio_mujoco >= 3.5: {rtf / rtf_mj:.2f}; "
        f"ratio_afismc_zero <= {RATIO_AFISMC_MAX:g}: {ratio_af:.2f}; "
        f"ratio_pismc_afismc <= {RATIO_PISMC_MAX:g}: {ratio_pi:.2f}"
    )
    print(f"script wall time {time.perf_counter() - t_script:.1f} s")
    print(
        f"RESULT rtf={rtf:.1f} rtf_pin={rtf_pin:.1f} rtf_mujoco={rtf_mj:.1f} "
        f"ratio_pin={rtf / rtf_pin:.2f} ratio_mujoco={rtf / rtf_mj:.2f} "
        f"rtf_afismc={rtf_af:.1f} ratio_afismc_zero={ratio_af:.2f} "
        f"rtf_pismc={rtf_pi:.1f} ratio_pismc_afismc={ratio_pi:.2f} "
        f"rtf_tsismc={rtf_ts:.1f} ratio_tsismc_afismc={ratio_ts:.2f}"
    )


if __name__ == "__main__":
    main()
