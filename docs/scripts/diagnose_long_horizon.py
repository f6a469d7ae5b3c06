"""Numbers of docs/long_horizon.md, part 1: the closure-inconsistent part of s over 40 s.

Run from the repository root: ``.venv/bin/python docs/scripts/diagnose_long_horizon.py``.
"""

from __future__ import annotations

import sys

import numpy as np

from spacecoop.dynamics.closure import closure_basis
from spacecoop.experiments.cases import load_case
from spacecoop.sim.loop import SimulationDiverged, simulate

DURATION = float(sys.argv[1]) if len(sys.argv) > 1 else 40.0
CASES = sys.argv[2:] or ["A-ismc_sign-none", "A-afismc-none", "A-ismc_sat-none"]
STRIDE = 50  # samples between evaluations of the closure basis (50 ms)


def main() -> None:
    for name in CASES:
        case = load_case(name)
        plant, ctl, ref, _, kw = case.build(DURATION)
        try:
            res = simulate(plant, ctl, **kw)
        except SimulationDiverged as exc:
            res = exc.result
        K = res.n_samples
        g = case.controller["gains"]
        K1, K2 = np.asarray(g["K1"], float), np.asarray(g["K2"], float)
        e = ref.q[:K] - res.q
        ed = ref.qd[:K] - res.qd
        ie = np.concatenate([[np.zeros(e.shape[1])], np.cumsum(0.5 * 1e-3 * (e[1:] + e[:-1]), 0)])
        s_rec = (ed - ed[0]) + K1 * (e - e[0]) + K2 * ie
        s = res.controller["s"]
        qf = np.concatenate([res.base_position, res.base_quaternion, res.q], axis=1)
        print(f"== {name}: {res.status} {res.message!r} samples {K}")
        print(f"   max |s - reconstructed s| = {np.abs(s - s_rec).max():.2e}")
        print("   t[s]  |s|   |Ps|  |Ps|/|s|  |P ed'| |P K1e'| |P K2ie| |tau| |fI-fId| loop")
        fI = res.internal_force - np.asarray(case.f_Id)
        for k in list(range(0, K, 1000 if DURATION <= 60 else 10000)) + [K - 1]:
            B = closure_basis(plant.model, qf[k])
            parts = [(ed - ed[0])[k], (K1 * (e - e[0]))[k], (K2 * ie)[k]]
            ps = np.linalg.norm(s[k] @ B)
            ns = np.linalg.norm(s[k])
            pp = [np.linalg.norm(p @ B) for p in parts]
            print(
                f"  {res.t[k]:6.2f} {ns:.2e} {ps:.2e} {ps / max(ns, 1e-300):.3f}  "
                f"{pp[0]:.1e} {pp[1]:.1e} {pp[2]:.1e} {np.linalg.norm(res.tau[k]):.2e} "
                f"{np.linalg.norm(fI[k]):.2e} {res.loop_closure[k]:.1e}"
            )
        if "r" in res.controller:
            r = res.controller["r"]
            print(
                "   |r| at 1 s, 10 s, end:",
                [f"{np.linalg.norm(r[min(i, K - 1)]):.3g}" for i in (1000, 10000, K - 1)],
            )


if __name__ == "__main__":
    main()
