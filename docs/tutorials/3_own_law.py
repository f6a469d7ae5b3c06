"""Your own control law, run on case B against AFISMC
A control law of your own lives in your own file: one `Law` declaration, the same as the
built-in laws. Here the file is a copy of the example `examples/laws/super_twisting.py`
(TDE + super-twisting integral sliding mode, [Controllers](../concepts/controllers.md));
a case names it, and it runs compiled inside the same loop as the built-in laws. The
first run of a new or edited law file compiles it (about a minute); later runs load it.
"""

# %%
# ## The law file
#
# The file declares its case keys (with units, defaults, bounds and meaning), the bundles
# its compiled function takes, and the function itself. Its declaration, at the end:

import os
import shutil
from pathlib import Path

repo = Path(os.environ.get("SPACECOOP_REPO", Path(__file__).resolve().parents[2]))
Path("my_laws").mkdir()
law_file = Path("my_laws/super_twisting.py")
shutil.copy(repo / "examples/laws/super_twisting.py", law_file)
text = law_file.read_text()
print(text[text.index("super_twisting = Law(") :].strip())

# %%
# ## Its keys
#
# `load_law` loads the file as a case would; every key of the law and of the loop around
# it (the internal-force PI of Eq. 39, the torque limit) comes from the declaration.

from spacecoop.control import load_law

law = load_law(law_file, "super_twisting")
for key, _default, unit, meaning in law.describe(12, 2):
    print(f"{key:36s} {unit:10s} {meaning[:60]}")

# %%
# ## A case that names it
#
# Start from the registered `B-afismc-linear` (uncertain model, disturbance, linear
# friction: Section 4.2) and replace its controller: `kind` is the file's path relative
# to the case file, then `:` and the law's name. The TDE and surface gains stay those of
# the AFISMC case; `k1`, `k2`, `v_max` replace its fuzzy term.

import tomllib

import tomli_w

from spacecoop.experiments.cases import case_path

case = tomllib.loads(case_path("B-afismc-linear").read_text())
afismc = case["controller"]
gains = afismc["gains"]
case["name"] = "B-my_law-linear"
case["paper"]["method"] = "super_twisting"
case["controller"] = {
    "kind": "super_twisting.py:super_twisting",
    "model": afismc["model"],
    "delay_steps": afismc["delay_steps"],
    "gains": {"Hbar": gains["Hbar"], "K1": gains["K1"], "K2": gains["K2"],
              "k1": 20.0, "k2": 1.0, "v_max": 0.01},
    "internal_force": afismc["internal_force"],
}  # fmt: skip
Path("my_laws/B-my_law-linear.toml").write_text(tomli_w.dumps(case))

# %%
# ## Run both for one second and compare
#
# `simulate_case` runs a case in memory (no run folder) and returns its result with the
# reference signals; `metrics.summary` gives the Eq. 51 mean and RMS per axis.

from spacecoop.experiments.analysis import metrics
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import simulate_case

for source in ("B-afismc-linear", "my_laws/B-my_law-linear.toml"):
    c = load_case(source)
    result = simulate_case(c, 1.0)
    rms = metrics.summary(metrics.pose_errors(result))["rms"]
    print(f"{c.name:18s} {c.controller['kind']:34s} RMS x {rms[0]:.2e} m, "
          f"z {rms[2]:.2e} m, rx {rms[3]:.2e} rad ({result.status})")  # fmt: skip

# %%
# `spacecoop run my_laws/B-my_law-linear.toml --out runs` writes its run folder, which
# keeps a copy of the law file (`law/super_twisting.py`) and its SHA-256, so the run can
# be repeated bit for bit after the file changed. `make reproduce` runs the example's
# cases (`examples/laws/cases/`) beside the paper's laws, over the full 10 s.
