"""Schema of the study files: keys, defaults and validation (private to ``study``).

A study file is TOML (see :mod:`spacecoop.experiments.studies.spec` for the whole format)::

    name, description [""], seed [0], duration_s [each case's run.duration_s]
    [methods]      label = case (registered name or .toml path relative to the study file)
    [set]          dotted case key = value, applied to every method's case
    [grid]         dotted case key = [values]  |  axis = {values = [...], keys = {label = ...}}
    [monte_carlo]  samples, and one table per perturbed quantity (see MC_PARAMETERS)
    [report]       heatmap = [axis, axis], metric ["rms_position"]

A study has a grid or a Monte Carlo table, not both (neither: one run per method).
Every error names the file, the key, the expected form and the value given.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, cast

from .._toml_checks import NAME, name_and_description
from .._toml_checks import bad as _bad
from .._toml_checks import real as _real
from .._toml_checks import table as _table
from .._toml_checks import unknown as _unknown
from .._toml_checks import whole as _int

_NAME = NAME
_TOP = {
    "name",
    "description",
    "seed",
    "duration_s",
    "methods",
    "set",
    "grid",
    "monte_carlo",
    "report",
}
_REPORT = {"heatmap", "metric"}
#: What each key of a study file means: dotted key -> (unit, meaning), for the
#: documentation site's study-file reference (generated; a key of :data:`_TOP` or
#: :data:`_REPORT` without an entry fails the site's build).
KEY_DOCS: dict[str, tuple[str, str]] = {
    "name": ("", "the study's name (letters, digits, _ . + -)"),
    "description": ("", "one line shown by `spacecoop studies`"),
    "seed": ("", "Monte Carlo seed (and the seed column of a grid's rows); default 0"),
    "duration_s": ("s", "every run's duration instead of each case's `run.duration_s`"),
    "methods": ("", "label = registered case name or case .toml path (relative to the "
                "study file)"),
    "set": ("", "dotted case key = value, applied to every method's case"),
    "grid": ("", "dotted case key = [values], or a named axis {values = [...], keys = "
             "{label = key, [keys] or {key = factor}}}: every combination runs for every "
             "method"),
    "monte_carlo": ("", "instead of [grid]: `samples` and one table per perturbed quantity "
                    "(below)"),
    "report": ("", "what `spacecoop study-report` draws"),
    "report.heatmap": ("", "two grid axes of the heat maps"),
    "report.metric": ("", "the headline metric (a row column; default rms_position)"),
    "monte_carlo.samples": ("", "number of plant samples (each run for every method)"),
    "monte_carlo.<quantity>.spread": ("", "half-width of a uniform draw, or the standard "
                                      "deviation of a normal one (a number alone is the "
                                      "spread)"),
    "monte_carlo.<quantity>.mode": ("", "relative (scale by 1 + e) or absolute (add e); the "
                                    "first mode listed is the default"),
    "monte_carlo.<quantity>.distribution": ("", "uniform (default) or normal, truncated at "
                                            "NORMAL_TRUNCATION sigma"),
}  # fmt: skip

#: Monte Carlo quantities: allowed modes (the first is the default) and what they perturb.
#: Relative spreads scale the nominal value by ``1 + e``; absolute ones add ``e``.
MC_PARAMETERS: dict[str, tuple[tuple[str, ...], str]] = {
    "mass": (("relative", "absolute"), "every link mass of the plant [kg]"),
    "com": (("absolute", "relative"), "every component of every link's CoM offset [m]"),
    "inertia": (("relative",), "the principal moments of every link inertia"),
    "friction": (("relative",), "the friction constants of every joint (Eq. 52)"),
    "disturbance_amplitude": (("relative", "absolute"), "the Eq. 53 amplitude of every joint"),
    "disturbance_phase": (("absolute",), "the phase of every Eq. 53 sinusoid [rad]"),
    "grasp_offset": (("absolute",), "every component of every grasp point (plant ee) [m]"),
    "joint_rate_error": (("absolute",), "the initial rate of every joint [rad/s]"),
}
DISTRIBUTIONS = ("uniform", "normal")
#: Truncation of normal draws, in standard deviations: keeps relative factors positive.
NORMAL_TRUNCATION = 3.0


@dataclass(frozen=True)
class Perturbation:
    """One Monte Carlo quantity: ``uniform(-spread, spread)`` or ``normal(0, spread)``
    truncated at :data:`NORMAL_TRUNCATION` standard deviations, relative or absolute."""

    name: str
    spread: float
    mode: str
    distribution: str

    @property
    def bound(self) -> float:
        """Largest absolute draw."""
        return self.spread * (NORMAL_TRUNCATION if self.distribution == "normal" else 1.0)


@dataclass(frozen=True)
class GridAxis:
    """One grid axis: ``name`` (column of the results), its values, and per method label the
    case keys it sets with their factors (key = factor x value; factor 1 for a plain
    dotted-key axis, which sets the same key for every method)."""

    name: str
    values: tuple[Any, ...]
    keys: Mapping[str, tuple[tuple[str, float], ...]]


def _dotted(src: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not all(value.split(".")) or "." not in value:
        raise _bad(src, key, "a dotted case key such as 'controller.gains.Phi'", value)
    return value


def _values(src: str, key: str, value: Any) -> tuple[Any, ...]:
    if not isinstance(value, list) or not value:
        raise _bad(src, key, "a non-empty list of values", value)
    if all(_real(v) for v in value):
        kinds = {type(v) for v in value}
        return tuple(value) if kinds == {int} else tuple(float(v) for v in value)
    if all(isinstance(v, str) for v in value):
        return tuple(value)
    raise _bad(src, key, "a list of finite numbers or a list of strings", value)


def _grid(src: str, data: Mapping[str, Any], labels: tuple[str, ...]) -> tuple[GridAxis, ...]:
    axes = []
    for name, spec in data.items():
        key = f"grid.{name}"
        if isinstance(spec, Mapping):
            _unknown(src, spec, {"values", "keys"}, key)
            if "values" not in spec or "keys" not in spec:
                raise ValueError(f"{src}: {key} needs 'values' and 'keys' (a table label = [keys])")
            values = _values(src, f"{key}.values", spec["values"])
            keys = _table(src, f"{key}.keys", spec["keys"])
            missing = [lab for lab in labels if lab not in keys]
            extra = [lab for lab in keys if lab not in labels]
            if missing or extra:
                raise _bad(
                    src,
                    f"{key}.keys",
                    f"a table with one entry per method ({', '.join(labels)})",
                    dict(keys),
                )
            per: dict[str, tuple[tuple[str, float], ...]] = {}
            for lab, ks in keys.items():
                where = f"{key}.keys.{lab}"
                if isinstance(ks, str):
                    ks = [ks]
                if isinstance(ks, list) and ks:
                    per[lab] = tuple((_dotted(src, where, k), 1.0) for k in ks)
                elif isinstance(ks, Mapping) and ks:
                    if not all(_real(v) for v in values):
                        raise _bad(src, f"{key}.values", "numbers when keys carry factors", values)
                    for k, f in ks.items():
                        if not _real(f):
                            raise _bad(src, f"{where}.{k}", "a finite number (the factor)", f)
                    per[lab] = tuple((_dotted(src, where, k), float(f)) for k, f in ks.items())
                else:
                    raise _bad(
                        src, where, "a dotted case key, a list of them, or a table key = factor", ks
                    )
            axes.append(GridAxis(str(name), values, per))
        else:
            dotted = _dotted(src, f"grid key {name!r}", name)
            values = _values(src, f"grid.{name!r}", spec)
            axes.append(GridAxis(dotted, values, {lab: ((dotted, 1.0),) for lab in labels}))
    if not axes:
        raise ValueError(f"{src}: [grid] must name at least one axis")
    return tuple(axes)


def _perturbation(src: str, name: str, spec: Any) -> Perturbation:
    key = f"monte_carlo.{name}"
    modes, _ = MC_PARAMETERS[name]
    if _real(spec):
        spec = {"spread": spec}
    spec = _table(src, key, spec)
    _unknown(src, spec, {"spread", "mode", "distribution"}, key)
    if "spread" not in spec:
        raise ValueError(f"{src}: missing required key '{key}.spread'")
    spread = spec["spread"]
    if not _real(spread) or float(spread) <= 0:
        raise _bad(src, f"{key}.spread", "a positive number", spread)
    mode = spec.get("mode", modes[0])
    if mode not in modes:
        raise _bad(src, f"{key}.mode", f"one of {', '.join(map(repr, modes))}", mode)
    dist = spec.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise _bad(
            src, f"{key}.distribution", f"one of {', '.join(map(repr, DISTRIBUTIONS))}", dist
        )
    p = Perturbation(name, float(spread), str(mode), str(dist))
    # relative factors 1 + e must stay positive (masses, inertias, friction, amplitudes)
    if p.mode == "relative" and name != "com" and p.bound >= 1.0:
        raise _bad(
            src,
            f"{key}.spread",
            "below 1 for a relative spread (below "
            f"{1 / NORMAL_TRUNCATION:.3g} for a normal one: draws are truncated at "
            f"{NORMAL_TRUNCATION:g} sigma) so that the quantity stays positive",
            spread,
        )
    return p


def _monte_carlo(src: str, data: Mapping[str, Any]) -> tuple[int, tuple[Perturbation, ...]]:
    _unknown(src, data, {"samples", *MC_PARAMETERS}, "monte_carlo")
    if "samples" not in data:
        raise ValueError(f"{src}: missing required key 'monte_carlo.samples'")
    samples = _int(src, "monte_carlo.samples", data["samples"], 1)
    params = tuple(_perturbation(src, n, data[n]) for n in MC_PARAMETERS if n in data)
    if not params:
        raise ValueError(
            f"{src}: [monte_carlo] perturbs nothing; give at least one of "
            f"{', '.join(MC_PARAMETERS)}"
        )
    return samples, params


def parse_study(data: Mapping[str, Any], src: str) -> dict[str, Any]:
    """Validated fields of a study file (cases not loaded yet: ``methods`` maps labels to the
    names or paths as written)."""
    _unknown(src, data, _TOP, "")
    name, description = name_and_description(src, data)
    seed = _int(src, "seed", data.get("seed", 0), 0)
    duration = data.get("duration_s")
    if duration is not None and (not _real(duration) or float(duration) <= 0):
        raise _bad(src, "duration_s", "a positive number of seconds", duration)
    if "methods" not in data:
        raise ValueError(f"{src}: missing required key 'methods' (a table label = case)")
    methods = _table(src, "methods", data["methods"])
    if not methods:
        raise _bad(src, "methods", "a non-empty table label = case name or path", {})
    for label, case in methods.items():
        if not _NAME.fullmatch(label):
            raise _bad(
                src, f"methods.{label}", "labelled with a name of letters, digits, _ . + -", label
            )
        if not isinstance(case, str) or not case:
            raise _bad(src, f"methods.{label}", "a registered case name or a case .toml path", case)
    labels = tuple(methods)
    fixed = dict(_table(src, "set", data.get("set", {})))
    for key in fixed:
        _dotted(src, f"set key {key!r}", key)
    if "grid" in data and "monte_carlo" in data:
        raise ValueError(f"{src}: a study has either [grid] or [monte_carlo], not both")
    grid = _grid(src, _table(src, "grid", data["grid"]), labels) if "grid" in data else ()
    samples, params = 0, cast(tuple[Perturbation, ...], ())
    if "monte_carlo" in data:
        samples, params = _monte_carlo(src, _table(src, "monte_carlo", data["monte_carlo"]))
    report = dict(_table(src, "report", data.get("report", {})))
    _unknown(src, report, _REPORT, "report")
    axis_names = [a.name for a in grid]
    heat = report.get("heatmap")
    if heat is not None and (
        not isinstance(heat, list) or len(heat) != 2 or any(h not in axis_names for h in heat)
    ):
        raise _bad(src, "report.heatmap", f"two grid axes out of {axis_names}", heat)
    return {
        "name": name,
        "description": description,
        "seed": seed,
        "duration": None if duration is None else float(duration),
        "methods": dict(methods),
        "fixed": fixed,
        "grid": grid,
        "samples": samples,
        "perturbations": params,
        "heatmap": None if heat is None else tuple(heat),
        "metric": str(report.get("metric", "rms_position")),
    }
