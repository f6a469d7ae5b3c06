"""A small tuning, read with pandas
`spacecoop tune` searches a case's gains with Optuna, every trial scored on the same Monte
Carlo plants as a study draws them, every sample a Dask task. Here: three AFISMC keys of
case B, 6 trials on 4 plants of 0.4 s each (24 runs on two local workers); then its
`trials.parquet` read with pandas, the best trial and the gains of its `best.toml`. A real
tuning runs 100 trials of 10 s ([Tuning](../tuning.md)).
"""

# %%
# ## The tuning file
#
# Every key is in the [Tuning file](../reference/tuning-file.md) reference. `[search]`
# holds dotted case keys and their ranges (trial 0 is the case's own values, so a range
# must hold them); `[samples]` the plants every trial is scored on, drawn as a study's
# `[monte_carlo]`; a trial's value is the `quantile` of its samples' `metric`, and a
# sample above a constraint scores +inf. `batch` trials are asked together, and their
# samples run at once.

from pathlib import Path

Path("small.toml").write_text("""
name = "small"
description = "AFISMC of case B: Lambda1, the fuzzy width and Ki, 4 plants, 0.4 s"
case = "B-afismc-linear"

[search]
"controller.gains.Lambda1" = { low = 10, high = 5000, log = true }
"controller.fuzzy.width" = { low = 0.001, high = 0.5, log = true }
"controller.internal_force.Ki" = { low = 10, high = 1000, log = true }

[samples]
samples = 4
seed = 1
mass = { spread = 0.2 }
friction = { spread = 0.2 }

[objective]
metric = "rms_position"
quantile = 0.95
constraints = { max_torque = 50.0 }

[budget]
trials = 6
duration_s = 0.4
batch = 2
seed = 0
""")

# %%
# ## Run it
#
# `spacecoop tune` starts a local cluster of `--workers` processes (`--scheduler ADDRESS`
# uses a running one; `--resume` continues after Ctrl-C or a crash). A progress bar shows
# the trials told and the best value so far. `--no-validation` stops after the trials:
# without it the best trial and the starting gains would then be compared on held-out
# plants (`[validation]`) and a report written. `write_best` writes the best trial's case,
# `best.toml`, from the Optuna journal.

import subprocess
import sys


def spacecoop(*args: str) -> None:
    """Run the spacecoop command and print what it says."""
    done = subprocess.run([sys.executable, "-m", "spacecoop.cli", *args],
                          capture_output=True, text=True)  # fmt: skip
    print(done.stdout.strip())
    if done.returncode:
        raise RuntimeError(done.stderr)


spacecoop("tune", "small.toml", "--out", "tune", "--workers", "2", "--no-validation")

from spacecoop.experiments.tuning import load_tuning
from spacecoop.experiments.tuning.run import write_best

tuning = load_tuning("small.toml")
write_best(tuning, Path("tune"))
print([name for p in tuning.params for name in p.names])
print(sorted(p.name for p in Path("tune").iterdir()))

# %%
# ## Read the trials
#
# `trials.parquet` is a parquet dataset in the study row format: one row per (trial,
# sample), the trial's parameters as `param.<name>` columns, the Monte Carlo draws and
# every metric (`rms_position` in m, `max_torque` in N m). A trial's value is the 0.95
# quantile of its 4 samples, without interpolation: here the worst of them.

import numpy as np
import pandas as pd

rows = pd.read_parquet("tune/trials.parquet")
params = [c for c in rows.columns if c.startswith("param.")]
trials = rows.groupby("trial").agg(
    **{c.removeprefix("param.controller."): (c, "first") for c in params},
    worst_rms_position=("rms_position", "max"),
    max_torque=("max_torque", "max"),
)
trials["value"] = trials.worst_rms_position.where(trials.max_torque <= 50.0, np.inf)
pd.set_option("display.width", 120)
pd.set_option("display.max_columns", 10)
print(trials)
best = trials.value.idxmin()
print(f"\nbest: trial {best}, {trials.value[best]:.3e} m against {trials.value[0]:.3e} m "
      "for the case's own gains (trial 0)")  # fmt: skip

# %%
# ## The best gains
#
# `best.toml` is a case file (`spacecoop run tune/best.toml --out runs` runs it at the
# case's full length); its header names the tuning and the trial.

import tomllib

text = Path("tune/best.toml").read_text()
print("\n".join(ln for ln in text.splitlines() if ln.startswith("# ") and "file:" not in ln))
best, start = tomllib.loads(text), tomllib.loads(Path("tune/start.toml").read_text())
for p in tuning.params:
    *tables, leaf = p.key.split(".")
    a, b = start, best
    for t in tables:
        a, b = a[t], b[t]
    print(f"{p.key:30s} start {np.ravel(a[leaf])[0]:9.4g}   tuned {np.ravel(b[leaf])[0]:9.4g}")
