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
            "integrator_step_s": None},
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
