"""Your own robot from a URDF
Two arms described by a URDF file (here the UR5 that spacecoop ships for its `ur5_pair`
preset) on a free-floating base of your own, holding a box: a system file that names the
URDF, checked with `spacecoop show`, then a case that runs it with TDE + AFISMC.
"""

# %%
# ## A system file that names a URDF
#
# Base and target are given as in any system file ([System file](../reference/system-file.md));
# each arm names its URDF (relative to the system file), the chain's root and tip links,
# where its root sits on the base, and its initial joint angles. spacecoop reads the
# masses, centres of mass, inertias and joint axes along the chain from root to tip.

import os
import subprocess
import sys
from pathlib import Path

import spacecoop

repo = Path(os.environ.get("SPACECOOP_REPO", Path(__file__).resolve().parents[2]))
urdf = Path(spacecoop.__file__).parent / "model" / "robots" / "ur5" / "ur5_robot.urdf"
q0 = "[-35.78, -95.28, 97.86, -2.58, 144.22, -89.99]"
Path("my_pair.toml").write_text(f'''
name = "my_pair"
description = "two UR5 arms on a 300 kg base holding a 2 kg box"

[units]
length = "m"
angle = "deg"
mass = "kg"
inertia = "kg m^2"

[base]
mass = 300.0
inertia = {{ xx = 50.0, yy = 50.0, zz = 50.0 }}
box = [1.0, 1.0, 1.0]

[target]
mass = 2.0
inertia = {{ xx = 0.0133, yy = 0.0133, zz = 0.0133 }}
box = [0.2, 0.2, 0.2]

[[arms]]
name = "left"
urdf = "{urdf}"
root = "base_link"
tip = "tool0"
mount = {{ translation = [-0.35, 0.3, 0.5], rpy = [0.0, 0.0, 0.0] }}
q0 = {q0}

[[arms]]
name = "right"
urdf = "{urdf}"
root = "base_link"
tip = "tool0"
mount = {{ translation = [0.35, -0.3, 0.5], rpy = [0.0, 0.0, 180.0] }}
q0 = {q0}
''')
done = subprocess.run([sys.executable, "-m", "spacecoop.cli", "show", "my_pair.toml"],
                      capture_output=True, text=True, check=True)  # fmt: skip
print(done.stdout)

# %%
# ## A case on it
#
# Start from the registered `UR5-afismc-none` (the same arms: its gains fit) and point
# its plant and controller model at the new file.

import tomllib

import tomli_w

from spacecoop.experiments.analysis import metrics
from spacecoop.experiments.cases import case_path, load_case
from spacecoop.experiments.run.runner import simulate_case

case = tomllib.loads(case_path("UR5-afismc-none").read_text())
case["name"] = "my_pair-afismc"
case["plant"]["system"] = "my_pair.toml"
case["controller"]["model"] = "my_pair.toml"
Path("my_pair-afismc.toml").write_text(tomli_w.dumps(case))
result = simulate_case(load_case("my_pair-afismc.toml"), 1.0)
rms = metrics.summary(metrics.pose_errors(result))["rms"]
print(f"{result.status}: RMS x {rms[0]:.2e} m, z {rms[2]:.2e} m, rx {rms[3]:.2e} rad")
