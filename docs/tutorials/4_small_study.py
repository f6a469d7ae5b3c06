"""A small study, read with pandas
A study runs cases many times, over a grid of case keys or Monte Carlo samples of the
plant, on Dask. Here: two methods of case B, two TDE delays, half a second each (4 runs on
one local worker); then its `runs.parquet` read with pandas.
"""

# %%
# ## The study file
#
# Every key is in the [Study file](../reference/study-file.md) reference. `duration_s`
# overrides each case's duration; `[grid]` axes are dotted case keys.

from pathlib import Path

Path("delay.toml").write_text("""
name = "small-delay"
description = "TDE delay 1 and 3 ms, AFISMC and sat, case B"
duration_s = 0.5

[methods]
afismc = "B-afismc-linear"
ismc_sat = "B-ismc_sat-linear"

[grid]
"controller.delay_steps" = [1, 3]
""")

# %%
# ## Run it
#
# `spacecoop study delay.toml --out study --workers 1` does the same from the command
# line (and `--scheduler ADDRESS` on a cluster). Rows are written as runs finish.

from spacecoop.experiments.studies.run import run_study
from spacecoop.experiments.studies.spec import load_study

outcome = run_study(load_study("delay.toml"), "study", workers=1)
print(f"{outcome.ran} runs, {outcome.failed} failed")

# %%
# ## Read the rows
#
# `runs.parquet` is a parquet dataset: one row per run, the varied keys, the status and
# the Eq. 51 metrics (`rms_position` in m, `rms_force` the internal-force error in N).

import pandas as pd

rows = pd.read_parquet("study/runs.parquet")
print(rows[["method", "controller.delay_steps", "status", "rms_position", "rms_force"]])
print()
print(rows.pivot(index="controller.delay_steps", columns="method", values="rms_position"))
