"""Numbers of docs/long_horizon.md, part 4: the Python prototype of the projected ISMC.

Runs ``ProjectedISMC`` on the plant, reference and run settings of a registered case (its
controller replaced), then prints the Eq. 51 RMS per axis, the internal-force error RMS after
1 s, and for long runs the 10-s windows. Run:
``.venv/bin/python docs/scripts/pismc_prototype.py CASE [DURATION]``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from spacecoop.control.pismc import ProjectedISMC
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.metrics import pose_errors
from spacecoop.experiments.runner import with_reference
from spacecoop.experiments.windows import window_metrics
from spacecoop.sim.loop import SimulationDiverged, simulate


def main() -> None:
    name = sys.argv[1]
    duration = float(sys.argv[2]) if len(sys.argv) > 2 else None
    case = load_case(name)
    plant, _, ref, _, kw = case.build(duration)
    gains = case.controller["gains"]
    ctl = ProjectedISMC(
        case.controller_system, ref, hbar=tuple(gains["Hbar"]), k1=tuple(gains["K1"]),
        k2=tuple(gains["K2"]), lambda1=tuple(gains.get("Lambda1", 400.0)),
        lambda2=tuple(gains.get("Lambda2", 3.0)),
        delay_steps=int(case.controller.get("delay_steps", 1)),
    )  # fmt: skip
    kw["config"] = {}
    t0 = time.perf_counter()
    try:
        res = simulate(plant, ctl, **kw)
    except SimulationDiverged as exc:
        res = exc.result
    wall = time.perf_counter() - t0
    res = with_reference(res, ref, case.f_Id)
    e = pose_errors(res)
    sel = res.t >= 1.0
    ef = case.f_Id - res.internal_force
    print(
        f"== pismc on {name} ({res.duration:.1f} s, {res.status} {res.message!r}), wall {wall:.0f} s"
    )
    print("   pose RMS x y z rx ry rz:", np.array2string(np.sqrt(np.mean(e**2, 0)), precision=2))
    print(
        f"   internal-force error RMS after 1 s (largest component) "
        f"{np.sqrt(np.mean(ef[sel] ** 2, 0)).max():.3g} N, peak {np.abs(ef[sel]).max():.3g} N"
    )
    print(f"   loop closure max {res.loop_closure.max():.2e} m")
    if res.duration > 20:
        early = window_metrics(res.truncated(11000), plant.model, offset=1.0, stride=100)
        wm = window_metrics(res, plant.model, stride=100)
        print(
            "   window 1-11 s: pose RMS",
            np.array2string(early.pose_rms[0], precision=2),
            f"force RMS {early.force_rms[0]:.3g}",
        )
        for i in range(0, len(wm.t0), max(1, len(wm.t0) // 10)):
            print(
                f"   window {wm.t0[i]:5.0f} s: pose RMS",
                np.array2string(wm.pose_rms[i], precision=2),
                f"force RMS {wm.force_rms[i]:.3g}",
            )
        print(
            "   last window: pose RMS",
            np.array2string(wm.pose_rms[-1], precision=2),
            f"force RMS {wm.force_rms[-1]:.3g}",
        )


if __name__ == "__main__":
    main()
