"""What a law kept in the user's own file costs per control period, against the same law
built in.

Peers, in the same run, on the ``paper`` plant tracking the Eq. 50 reference (TDE, the
algebraic PI internal-force loop, RK4 at 1 ms, from the same on-reference x0):

* ``file``: ``examples/laws/super_twisting.py`` loaded as a case names it
  (``controller.kind = "super_twisting.py:super_twisting"``): hashed, stored, imported as
  ``spacecoop_law_<sha16>`` (:mod:`spacecoop.control.lawfile`);
* ``builtin``: the same source executed as a module of the package
  (``spacecoop._bench_super_twisting``), as a built-in law is;
* ``ismc_sign``: the built-in TDE + ISMC with ``G sgn(s)`` (Eq. 30), the nearest law of the
  package, for scale.

The benchmark compiles into a numba cache of its own (a temporary ``NUMBA_CACHE_DIR``, set
before spacecoop is imported), so the in-memory ``builtin`` module never enters the user's
cache. Each peer is warmed by a short run (compiling its loop), then the three are timed
alternately, best of :data:`REPEATS`; the figure is the compiled loop's own wall time per
control period (``result.meta["wall_time_s"]``). Requirement (issue 18): ``file`` within
1.1x of ``builtin``. Ends with one ``RESULT`` line.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

_CACHE = tempfile.TemporaryDirectory(prefix="bench-lawfile-")
os.environ["NUMBA_CACHE_DIR"] = _CACHE.name  # before spacecoop picks its cache folder

from spacecoop.control import load_law  # noqa: E402
from spacecoop.control.laws.ismc import ISMC_SIGN  # noqa: E402
from spacecoop.model.presets import load_preset  # noqa: E402
from spacecoop.planning import initial_state, plan_joint_reference  # noqa: E402
from spacecoop.sim import Plant, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LAW = ROOT / "examples" / "laws" / "super_twisting.py"
DT = 1e-3
DURATION = 2.0
WARM_S = 0.01
REPEATS = 7
RATIO_MAX = 1.1


def builtin_law() -> Any:
    """The example's Law, executed as the package module ``spacecoop._bench_super_twisting``."""
    name = "spacecoop._bench_super_twisting"
    spec = importlib.util.spec_from_file_location(name, LAW)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module.super_twisting


def main() -> None:
    system = load_preset("paper")
    plant = Plant(system)
    n = int(round(DURATION / DT))
    ref = plan_joint_reference(system, np.arange(n) * DT)
    x0 = initial_state(plant.model, ref)
    laws = {"file": load_law(LAW, "super_twisting"), "builtin": builtin_law(),
            "ismc_sign": ISMC_SIGN}  # fmt: skip
    for name, law in laws.items():
        print(f"{name}: {law!r}, module {law.params_type.__module__}")
        simulate(plant, law.controller(system, ref), duration=WARM_S, x0=x0)
    best = {name: np.inf for name in laws}
    for _ in range(REPEATS):
        for name, law in laws.items():
            res = simulate(plant, law.controller(system, ref), duration=DURATION, x0=x0)
            assert res.status == "ok", res.message
            best[name] = min(best[name], float(res.meta["wall_time_s"]) / n)
    us = {k: 1e6 * v for k, v in best.items()}
    ratio = best["file"] / best["builtin"]
    for name in laws:
        print(f"{name:>9}: {us[name]:.2f} us per control period")
    _CACHE.cleanup()
    print(f"file / builtin = {ratio:.3f} (requirement <= {RATIO_MAX}); "
          f"file / ismc_sign = {best['file'] / best['ismc_sign']:.3f}")  # fmt: skip
    print(f"RESULT period_file_us={us['file']:.2f} period_builtin_us={us['builtin']:.2f} "
          f"period_ismc_sign_us={us['ismc_sign']:.2f} ratio_file_builtin={ratio:.3f} "
          f"ratio_file_ismc_sign={best['file'] / best['ismc_sign']:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
