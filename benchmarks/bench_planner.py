"""Where the time of one long run goes: planning its reference, simulating the closed loop,
writing its result file, against each other in the same run.

One case (default ``LA-tsismc-none``: TDE + tsismc on the base-relative circle, 300 s) is run
as ``spacecoop run`` runs it (:func:`~spacecoop.experiments.run.runner.run_case`, reference
planned window by window, samples streamed to ``result.h5``), once per result-file filter of
:data:`~spacecoop.sim.result.COMPRESSIONS`, and once more at ``record_every = 10``. The
simulation's own meta splits the wall time: ``wall_time_s`` (the compiled control loop),
``reference_time_s`` (the planner, called window by window as the loop asks for rows) and
``write_time_s`` (the sink: metrics sums and HDF5 writing); the rest of the run's total is the
figures and the metrics file.

Targets (issue 20): planning <= 0.5x the closed loop, writing <= 0.3x, the 300-s file <= 100
MB at the full rate. Ends with one ``RESULT`` line.

Usage: ``python benchmarks/bench_planner.py [DURATION_S] [CASE]``.
"""

from __future__ import annotations

import os
import sys
import tempfile
import tomllib
from pathlib import Path

from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import run_case
from spacecoop.sim.result import COMPRESSIONS, DEFAULT_COMPRESSION, SimulationResult

DURATION = float(sys.argv[1]) if len(sys.argv) > 1 else 300.0
CASE = sys.argv[2] if len(sys.argv) > 2 else "LA-tsismc-none"
THIN = 10


def one(case_name: str, out: Path, **run: object) -> dict[str, float]:
    """Times [s] and file size [MB] of one run of ``case_name`` with the ``run`` keys."""
    case = load_case(case_name).with_run(**run)
    outcome = run_case(case, out, duration=DURATION)
    h5 = outcome.directory / "result.h5"
    meta = SimulationResult.load(h5, max_samples=1).meta
    record = tomllib.loads((outcome.directory / "complete.toml").read_text())
    return {
        "sim": float(meta["wall_time_s"]),
        "plan": float(meta.get("reference_time_s", 0.0)),
        "write": float(meta["write_time_s"]),
        "total": float(record["total_time_s"]),
        "mb": os.path.getsize(h5) / 1e6,
        "samples": float(record["samples"]),
    }


def main() -> None:
    rows: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-planner-") as tmp:
        warm = load_case(CASE)
        run_case(warm, Path(tmp) / "warm", duration=0.1)  # kernels loaded, figures imported
        for c in COMPRESSIONS:
            rows[c] = one(CASE, Path(tmp) / c, compression=c)
        rows[f"every{THIN}"] = one(CASE, Path(tmp) / "thin", record_every=THIN)
    print(f"{CASE}, {DURATION:g} s ({rows[DEFAULT_COMPRESSION]['samples']:.0f} samples)")
    print(f"{'run':>10} {'loop s':>8} {'plan s':>8} {'write s':>8} {'total s':>8} {'MB':>8} "
          f"{'plan/loop':>9} {'write/loop':>10}")  # fmt: skip
    for name, r in rows.items():
        plan, write = r["plan"] / r["sim"], r["write"] / r["sim"]
        print(f"{name:>10} {r['sim']:8.2f} {r['plan']:8.2f} {r['write']:8.2f} {r['total']:8.2f} "
              f"{r['mb']:8.1f} {plan:9.2f} {write:10.2f}")  # fmt: skip
    d = rows[DEFAULT_COMPRESSION]
    per = 1e6 / d["samples"]
    print(f"per sample: planning {d['plan'] * per:.1f} us, closed-loop period {d['sim'] * per:.1f} "
          f"us, writing ({DEFAULT_COMPRESSION}) {d['write'] * per:.1f} us")  # fmt: skip
    fields = {
        "duration_s": f"{DURATION:g}",
        "plan_us": f"{d['plan'] * per:.2f}",
        "period_us": f"{d['sim'] * per:.2f}",
        "ratio_plan_loop": f"{d['plan'] / d['sim']:.3f}",
        **{
            f"ratio_write_loop_{c}": f"{rows[c]['write'] / rows[c]['sim']:.3f}"
            for c in COMPRESSIONS
        },
        **{f"mb_{c}": f"{rows[c]['mb']:.1f}" for c in COMPRESSIONS},
        f"mb_every{THIN}": f"{rows[f'every{THIN}']['mb']:.1f}",
        "total_s": f"{d['total']:.2f}",
    }
    print("RESULT " + " ".join(f"{k}={v}" for k, v in fields.items()))


if __name__ == "__main__":
    main()
