"""Study throughput: a 200-run Monte Carlo of ``B-afismc-linear`` on 1 and on 2 local workers.

Each sample perturbs case B's plant (link masses and inertias +-20 %, friction +-20 %,
uniform) and runs the full 10 s at 1 ms; the reference is planned once, on the nominal
model, and shared (``reference.plan_on = "controller"``: planning on each perturbed plant
would add ~0.5 s per run). The clock runs from the first submission to the last row written;
the LocalCluster's start-up and its workers' warm-up (loading the compiled kernels) are
outside it, as they are paid once per study, not per run.

Ends with ``RESULT runs_per_s_1=... runs_per_s_2=... efficiency=...`` where efficiency is
``runs_per_s_2 / (2 runs_per_s_1)``. Targets: ``runs_per_s_2 >= 5.5`` (1000 ten-second runs
in 3 minutes on 2 cores) and efficiency >= 0.9.

Usage: ``python benchmarks/bench_study.py [--runs 200]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

STUDY = """\
name = "bench-study"
description = "bench_study.py: Monte Carlo of B-afismc-linear"
seed = 1
[methods]
afismc = "B-afismc-linear"
[set]
"reference.plan_on" = "controller"
[monte_carlo]
samples = {samples}
mass = 0.2
inertia = 0.2
friction = 0.2
"""


def _rate(workers: int, samples: int, folder: Path) -> float:
    from distributed import Client, LocalCluster
    from rich.console import Console

    from spacecoop.experiments.studies.run import WarmUp, run_study
    from spacecoop.experiments.studies.spec import load_study

    spec = folder / f"study-{workers}.toml"
    spec.write_text(STUDY.format(samples=samples), encoding="utf-8")
    study = load_study(spec)
    cluster = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
    )
    client = Client(cluster)
    try:
        client.register_plugin(WarmUp())  # warm before the clock starts
        client.run(lambda: None)
        t0 = time.perf_counter()
        out = run_study(
            study, folder / f"out-{workers}", client=client, console=Console(quiet=True)
        )
        wall = time.perf_counter() - t0
    finally:
        client.close()
        cluster.close()
    if out.failed:
        raise RuntimeError(f"{out.failed} of {out.ran} runs failed")
    print(
        f"{workers} worker(s): {out.ran} runs in {wall:.1f} s = {out.ran / wall:.2f} runs/s "
        f"(loop {out.rate:.2f} runs/s)"
    )
    return out.rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        r1 = _rate(1, args.runs, Path(tmp))
        r2 = _rate(2, args.runs, Path(tmp))
    print(f"load average after: {os.getloadavg()}")
    print(f"RESULT runs_per_s_1={r1:.3f} runs_per_s_2={r2:.3f} efficiency={r2 / (2 * r1):.3f}")


if __name__ == "__main__":
    main()
