"""Run a case, change a gain, compare two runs
Run case A with TDE + AFISMC for one second, change one gain in a copy of its case file,
run the copy, and compare the two runs from their `result.h5` files. The same works for
any registered case (`spacecoop cases` lists them) and any case file of your own.
"""

# %%
# ## Run a registered case
#
# `spacecoop run` writes one folder per run: `result.h5` (every sample), `metrics.csv`
# (Eq. 51), figures, `case.toml` (the case as run) and `complete.toml`. `--duration`
# shortens the run; the report would mark such a run as modified from the paper's 10 s.

import subprocess
import sys
from pathlib import Path


def spacecoop(*args: str) -> None:
    """Run the spacecoop command and print what it says."""
    done = subprocess.run([sys.executable, "-m", "spacecoop.cli", *args],
                          capture_output=True, text=True)  # fmt: skip
    print(done.stdout.strip())
    if done.returncode:
        raise RuntimeError(done.stderr)


spacecoop("run", "A-afismc-none", "--out", "runs", "--duration", "1")
print(sorted(p.name for p in Path("runs/A-afismc-none").iterdir()))

# %%
# ## Change a gain in a copy of the case
#
# A case file is TOML: read the one the run wrote, change the surface gains of Eq. 29
# (`K1`, `K2` per joint, in `[controller.gains]`) and write it under a new name. A copy
# of a registered case is never labelled as the paper's run: it runs under its file's
# name, `stiff.toml` as `stiff`.

import tomllib

import tomli_w

case = tomllib.loads(Path("runs/A-afismc-none/case.toml").read_text())
gains = case["controller"]["gains"]
print("K1 =", gains["K1"])
gains["K1"] = [2 * k for k in gains["K1"]]
gains["K2"] = [4 * k for k in gains["K2"]]  # the same damping ratio, twice the bandwidth
Path("stiff.toml").write_text(tomli_w.dumps(case))
spacecoop("run", "stiff.toml", "--out", "runs")

# %%
# ## Compare the two runs from their result files
#
# `SimulationResult.load` reads a `result.h5` back exactly; `pose_errors` gives the
# target pose error of Eq. 51 per sample (x, y, z in m; rx, ry, rz in rad).

import matplotlib.pyplot as plt
import numpy as np

from spacecoop.experiments.analysis.metrics import pose_errors
from spacecoop.sim import SimulationResult

runs = {
    name: SimulationResult.load(f"runs/{name}/result.h5") for name in ("A-afismc-none", "stiff")
}
fig, ax = plt.subplots(figsize=(7, 3))
for name, result in runs.items():
    e = pose_errors(result)
    rms = np.sqrt(np.mean(e**2, axis=0))
    print(f"{name:14s} RMS x {rms[0]:.2e} m, z {rms[2]:.2e} m, rx {rms[3]:.2e} rad, "
          f"status {result.status}")  # fmt: skip
    ax.semilogy(result.t, np.abs(e[:, 0]) + 1e-12, label=name)
ax.set_xlabel("t [s]")
ax.set_ylabel("|x error| [m]")
ax.legend()
fig.tight_layout()
fig.savefig("x_error.png", dpi=90)
