"""Numbers of docs/long_horizon.md, part 2: what the internal-force error of a case is made of.

``f_I`` is affine in the generalized force at a fixed state (rigid closed chain), so the
recorded internal force splits exactly into the parts due to the velocity terms (tau = 0,
Baumgarte included), tau_p, tau_I = J_g^T u, the friction -tau_f and the disturbance -tau_d.
Run: ``.venv/bin/python docs/scripts/internal_force_split.py [CASE ...]``.
"""

from __future__ import annotations

import sys

import numpy as np

from spacecoop.dynamics.closed_chain import closed_chain_dynamics
from spacecoop.experiments.cases import FRICTIONS, load_case
from spacecoop.sim.loop import SimulationDiverged, simulate

CASES = sys.argv[1:] or ["B-afismc-stribeck", "B-afismc-linear", "B-ismc_sign-linear"]
STRIDE = 5


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=0))


def internal(model, q, v, tau, baumgarte) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Internal force (6m,) under joint torques ``tau`` alone at state (q, v)."""
    g = np.zeros(6 + model.n_joints)
    g[6:] = tau
    return closed_chain_dynamics(model, q, v, g, baumgarte=baumgarte).internal.ravel()


def main() -> None:
    for name in CASES:
        case = load_case(name)
        plant, ctl, ref, _, kw = case.build()
        try:
            res = simulate(plant, ctl, **kw)
        except SimulationDiverged as exc:
            res = exc.result
        fd = case.f_Id
        sel = res.t >= 1.0
        err = fd - res.internal_force
        print(f"== {name}: {res.status}; internal-force error after 1 s, per component RMS:")
        print("   ", np.array2string(rms(err[sel]), precision=3, max_line_width=200))
        big, peak = rms(err[sel]).max(), np.abs(err[sel]).max()
        print(f"    largest |e| component RMS {big:.3g}, peak {peak:.3g}")
        m = plant.model
        n = m.n_joints
        fric = FRICTIONS[case.plant["friction"]]()
        kind, fp = fric.pack(n)
        amp, w, ph = plant.disturbance.pack(n)
        tp = res.controller["tau_p"]
        tI = res.controller["tau_I"]
        parts = {k: [] for k in ("vel", "tau_p", "tau_I", "friction", "disturbance", "sum-rec")}
        for k in np.flatnonzero(sel)[::STRIDE]:
            q = np.concatenate([res.base_position[k], res.base_quaternion[k], res.q[k]])
            v = np.concatenate([res.base_twist[k], res.qd[k]])
            qd = res.qd[k]
            if kind == 1:
                tf = fp[:, 0] * qd
            elif kind == 2:
                coulomb = fp[:, 1] + fp[:, 2] / np.cosh(fp[:, 4] * qd)
                tf = fp[:, 0] * qd + coulomb * np.tanh(fp[:, 3] * qd)
            else:
                tf = np.zeros(n)
            td = amp * np.sum(np.sin(w * res.t[k] + ph))

            f0 = internal(m, q, v, np.zeros(n), plant.baumgarte)
            pieces = {"vel": f0}
            for key, tj in (
                ("tau_p", tp[k]),
                ("tau_I", tI[k]),
                ("friction", -tf),
                ("disturbance", -td),
            ):
                pieces[key] = internal(m, q, v, tj, plant.baumgarte) - f0
            tot = sum(pieces.values())
            for key, val in pieces.items():
                parts[key].append(val)
            parts["sum-rec"].append(tot - res.internal_force[k])
        for key, vals in parts.items():
            r = rms(np.asarray(vals))
            print(f"    {key:12s} RMS per component max {r.max():9.3g}  (x of arm 1: {r[0]:9.3g})")
        # the drift of tau_p's internal part is what the PI loop must follow
        a = np.asarray(parts["tau_p"]) + np.asarray(parts["friction"]) + np.asarray(parts["vel"])
        d = np.diff(a, axis=0) / (STRIDE * 1e-3)
        print(f"    d/dt (f_I without tau_I) RMS per component max {rms(d).max():.3g} N/s")


if __name__ == "__main__":
    main()
