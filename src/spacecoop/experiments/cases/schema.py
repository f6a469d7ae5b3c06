"""Schema of the case files: allowed keys, defaults and validation (private to ``cases``).

:func:`parse_tables` turns the tables of a case file into validated plain dicts (defaults
filled in, systems loaded); :mod:`spacecoop.experiments.cases` builds the read-only
:class:`~spacecoop.experiments.cases.Case` from them. Every error names the file, the key,
the expected form and the value given.
"""

from __future__ import annotations

import copy
import math
import numbers
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomli_w

from ...control.registry import find_law
from ...model.io import load_system, loads_system
from ...model.presets import load_preset, preset_names
from ...model.system import System
from ...sim.forces import LinearFriction, NoFriction, StribeckFriction
from ...sim.loop import INTEGRATORS
from ...sim.result import COMPRESSIONS, DEFAULT_COMPRESSION
from .trajectory_schema import KEYS as _TRAJECTORY_KEYS
from .trajectory_schema import KINDS as TRAJECTORIES
from .trajectory_schema import trajectory_of

_REQUIRED = object()
_OPTIONAL = object()  # left out when absent (a trajectory kind's own keys)
#: Allowed keys per table and their defaults (None: derived from other tables).
_SCHEMA: dict[str, dict[str, Any]] = {
    "": {"name": _REQUIRED, "description": "", "paper": {}, "plant": _REQUIRED,
         "controller": _REQUIRED, "reference": {}, "run": _REQUIRED},
    "paper": {"case": None, "method": None, "friction": None},
    "plant": {"system": _REQUIRED, "friction": "none", "disturbance": "none"},
    "reference": {"trajectory": "paper_helix", "plan_on": "controller",
                  **{k: _OPTIONAL for k in _TRAJECTORY_KEYS}},
    "run": {"duration_s": _REQUIRED, "control_period_s": 0.001, "integrator": "rk4",
            "integrator_step_s": None, "record_every": 1, "compression": DEFAULT_COMPRESSION},
}  # fmt: skip
#: What each key of :data:`_SCHEMA` means: dotted key -> (unit, meaning). The case-file
#: reference of the documentation site is generated from it (a key without an entry fails
#: the site's build); ``[controller]`` keys come from the laws (:class:`~spacecoop.control.Key`)
#: and the trajectory keys of ``[reference]`` from :data:`.trajectory_schema.KEY_DOCS`.
KEY_DOCS: dict[str, tuple[str, str]] = {
    "name": ("", "the run's name: its folder, its metrics rows (letters, digits, _ . + -)"),
    "description": ("", "one line shown by `spacecoop cases`"),
    "paper": ("", "labels of the paper's tables (Tables 4-11) the run's rows belong to"),
    "plant": ("", "the simulated robot: system, friction, disturbance"),
    "controller": ("", "the control law (`kind`), the controller's model and the law's keys"),
    "reference": ("", "the target's desired motion and the model its joint references are "
                  "planned on (Eq. 8-9, 50)"),
    "run": ("", "duration, control period, integrator and what result.h5 stores"),
    "paper.case": ("", "case label of the paper's tables (A, B, C3, C5; default: `name`)"),
    "paper.method": ("", "method label (default: the law's name, `controller.kind`)"),
    "paper.friction": ("", "friction label: none, linear, stribeck (default: `plant.friction`)"),
    "plant.system": ("", "a preset name, a system .toml path relative to the case file, or an "
                     "embedded system table"),
    "plant.friction": ("", "joint friction: none, linear (Eq. 52a), stribeck (Eq. 52b)"),
    "plant.disturbance": ("", "external joint disturbance: none, paper (Eq. 53)"),
    "reference.trajectory": ("", "paper_helix (Eq. 50), figure_eight, point_to_point, hold"),
    "reference.plan_on": ("", "the model the joint references are planned on: plant (the "
                          "paper's cases) or controller (its nominal model)"),
    "run.duration_s": ("s", "simulated time, a whole number (>= 3) of control periods"),
    "run.control_period_s": ("s", "control period h (zero-order hold)"),
    "run.integrator": ("", "rk4 (classic Runge-Kutta) or heun (RK2)"),
    "run.integrator_step_s": ("s", "integrator step, the control period divided by a whole "
                              "number (default: the control period)"),
    "run.record_every": ("", "store every N-th sample in result.h5 (k % N == 0); the metrics "
                         "are computed from every sample"),
    "run.compression": ("", "result.h5's filter: lz4 (Blosc, needs `import hdf5plugin` to "
                        "read), gzip (any HDF5) or none"),
}  # fmt: skip
FRICTIONS = {"none": NoFriction, "linear": LinearFriction, "stribeck": StribeckFriction}
DISTURBANCES = ("none", "paper")
PLAN_ON = ("plant", "controller")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def _bad(src: str, key: str, expected: str, value: Any) -> ValueError:
    prefix = f"{src}: " if src else ""
    return ValueError(f"{prefix}{key} must be {expected}; got {value!r}")


def _table(data: Any, where: str, src: str) -> dict[str, Any]:
    """Check keys against the schema, fill defaults (required ones must be present)."""
    schema = _SCHEMA[where]
    label = f"[{where}]" if where else "the top level"
    if not isinstance(data, Mapping):
        raise _bad(src, where, "a table", data)
    unknown = sorted(set(data) - set(schema))
    if unknown:
        key = f"{where}.{unknown[0]}" if where else unknown[0]
        raise ValueError(
            f"{src}: unknown key {key!r}; allowed keys in {label}: {', '.join(sorted(schema))}"
        )
    out: dict[str, Any] = {}
    for key, default in schema.items():
        if key in data:
            out[key] = data[key]
        elif default is _REQUIRED:
            full = f"{where}.{key}" if where else key
            raise ValueError(f"{src}: missing required key {full!r} in {label}")
        elif default is _OPTIONAL:
            continue
        else:
            out[key] = copy.deepcopy(default)
    return out


def _choice(src: str, key: str, value: Any, allowed: Any) -> str:
    if value not in allowed:
        raise _bad(src, key, f"one of {', '.join(map(repr, allowed))}", value)
    return str(value)


def _string(src: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise _bad(src, key, "a non-empty string", value)
    return value


def record_every(value: Any, src: str, key: str = "run.record_every") -> int:
    """``value`` as the stride of the stored samples (a whole number >= 1)."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value == int(value) and 1 <= value <= 2**31):
        raise _bad(src, key, "a whole number >= 1 (store every N-th sample)", value)
    return int(value)


def _seconds(src: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _bad(src, key, "a positive number of seconds", value)
    x = float(value)
    if not (math.isfinite(x) and x > 0):
        raise _bad(src, key, "a positive number of seconds", value)
    return x


def _multiple(total: float, step: float) -> int | None:
    n = total / step
    return int(round(n)) if abs(n - round(n)) < 1e-9 * max(1.0, n) else None


def _duration(value: Any, dt: float, key: str, src: str) -> float:
    expected = f"a positive number of seconds, a whole number (>= 3) of control periods of {dt} s"
    d = _seconds(src, key, value)
    n = _multiple(d, dt)
    if n is None or n < 3:  # the planner's second-order differences need three samples
        raise _bad(src, key, expected, value)
    return d


def _system(src: str, key: str, value: Any) -> System:
    expected = (
        f"a preset name ({', '.join(preset_names())}), a system .toml path or a system "
        "table (the system file's content, as a result's config embeds it)"
    )
    if isinstance(value, Mapping):
        try:
            text = tomli_w.dumps(dict(value))
        except TypeError as exc:
            raise _bad(src, key, expected, f"a table that is not TOML ({exc})") from None
        return loads_system(text, source=f"{src}: {key}")
    if not isinstance(value, str) or not value:
        raise _bad(src, key, expected, value)
    if value in preset_names():
        return load_preset(value)
    if not (value.endswith(".toml") or "/" in value or "\\" in value):
        raise _bad(src, key, expected + " relative to the case file", value)
    path = Path(src).parent / value
    if not path.is_file():
        raise ValueError(f"{src}: {key} = {value!r}: no such system file {path}")
    try:
        return load_system(path)
    except ValueError as exc:
        raise ValueError(f"{src}: {key} = {value!r}: {exc}") from None


def _controller(src: str, data: Any, default_model: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise _bad(src, "controller", "a table", data)
    out = dict(data)
    if "kind" not in out:
        raise ValueError(f"{src}: missing required key 'controller.kind' in [controller]")
    _string(src, "controller.kind", out["kind"])
    out.setdefault("model", default_model)
    return out


def parse_tables(data: Mapping[str, Any], source: str, law_source: Any = None) -> dict[str, Any]:
    """The tables of a case file, validated: plain dicts with the defaults filled in, plus
    ``plant_system`` and ``controller_system``, the ``law`` of ``controller.kind`` and its
    validated ``values`` (ValueError naming ``source`` and the key). ``law_source``: the
    code of a law file already read (:class:`~spacecoop.control.lawfile.LawSource`)."""
    src = str(source)
    top = _table(data, "", src)
    name = _string(src, "name", top["name"])
    if not _NAME.fullmatch(name):
        raise _bad(src, "name", "a file-name-safe name (letters, digits, _ . + -)", name)
    if not isinstance(top["description"], str):
        raise _bad(src, "description", "a string", top["description"])
    plant = _table(top["plant"], "plant", src)
    plant_system = _system(src, "plant.system", plant["system"])
    _choice(src, "plant.friction", plant["friction"], tuple(FRICTIONS))
    _choice(src, "plant.disturbance", plant["disturbance"], DISTURBANCES)
    n, m = plant_system.n_joints, plant_system.n_arms
    if plant["disturbance"] == "paper" and n != 6 * m:
        raise _bad(src, "plant.disturbance", "'none' for arms without 6 joints (Eq. 53)", "paper")
    ctl = _controller(src, top["controller"], plant["system"])
    controller_system = _system(src, "controller.model", ctl["model"])
    if (controller_system.n_joints, controller_system.n_arms) != (n, m):
        raise _bad(src, "controller.model", f"a system with {n} joints on {m} arms like "
                   "plant.system", ctl["model"])  # fmt: skip
    try:
        law = find_law(ctl["kind"], Path(src).parent, law_source)
        values = law.validate(ctl, n, m, controller_system)
    except ValueError as exc:
        raise ValueError(f"{src}: {exc}") from None
    ref = _table(top["reference"], "reference", src)
    _choice(src, "reference.trajectory", ref["trajectory"], tuple(TRAJECTORIES))
    trajectory_of(ref, src)
    _choice(src, "reference.plan_on", ref["plan_on"], PLAN_ON)
    run = _table(top["run"], "run", src)
    dt = run["control_period_s"] = _seconds(src, "run.control_period_s", run["control_period_s"])
    run["duration_s"] = _duration(run["duration_s"], dt, "run.duration_s", src)
    if run["integrator_step_s"] is None:
        run["integrator_step_s"] = dt
    h = run["integrator_step_s"] = _seconds(src, "run.integrator_step_s", run["integrator_step_s"])
    if _multiple(dt, h) is None or h > dt:
        raise _bad(src, "run.integrator_step_s", f"run.control_period_s ({dt} s) divided by a "
                   "whole number", h)  # fmt: skip
    _choice(src, "run.integrator", run["integrator"], tuple(INTEGRATORS))
    run["record_every"] = record_every(run["record_every"], src)
    _choice(src, "run.compression", run["compression"], COMPRESSIONS)
    paper = _table(top["paper"], "paper", src)
    for key, default in (("case", name), ("method", law.name), ("friction", plant["friction"])):
        paper[key] = _string(src, f"paper.{key}", default if paper[key] is None else paper[key])
    _choice(src, "paper.friction", paper["friction"], tuple(FRICTIONS))
    return {
        "name": name, "description": top["description"], "paper": paper, "plant": plant,
        "controller": ctl, "reference": ref, "run": run,
        "plant_system": plant_system, "controller_system": controller_system,
        "law": law, "values": values,
    }  # fmt: skip
