"""How the cost grows with the number of arms (1 to 6) and joints per arm (6 and 7).

Run as ``python benchmarks/bench_scaling.py [--quick]``. Systems, built here:

* 6 joints per arm: m copies of the paper's manipulator 1 (DH rows, Table 1 angles) on the
  paper's base, mounted at 360/m deg spacing about the base z axis, holding the paper's
  target (for m = 1 the target is a payload on the one arm: no loop);
* 7 joints per arm: m Franka Panda arms (``model/robots/panda``, chain ``panda_link0`` ->
  ``panda_hand_tcp``) at the ``panda_pair`` preset's q0, mounted 0.45 m from the base
  centre at 360/m deg spacing, facing it, holding the ``panda_pair`` box.

The grasps are taken at q0, so every loop is closed there whatever the geometry. Timed, per
call, best of 5 (numba loops for spacecoop, a Python loop for Pinocchio, whose per-call
Python overhead of ~1 us is included in its figure):

* ``derivative``: one closed-chain state derivative of the plant (``sim/kernels.derivative``:
  open-tree terms, then the loop constraints' Schur complement; what RK4 calls four times a
  step);
* ``pinocchio``: ``pin.constraintDynamics`` on the twin model of ``tests/_pinocchio.py`` with
  one 6-D ``RigidConstraintModel`` per arm after the first (``pin.aba`` for m = 1), in the
  same run;
* ``period``: one closed-loop control period of TDE + AFISMC (Table 3's gains per arm, the
  algebraic internal-force PI, f_Id = 0) tracking the Eq. 50 helix, 1 kHz, RK4: the
  compiled loop's wall time over 0.5 s divided by the 500 periods.

The last line is machine-readable: ``exponent`` is the least-squares slope of
log(derivative) against log(N) over all systems, N = m n the number of joints;
``ratio_pin_2``, ``ratio_pin_6`` are Pinocchio's time over spacecoop's for 2 and 6 arms of
6 joints (above 1: spacecoop is faster).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import _pinocchio as P  # noqa: E402  (test helper: independent Pinocchio builder)
import _timing  # noqa: E402  (this folder: the shared timing loop)

from spacecoop.control import LawController, find_law  # noqa: E402
from spacecoop.model.presets import load_preset  # noqa: E402
from spacecoop.model.system import System, rigid_transform  # noqa: E402
from spacecoop.planning import initial_state, plan_joint_reference  # noqa: E402
from spacecoop.sim import Plant, simulate  # noqa: E402
from spacecoop.sim import kernels as K  # noqa: E402
from spacecoop.sim.loop import SimulationDiverged, plant_data, plant_model  # noqa: E402

DT = 1e-3
HBAR = {6: (0.26, 0.57, 0.15, 0.25, 0.02, 0.02),  # Table 3
        7: (0.0125, 0.24, 0.0105, 0.12, 0.35, 0.16, 0.0065)}  # cases/robots/PANDA-*  # fmt: skip


def _rz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])


def system(m: int, n: int) -> System:
    if n == 6:
        paper = load_preset("paper")
        arm = paper.arms[0]
        arms = [arm.replace(name=f"arm{k + 1}", mount=rigid_transform(_rz(360.0 * k / m)))
                for k in range(m)]  # fmt: skip
        return paper.replace(name=f"paper_x{m}", arms=tuple(arms))
    pair = load_preset("panda_pair")
    left = pair.arms[0]  # mounted at (-0.45, 0, 0.5) facing +x
    arms = []
    for k in range(m):
        R = _rz(360.0 * k / m)
        T = rigid_transform(R) @ np.asarray(left.mount)
        arms.append(left.replace(name=f"arm{k + 1}", mount=T))
    return pair.replace(name=f"panda_x{m}", arms=tuple(arms))


@njit
def _loop_derivative(count, pm, pd, x, tau, dx):
    s = 0
    for _ in range(count):
        s += K.derivative(pm, pd, x, 0.0, tau, dx)
    return s


def per_call(fn: Any, *args: Any, target_s: float = 0.03, repeats: int = 5) -> float:
    """Best-of-``repeats`` seconds per iteration of ``fn(count, *args)`` (``_timing``)."""
    return _timing.per_call(fn, *args, target_s=target_s, repeats=repeats, start=5)


def derivative_time(plant: Plant, x: np.ndarray) -> float:
    pm = plant_model(plant, DT, 1, "rk4")
    pd = plant_data(plant)
    tau = np.zeros(plant.model.n_joints)
    return per_call(_loop_derivative, pm, pd, x, tau, np.zeros(x.size))


def pinocchio_time(plant: Plant) -> float:
    model = plant.model
    pm, _, ef, lj = P.build(plant.system, with_target=True, target_in_ee1=model.grasps[0])
    pd = pm.createData()
    qp = P.q_to_pin(model.initial_configuration())
    v = np.zeros(pm.nv)
    tau = np.zeros(pm.nv)
    if model.n_arms == 1:
        return per_call(lambda c: [pin.aba(pm, pd, qp, v, tau) for _ in range(c)])
    pin.framesForwardKinematics(pm, pd, qp)
    cms, cds = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
    for a in range(1, model.n_arms):
        fr = pm.frames[ef[a]].placement
        on1 = pd.oMi[lj[0]].inverse() * pd.oMi[lj[a]] * fr
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, pm, lj[a], fr, lj[0], on1,
                                      pin.ReferenceFrame.LOCAL)  # fmt: skip
        cms.append(cm)
        cds.append(cm.createData())
    pin.initConstraintDynamics(pm, pd, cms, cds)
    prox = pin.ProximalSettings(1e-14, 1e-12, 1)

    def loop(c: int) -> None:
        for _ in range(c):
            pin.constraintDynamics(pm, pd, qp, v, tau, cms, cds, prox)

    return per_call(loop)


def period_time(plant: Plant, m: int, n: int, duration: float) -> float | None:
    sysm = plant.system
    steps = int(round(duration / DT))
    try:
        ref = plan_joint_reference(sysm, np.arange(steps) * DT)
    except Exception as exc:  # a system whose helix the planner refuses: no period figure
        print(f"  {sysm.name}: no closed-loop period ({exc})")
        return None
    per = {6: ((20, 30, 20, 20, 20, 20), (25, 35, 25, 25, 25, 25), (360, 400, 360, 360, 360, 360)),
           7: ((20, 30, 20, 20, 20, 20, 20), (25, 35, 25, 25, 25, 25, 25),
               (360, 400, 360, 360, 360, 360, 360))}[n]  # fmt: skip

    afismc = find_law("afismc")
    gains = {"Hbar": list(HBAR[n] * m), "K1": list(per[0] * m), "K2": list(per[1] * m),
             "Lambda1": list(per[2] * m)}  # fmt: skip

    def make() -> LawController:
        return afismc.controller(sysm, ref, gains=gains, internal_force={"f_Id": [0.0] * (6 * m)})

    x0 = initial_state(plant.model, ref)
    try:
        simulate(plant, make(), duration=10 * DT, x0=x0)  # compile / warm
    except (ValueError, RuntimeError, SimulationDiverged) as exc:
        print(f"  {sysm.name}: no closed-loop period ({exc})")
        return None
    best = np.inf
    for _ in range(3):
        try:
            r = simulate(plant, make(), duration=duration, x0=x0)
        except SimulationDiverged as exc:  # gains not tuned for this system: no figure
            print(f"  {sysm.name}: closed loop diverged ({exc})")
            return None
        best = min(best, float(r.meta["wall_time_s"]) / steps)
    return best


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="arms 1, 2, 4 only; 0.2-s loops")
    args = ap.parse_args(argv)
    arms = (1, 2, 4) if args.quick else (1, 2, 3, 4, 5, 6)
    duration = 0.2 if args.quick else 0.5
    rows = []
    print(f"{'arms':>4} {'joints/arm':>10} {'N':>4} {'derivative us':>14} {'pinocchio us':>13} "
          f"{'ratio':>6} {'period us':>10}")  # fmt: skip
    for n in (6, 7):
        for m in arms:
            plant = Plant(system(m, n))
            x0 = np.concatenate([plant.model.initial_configuration(), np.zeros(plant.model.nv)])
            d = derivative_time(plant, x0)
            p = pinocchio_time(plant)
            c = period_time(plant, m, n, duration)
            rows.append((m, n, m * n, d, p, c))
            cs = f"{c * 1e6:10.1f}" if c is not None else f"{'n/a':>10}"
            print(f"{m:4d} {n:10d} {m * n:4d} {d * 1e6:14.2f} {p * 1e6:13.2f} {p / d:6.2f} {cs}",
                  flush=True)  # fmt: skip
    N = np.array([r[2] for r in rows], dtype=float)
    D = np.array([r[3] for r in rows])
    exponent = float(np.polyfit(np.log(N), np.log(D), 1)[0])
    ratio = {r[0]: r[4] / r[3] for r in rows if r[1] == 6}
    r2, r6 = ratio.get(2, float("nan")), ratio.get(6, float("nan"))
    print(f"RESULT exponent={exponent:.2f} ratio_pin_2={r2:.2f} ratio_pin_6={r6:.2f}")


if __name__ == "__main__":
    main()
