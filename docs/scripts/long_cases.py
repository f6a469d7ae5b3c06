"""Numbers of docs/long_horizon.md, part 3: the registered long-horizon cases (group "long")
per 10-s window, without writing run folders (``python -m spacecoop.experiments.analysis.windows
OUT`` does the same through the runner, with files and figures).

Run: ``.venv/bin/python docs/scripts/long_cases.py [CASE ...]``.
"""

from __future__ import annotations

import sys
import time

from spacecoop.experiments.analysis.windows import window_metrics
from spacecoop.experiments.cases import case_names, load_case
from spacecoop.experiments.run.runner import with_reference
from spacecoop.sim.loop import SimulationDiverged, simulate


def main() -> None:
    for name in sys.argv[1:] or case_names("long"):
        case = load_case(name)
        t0 = time.perf_counter()
        plant, ctl, ref, _, kw = case.build()
        t1 = time.perf_counter()
        try:
            res = simulate(plant, ctl, **kw)
        except SimulationDiverged as exc:
            res = exc.result
        t2 = time.perf_counter()
        res = with_reference(res, ref, case.f_Id)
        early = window_metrics(res.truncated(min(11000, res.n_samples)), plant.model,
                               offset=1.0, stride=100)  # fmt: skip
        wm = window_metrics(res, plant.model, stride=100)
        print(f"== {name}: {res.status} {res.message!r}; plan {t1 - t0:.0f} s, sim {t2 - t1:.0f} s")
        print(f"   loop closure max {res.loop_closure.max():.2e} m")
        print(
            "   window  pos RMS (max xyz) [m]  rot RMS (max) [rad]  force RMS [N]  |s| RMS  |Ps| RMS"
        )
        rows = [("1-11", early, 0)] + [(f"{wm.t0[i]:.0f}", wm, i) for i in range(len(wm.t0))]
        for label, w, i in rows:
            print(f"   {label:>6}  {w.pose_rms[i, :3].max():.3e}  {w.pose_rms[i, 3:].max():.3e}  "
                  f"{w.force_rms[i]:.3e}  {w.s_rms[i]:.2e}  {w.s_inconsistent_rms[i]:.2e}")  # fmt: skip
        sys.stdout.flush()


if __name__ == "__main__":
    main()
