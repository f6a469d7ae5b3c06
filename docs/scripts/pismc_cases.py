"""Numbers of docs/long_horizon.md, part 5: the compiled projected ISMC against AFISMC.

Runs registered cases in memory (``runner.simulate_case``) and prints, per case, the Eq. 51
RMS per axis, the internal-force error RMS after 1 s (largest component), its peak, the
loop closure and, for runs over 20 s, the 10-s windows (from 1 s, and every 30 s). Options:
``--duration S``; ``--set KEY=VALUE`` (a dotted case key, the value as TOML, e.g.
``--set controller.tde_torque='"applied"'``), applied to every case. Run:
``.venv/bin/python docs/scripts/pismc_cases.py A-pismc-none A-afismc-none [...]``.
"""

from __future__ import annotations

import argparse
import time
import tomllib

import numpy as np

from spacecoop.dynamics.compiled import compile_system
from spacecoop.experiments.analysis.metrics import pose_errors
from spacecoop.experiments.analysis.windows import window_metrics
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import simulate_case


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.2e}" for x in v)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    changes = {}
    for item in args.set:
        key, value = item.split("=", 1)
        changes[key] = tomllib.loads(f"v = {value}")["v"]
    for name in args.cases:
        case = load_case(name)
        if changes:
            case = case.derive(changes)
        t0 = time.perf_counter()
        res = simulate_case(case, args.duration)
        wall = time.perf_counter() - t0
        e = pose_errors(res)
        sel = res.t >= 1.0
        ef = case.f_Id - res.internal_force
        print(f"== {name} ({res.duration:.1f} s, {res.status} {res.message!r}), wall {wall:.1f} s")
        print("   pose RMS x y z rx ry rz:", _fmt(np.sqrt(np.mean(e**2, 0))))
        print(
            f"   internal-force error RMS after 1 s (largest component) "
            f"{np.sqrt(np.mean(ef[sel] ** 2, 0)).max():.3g} N, peak {np.abs(ef[sel]).max():.3g} N"
        )
        print(f"   loop closure max {res.loop_closure.max():.2e} m")
        if res.duration > 20:
            model = compile_system(case.plant_system)
            early = window_metrics(res.truncated(11000), model, offset=1.0, stride=100)
            wm = window_metrics(res, model, stride=100)
            rows = [("1-11 s", early.pose_rms[0], early.force_rms[0])]
            rows += [(f"{wm.t0[i]:.0f} s", wm.pose_rms[i], wm.force_rms[i])
                     for i in range(0, len(wm.t0), 3)]  # fmt: skip
            rows.append(("last", wm.pose_rms[-1], wm.force_rms[-1]))
            for label, pose, force in rows:
                print(f"   window {label:>7s}: pose RMS {_fmt(pose)}  |f_Id - f_I| RMS {force:.3g}")


if __name__ == "__main__":
    main()
