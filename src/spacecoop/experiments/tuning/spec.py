"""Tuning files: which case keys to tune, on which Monte Carlo plants, for what objective.

A tuning file (TOML; shipped ones in ``spacecoop/experiments/tunings/``, or any path)::

    name = "B-afismc"
    description = ""                        # optional
    case = "B-afismc-linear"                # registered name or a case .toml (relative path:
                                            # relative to the tuning file)
    [set]                                   # optional: fixed changes to the case first
    "reference.plan_on" = "controller"

    [search]                                # dotted case keys and their ranges
    "controller.gains.Lambda1" = { low = 50, high = 5000, log = true, tie = "all" }
    "controller.gains.K1" = { low = 5, high = 80, tie = "joint" }

    [samples]                               # the plants every trial is scored on
    samples = 16
    seed = 1
    mass = 0.2                              # any [monte_carlo] quantity of a study file
    friction = { spread = 0.3 }

    [objective]
    metric = "rms_position"                 # a study row column, or { column = weight, ... }
    quantile = 0.95                         # over the samples
    constraints = { max_torque = 200.0 }    # column = largest allowed value

    [budget]
    trials = 200
    duration_s = 5.0                        # optional: each run's duration [case's]
    batch = 4                               # trials asked together (see docs/tuning.md)
    sampler = "tpe"                         # "tpe" or "cmaes"
    seed = 0                                # the sampler's seed

    [validation]                            # held-out plants for best vs starting gains
    seed = 2                                # default samples.seed + 1 (must differ)
    samples = 32                            # default 2 x samples.samples (at least that)

``tie`` says how one searched number fills a case value that is a list: ``"all"`` (one
number for every entry), ``"joint"`` (one number per joint index, shared by the arms: entry
``i`` of an arm's block of ``len / n_arms``) or ``"each"`` (one number per entry). The case's
own value is the first trial, so it must be one the search can express (equal entries where
they are tied) and lie in ``[low, high]``. A sample (or run) that fails, diverges or breaks a
constraint scores +inf; a trial's value is the ``quantile`` of its samples' scores.

Every error names the tuning file and the key.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._toml_checks import bad as _bad
from .._toml_checks import load_named, name_and_description
from .._toml_checks import real as _real
from .._toml_checks import table as _table
from .._toml_checks import unknown as _unknown
from .._toml_checks import whole as _int
from ..cases import Case, load_case
from ..paper.values import AXES
from ..studies.samples import sample_plant
from ..studies.schema import Perturbation, _monte_carlo
from ..studies.spec import METRICS, _lookup

__all__ = [
    "SAMPLERS",
    "TIES",
    "Param",
    "Tuning",
    "load_tuning",
    "tuning_names",
]

TIES = ("all", "joint", "each")
SAMPLERS = ("tpe", "cmaes")
DEFAULT_BATCH = 4
_TOP = {
    "name",
    "description",
    "case",
    "set",
    "search",
    "samples",
    "objective",
    "budget",
    "validation",
}
_SEARCH = {"low", "high", "log", "tie"}
_OBJECTIVE = {"metric", "quantile", "constraints"}
_BUDGET = {"trials", "duration_s", "batch", "sampler", "seed"}
_VALIDATION = {"seed", "samples"}
#: What each key of a tuning file means: dotted key -> (unit, meaning), for the
#: documentation site's tuning-file reference (generated; a key of :data:`_TOP`,
#: ``search.<key>.`` :data:`_SEARCH`, ``samples.samples``/``seed``, :data:`_OBJECTIVE`,
#: :data:`_BUDGET` or :data:`_VALIDATION` without an entry fails the site's build).
KEY_DOCS: dict[str, tuple[str, str]] = {
    "name": ("", "required: the tuning's name (letters, digits, _ . + -); the Optuna study's "
             "name and the prefix of `best.toml`'s case name"),
    "description": ("", "one line shown by `spacecoop tunings`; default empty"),
    "case": ("", "required: the case to tune, a registered name or a case .toml path "
             "(relative to the tuning file); its values are the starting gains, trial 0"),
    "set": ("", "dotted case key = value: fixed changes to the case before the search"),
    "search": ("", "required: dotted case key = { low, high, log, tie }, at least one; the "
               "key must be one the case has (`spacecoop show <law>` lists a law's keys)"),
    "search.<key>.low": ("the key's", "required: lower end of the range (positive if `log`); "
                         "must hold the case's own value"),
    "search.<key>.high": ("the key's", "required: upper end, above `low`; must hold the case's "
                          "own value"),
    "search.<key>.log": ("", "true: search the range on a log scale; default false"),
    "search.<key>.tie": ("", "how one searched number fills a list value: `all` (default, "
                         "one number for every entry), `joint` (one per joint index, shared "
                         "by the arms) or `each` (one per entry)"),
    "samples": ("", "required: the Monte Carlo plants every trial is scored on, drawn as a "
                "study's `[monte_carlo]` draws them"),
    "samples.samples": ("", "required: plant samples per trial, >= 1"),
    "samples.seed": ("", "seed of the samples' `(seed, index)` streams; default 0"),
    "samples.<quantity>": ("", "a `[monte_carlo]` quantity of a study file (mass, com, "
                           "inertia, friction, ...; see the Study file reference): a spread "
                           "or { spread, mode, distribution }; at least one"),
    "objective": ("", "what a trial minimises; optional"),
    "objective.metric": ("", "a study row column (default `rms_position`), or { column = "
                         "weight, ... } for a weighted sum"),
    "objective.quantile": ("", "quantile of the samples' scores that is a trial's value, in "
                           "[0, 1]; default 0.95 (no interpolation)"),
    "objective.constraints": ("the column's", "column = largest allowed value; a sample above "
                              "it scores +inf; default none"),
    "budget": ("", "required: how many trials and how they are run"),
    "budget.trials": ("", "required: trials, >= 1; trial 0 is the case's own gains"),
    "budget.duration_s": ("s", "each run's duration; default the case's `run.duration_s`"),
    "budget.batch": ("", "trials asked together before their samples run (the trial list "
                     "depends on it); default 4"),
    "budget.sampler": ("", "Optuna sampler: `tpe` (default) or `cmaes`"),
    "budget.seed": ("", "the sampler's seed (each ask seeded from (seed, k)); default 0"),
    "validation": ("", "held-out plants on which the best trial and the starting gains are "
                   "compared after the trials; optional"),
    "validation.seed": ("", "their seed; default `samples.seed` + 1, must differ from it"),
    "validation.samples": ("", "their number; default and minimum 2 x `samples.samples`"),
}  # fmt: skip


def _tuning_dir() -> Path:
    return Path(str(resources.files("spacecoop.experiments").joinpath("tunings")))


def tuning_names() -> list[str]:
    """Names of the shipped tunings, sorted."""
    return sorted(p.stem for p in _tuning_dir().glob("*.toml"))


@dataclasses.dataclass(frozen=True)
class Param:
    """One searched key: the case key, its range and tie, and the Optuna parameters it
    becomes (``names``, one per tied group) with the entries of the case value each fills.

    Attributes
    ----------
    key : str
        Dotted case key.
    low, high : float
    log : bool
    tie : str
        One of :data:`TIES`.
    names : tuple of str
        Optuna parameter names: ``key`` (tie "all" or a scalar), ``key[j]`` (1-based joint
        index or entry).
    groups : tuple of tuple of int
        Per name, the list entries it sets (empty: the case value is a scalar).
    length : int
        Entries of the case value (0 for a scalar).
    start : tuple of float
        Per name, the case's own value (the first trial).
    """

    key: str
    low: float
    high: float
    log: bool
    tie: str
    names: tuple[str, ...]
    groups: tuple[tuple[int, ...], ...]
    length: int
    start: tuple[float, ...]

    def value(self, params: Mapping[str, float]) -> Any:
        """The case value of this key for the Optuna parameters ``params``."""
        if not self.length:
            return float(params[self.names[0]])
        out = [0.0] * self.length
        for name, group in zip(self.names, self.groups, strict=True):
            for i in group:
                out[i] = float(params[name])
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class Tuning:
    """A validated tuning file (see the module docstring).

    Attributes
    ----------
    name, description : str
    source : Path
    text : str
        The file as written (stored in the tuning folder; a resume must match it).
    case : Case
        The case to tune, ``[set]`` applied: its values are the starting gains.
    params : tuple of Param
    samples, seed : int
        Monte Carlo samples per trial and their seed.
    perturbations : tuple of Perturbation
    weights : mapping of str to float
        Objective columns and their weights (a single metric: weight 1).
    quantile : float
    constraints : mapping of str to float
    trials, batch : int
    duration : float or None
    sampler : str
    sampler_seed : int
    validation_seed, validation_samples : int
    """

    name: str
    description: str
    source: Path
    text: str
    case: Case
    params: tuple[Param, ...]
    samples: int
    seed: int
    perturbations: tuple[Perturbation, ...]
    weights: Mapping[str, float]
    quantile: float
    constraints: Mapping[str, float]
    trials: int
    batch: int
    duration: float | None
    sampler: str
    sampler_seed: int
    validation_seed: int
    validation_samples: int

    @property
    def metric(self) -> str:
        """The objective as text: the column, or ``w*col + ...``."""
        if len(self.weights) == 1 and next(iter(self.weights.values())) == 1.0:
            return next(iter(self.weights))
        return " + ".join(f"{w:g}*{c}" for c, w in self.weights.items())

    def start_params(self) -> dict[str, float]:
        """The Optuna parameters of the case's own values (the first trial)."""
        return {n: s for p in self.params for n, s in zip(p.names, p.start, strict=True)}

    def changes(self, params: Mapping[str, float]) -> dict[str, Any]:
        """The case key changes of the Optuna parameters ``params``."""
        return {p.key: p.value(params) for p in self.params}

    def case_for(self, params: Mapping[str, float], name: str | None = None) -> Case:
        """The case with the searched keys set from ``params``."""
        return self.case.derive(self.changes(params), name=name)

    def score(self, rows: list[Mapping[str, Any]]) -> float:
        """A trial's value from its rows: the :attr:`quantile` of the samples' scores, a
        sample that did not finish or breaks a constraint scoring +inf."""
        return score_rows(rows, self.weights, self.quantile, self.constraints)


def row_score(
    row: Mapping[str, Any], weights: Mapping[str, float], constraints: Mapping[str, float]
) -> float:
    """One sample's score: the weighted sum of its columns, +inf if the run did not finish,
    a value is not finite or a constraint is broken."""
    if row.get("status") != "ok":
        return math.inf
    total = 0.0
    for col, w in weights.items():
        v = row.get(col)
        if v is None or not math.isfinite(float(v)):
            return math.inf
        total += w * float(v)
    for col, limit in constraints.items():
        v = row.get(col)
        if v is None or not math.isfinite(float(v)) or float(v) > limit:
            return math.inf
    return total


def score_rows(
    rows: list[Mapping[str, Any]],
    weights: Mapping[str, float],
    quantile: float,
    constraints: Mapping[str, float],
) -> float:
    """The quantile (no interpolation: between two +inf it would be NaN) of the rows' scores."""
    s = np.array([row_score(r, weights, constraints) for r in rows], dtype=float)
    if s.size == 0:
        return math.inf
    return float(np.quantile(s, quantile, method="inverted_cdf"))


def _column(src: str, key: str, col: Any) -> str:
    if not isinstance(col, str) or not (
        col in METRICS
        or (col.split("_", 1)[0] in ("rms", "mean") and col.split("_", 1)[-1] in AXES)
    ):
        raise _bad(src, key, f"a study row column ({', '.join(METRICS)}, rms_<axis>, mean_<axis>)",
                   col)  # fmt: skip
    return col


def _param(src: str, case: Case, key: str, spec: Any) -> Param:
    where = f"search.{key!r}"
    if not isinstance(key, str) or "." not in key or not all(key.split(".")):
        raise _bad(src, "a [search] key", "a dotted case key such as 'controller.gains.K1'", key)
    spec = _table(src, where, spec)
    _unknown(src, spec, _SEARCH, f"search.{key}")
    for k in ("low", "high"):
        if k not in spec:
            raise ValueError(f"{src}: missing required key 'search.{key}.{k}'")
        if not _real(spec[k]):
            raise _bad(src, f"search.{key}.{k}", "a finite number", spec[k])
    low, high = float(spec["low"]), float(spec["high"])
    if not low < high:
        raise _bad(src, f"search.{key}.high", f"above low = {low:g}", spec["high"])
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise _bad(src, f"search.{key}.log", "true or false", log)
    if log and low <= 0:
        raise _bad(src, f"search.{key}.low", "positive for a log range", spec["low"])
    tie = spec.get("tie", "all")
    if tie not in TIES:
        raise _bad(src, f"search.{key}.tie", f"one of {', '.join(map(repr, TIES))}", tie)
    current = _lookup(case, key)
    if current is None:
        raise ValueError(
            f"{src}: search key {key!r}: the case {case.name} has no such key "
            f"(`spacecoop show {case.controller['kind']}` lists a law's keys)"
        )
    names: tuple[str, ...]
    groups: tuple[tuple[int, ...], ...]
    values: list[float]
    if _real(current):
        if tie != "all":
            raise _bad(src, f"search.{key}.tie", "'all' for a key the case holds as one number",
                       tie)  # fmt: skip
        names, groups, length, values = (key,), ((),), 0, [float(current)]
    elif isinstance(current, list) and current and all(_real(v) for v in current):
        length = len(current)
        arms = case.plant_system.n_arms
        if tie == "all":
            groups = (tuple(range(length)),)
        elif tie == "joint":
            if length % arms:
                raise _bad(src, f"search.{key}.tie", f"'all' or 'each': the case's {length} "
                           f"entries are not one block per arm ({arms} arms)", tie)  # fmt: skip
            per = length // arms
            groups = tuple(tuple(range(j, length, per)) for j in range(per))
        else:
            groups = tuple((i,) for i in range(length))
        names = (key,) if tie == "all" else tuple(f"{key}[{g[0] + 1}]" for g in groups)
        values = []
        for g in groups:
            vals = {float(current[i]) for i in g}
            if len(vals) > 1:
                raise _bad(
                    src,
                    f"search.{key}.tie",
                    "a tie the case's own value fits (it is the first trial; its entries "
                    f"{[current[i] for i in g]} differ; use tie = 'joint' or 'each')",
                    tie,
                )
            values.append(vals.pop())
    else:
        raise ValueError(
            f"{src}: search key {key!r}: the case's value {current!r} is not a number or a "
            "list of numbers"
        )
    for v in values:
        if not low <= v <= high:
            raise _bad(src, f"search.{key}", f"a range holding the case's own value {v:g} "
                       "(the first trial)", {"low": low, "high": high})  # fmt: skip
    return Param(key, low, high, log, str(tie), names, groups, length, tuple(values))


def load_tuning(name_or_path: str | os.PathLike[str]) -> Tuning:
    """Load and validate a tuning by shipped name or from a ``.toml`` file.

    The case is loaded with ``[set]`` applied, every searched key is checked against it
    (its low and high ends set once), and the first Monte Carlo sample is drawn, so that a
    bad key or value fails here, naming the tuning file and the key.

    Raises
    ------
    ValueError
        Unknown tuning name, invalid TOML, bad keys or values.
    FileNotFoundError
        A path that does not exist.
    """
    path, text, data = load_named(
        name_or_path, tuning_names, _tuning_dir(), ("tuning", "shipped tunings")
    )
    src = str(path)
    _unknown(src, data, _TOP, "")
    for k in ("name", "case", "search", "samples", "budget"):
        if k not in data:
            raise ValueError(f"{src}: missing required key {k!r}")
    name, description = name_and_description(src, data)
    ref = data["case"]
    if not isinstance(ref, str) or not ref:
        raise _bad(src, "case", "a registered case name or a case .toml path", ref)
    target: str | Path = ref
    if ref.endswith(".toml") and not Path(ref).is_absolute():
        target = path.parent / ref
    fixed = dict(_table(src, "set", data.get("set", {})))
    try:
        case = load_case(target)
        if fixed:
            case = case.derive(fixed)
    except (ValueError, FileNotFoundError) as exc:
        raise ValueError(f"{src}: case = {ref!r}{' with [set]' if fixed else ''}: {exc}") from None

    search = _table(src, "search", data["search"])
    if not search:
        raise _bad(src, "search", "a table of at least one case key", {})
    params = tuple(_param(src, case, k, v) for k, v in search.items())
    for param in params:  # each end of every range once: a value the law refuses fails here
        for end in (param.low, param.high):
            try:
                case.derive({param.key: param.value(dict.fromkeys(param.names, end))})
            except ValueError as exc:
                raise ValueError(f"{src}: search.{param.key} = {end:g}: {exc}") from None

    mc = dict(_table(src, "samples", data["samples"]))
    seed = _int(src, "samples.seed", mc.pop("seed", 0), 0)
    try:
        samples, perturbations = _monte_carlo(src, mc)
    except ValueError as exc:  # the study parser says monte_carlo.<key>
        raise ValueError(str(exc).replace("monte_carlo", "samples")) from None
    try:
        sample_plant(case.plant_system, case.friction_model(), case.disturbance_model(),
                     perturbations, seed, 0)  # fmt: skip
    except ValueError as exc:
        raise ValueError(
            f"{src}: [samples]: {str(exc).replace('monte_carlo', 'samples')}"
        ) from None

    obj = _table(src, "objective", data.get("objective", {}))
    _unknown(src, obj, _OBJECTIVE, "objective")
    metric = obj.get("metric", "rms_position")
    if isinstance(metric, Mapping):
        if not metric:
            raise _bad(src, "objective.metric", "a column or a non-empty table column = weight",
                       {})  # fmt: skip
        weights = {}
        for col, w in metric.items():
            _column(src, f"objective.metric.{col}", col)
            if not _real(w) or float(w) <= 0:
                raise _bad(src, f"objective.metric.{col}", "a positive weight", w)
            weights[col] = float(w)
    else:
        weights = {_column(src, "objective.metric", metric): 1.0}
    q = obj.get("quantile", 0.95)
    if not _real(q) or not 0 <= float(q) <= 1:
        raise _bad(src, "objective.quantile", "a number in [0, 1]", q)
    cons = {}
    for col, limit in _table(src, "objective.constraints", obj.get("constraints", {})).items():
        _column(src, f"objective.constraints.{col}", col)
        if not _real(limit):
            raise _bad(src, f"objective.constraints.{col}", "a finite number (the largest "
                       "allowed value)", limit)  # fmt: skip
        cons[col] = float(limit)

    budget = _table(src, "budget", data["budget"])
    _unknown(src, budget, _BUDGET, "budget")
    if "trials" not in budget:
        raise ValueError(f"{src}: missing required key 'budget.trials'")
    trials = _int(src, "budget.trials", budget["trials"], 1)
    batch = _int(src, "budget.batch", budget.get("batch", DEFAULT_BATCH), 1)
    duration = budget.get("duration_s")
    if duration is not None:
        if not _real(duration) or float(duration) <= 0:
            raise _bad(src, "budget.duration_s", "a positive number of seconds", duration)
        try:
            duration = case.check_duration(float(duration))
        except ValueError as exc:
            raise ValueError(f"{src}: budget.duration_s: {exc}") from None
    sampler = budget.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise _bad(src, "budget.sampler", f"one of {', '.join(map(repr, SAMPLERS))}", sampler)
    sampler_seed = _int(src, "budget.seed", budget.get("seed", 0), 0)

    val = _table(src, "validation", data.get("validation", {}))
    _unknown(src, val, _VALIDATION, "validation")
    vseed = _int(src, "validation.seed", val.get("seed", seed + 1), 0)
    if vseed == seed:
        raise _bad(src, "validation.seed", f"another seed than samples.seed = {seed} "
                   "(held-out plants)", vseed)  # fmt: skip
    vsamples = _int(src, "validation.samples", val.get("samples", 2 * samples), 2 * samples)
    return Tuning(
        name=name,
        description=description,
        source=path,
        text=text,
        case=case,
        params=params,
        samples=samples,
        seed=seed,
        perturbations=perturbations,
        weights=weights,
        quantile=float(q),
        constraints=cons,
        trials=trials,
        batch=batch,
        duration=None if duration is None else float(duration),
        sampler=str(sampler),
        sampler_seed=sampler_seed,
        validation_seed=vseed,
        validation_samples=vsamples,
    )
