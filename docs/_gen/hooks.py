"""MkDocs hooks of the spacecoop site: the pages that are generated from the code.

Everything a page states about a file format, the command line or the API is read here, at
build time, from the code that defines it, so the site cannot drift from the package:

* ``reference/case-file.md``: the case schema (``experiments/cases/schema.py``:
  ``_SCHEMA``, ``KEY_DOCS``; ``trajectory_schema.py``: ``KINDS``, ``KEY_DOCS``) and every
  built-in law's keys (:class:`spacecoop.control.Key`: shape, unit, default, bound, meaning),
  plus the example law of ``examples/laws/``;
* ``reference/system-file.md``: the layout in ``model/io.py``'s docstring, loaded by
  :func:`spacecoop.model.io.loads_system` here (a layout that no longer loads fails the
  build), and the presets;
* ``reference/study-file.md``: ``experiments/studies/schema.py`` (``KEY_DOCS``,
  ``MC_PARAMETERS``) and ``spec.py``'s layout and row columns;
* ``reference/tuning-file.md``: ``experiments/tuning/spec.py`` (``KEY_DOCS``, its
  layout, ``TIES``, ``SAMPLERS``) and the tuning folder of ``run.py``'s docstring;
* ``reference/result-file.md``: the datasets ``sim/result.py`` writes (``_FIXED``), the
  reference signals of ``run/runner.py`` (``REFERENCE_UNITS``) and each law's logs;
* ``reference/cli.md``: the help of every subcommand of ``spacecoop.cli.build_parser()``;
* ``reference/api/*.md``: mkdocstrings pages of the public modules (:data:`API_MODULES`);
* ``reproduction.md``: ``docs/reproduction/metrics.csv`` beside the paper's Tables 4-11
  (``experiments/paper/data/reported_errors.csv``), and ``results/paper/report.md`` when a
  ``make reproduce`` has written one;
* ``tutorials/<N>_<name>.md``: each ``docs/tutorials/<N>_<name>.py`` executed cell by cell
  (cells separated by ``# %%`` lines, text cells of ``#`` comments) in a fresh folder, its
  output and figures shown under its code; a tutorial that fails fails the build;
* ``changelog.md``: ``CHANGELOG.md``.

A missing meaning for a schema key, a failing tutorial or a layout that does not load raises
``PluginError``: the build stops (``mkdocs build --strict`` also stops at any warning).
"""

from __future__ import annotations

import csv
import html
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"

#: Pages of other work that join the nav when their file exists:
#: (section title or "" for the top level, page title, path below docs/).
OPTIONAL_PAGES: tuple[tuple[str, str, str], ...] = (
    ("Concepts", "Robots from URDF", "robots.md"),
    ("Concepts", "Tuning", "tuning.md"),
    ("", "Testing", "testing.md"),
)
#: Modules with an API page, in the order of the API index.
API_MODULES: tuple[tuple[str, str], ...] = (
    ("spacecoop.dynamics.percall", "per-call dynamics into preallocated data (Eq. 1-19)"),
    ("spacecoop.dynamics", "typed dynamics functions that allocate their results"),
    ("spacecoop.model.system", "the robot: Base, Joint, Link, Arm, Target, System"),
    ("spacecoop.model.io", "system TOML files"),
    ("spacecoop.model.dh", "DH tables turned into joint placements"),
    ("spacecoop.model.urdf", "arms from URDF files"),
    ("spacecoop.model.presets", "the preset systems"),
    ("spacecoop.planning", "trajectories and joint references (Eq. 8-9, 50)"),
    ("spacecoop.sim", "the plant, simulate, the result"),
    ("spacecoop.sim.result", "SimulationResult and its HDF5 file"),
    ("spacecoop.control", "laws, their keys, controllers"),
    ("spacecoop.control.keys", "case keys of a law"),
    ("spacecoop.experiments.cases.case", "case files: Case, load_case, the registry"),
    ("spacecoop.experiments.run.runner", "one run into a folder"),
    ("spacecoop.experiments.analysis.metrics", "Eq. 51 metrics"),
    ("spacecoop.experiments.analysis.windows", "long-horizon windows"),
    ("spacecoop.experiments.studies.spec", "studies as data"),
    ("spacecoop.experiments.studies.run", "a study on Dask"),
    ("spacecoop.experiments.tuning.spec", "tuning files"),
    ("spacecoop.experiments.tuning.run", "a tuning: Optuna ask/tell on Dask"),
    ("spacecoop.experiments.tuning.report", "the tuning report"),
    ("spacecoop.experiments.paper.reproduce", "the paper's reproduction"),
)
#: The paper system's size, for defaults that depend on the system.
PAPER_N, PAPER_M = 12, 2
CELL = re.compile(r"^# %%.*$", re.MULTILINE)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _table(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_cell(str(c)) for c in row) + " |" for row in rows]
    return "\n".join(out) + "\n"


def _value(v: Any) -> str:
    if v is None:
        return ""
    if hasattr(v, "tolist"):
        v = v.tolist()
    if isinstance(v, list) and v and all(x == v[0] for x in v):
        return f"{v[0]!r} (each)" if len(v) > 1 else repr(v[0])
    return json.dumps(v) if isinstance(v, (list, dict)) else repr(v)


# ---------------------------------------------------------------------------------------
# case file


def _key_form(key: Any) -> str:
    if key.size == "choice":
        return "one of " + ", ".join(f"`{c}`" for c in key.choices)
    bound = "" if key.low is None else f" {'>' if key.strict else '>='} {key.low:g}"
    return {
        "joint": "number or list per joint (n)",
        "axis": "number or list per task axis (6: x, y, z, rx, ry, rz)",
        "wrench": "number or list per internal-force component (6m)",
        "scalar": "number",
        "count": "whole number",
    }[key.size] + bound


def _law_table(law: Any) -> str:
    rows = []
    for name, key in law.all_keys.items():
        default = key.default_for(PAPER_N, PAPER_M)
        text = "off when absent" if default is None else _value(default)
        if callable(key.default):
            text += " (paper system)"
        rows.append((f"`{name}`", _key_form(key), key.unit, text, key.doc))
    if not rows:
        return "No keys.\n"
    return _table(("key (below `[controller]`)", "form", "unit", "default", "meaning"), rows)


def case_file_page() -> str:
    from spacecoop.control import load_law
    from spacecoop.control.laws import BUILTIN
    from spacecoop.experiments.cases import schema, trajectory_schema

    docs = schema.KEY_DOCS
    flat = {}
    for table, keys in schema._SCHEMA.items():
        for key, default in keys.items():
            dotted = f"{table}.{key}" if table else key
            if table == "reference" and key in trajectory_schema.KEYS:
                continue
            flat[dotted] = default
    missing = sorted(set(flat) - set(docs) - {"controller"})
    extra = sorted(set(docs) - set(flat))
    if missing or extra:
        raise PluginError(f"cases/schema.py KEY_DOCS: missing {missing}, not in the schema {extra}")
    tdocs = trajectory_schema.KEY_DOCS
    if set(tdocs) != set(trajectory_schema.KEYS):
        raise PluginError(
            f"trajectory_schema.KEY_DOCS does not match KEYS {trajectory_schema.KEYS}"
        )
    out = [
        "# Case file\n",
        "A case is one TOML file per run: the plant, the controller and its gains, the "
        "reference and the run settings. The registered cases are in "
        "`src/spacecoop/experiments/cases/paper/`, `long/` and `beyond/` (`spacecoop cases` "
        "lists them); copy one, edit it and run it by path (`spacecoop run my.toml --out "
        "runs`). Every error names the file, the key, the form it wants and the value "
        "given.\n",
        "*Generated from `experiments/cases/schema.py`, `trajectory_schema.py` and the laws' "
        "declarations (`control/law.py`, `control/laws/*.py`) when the site is built.*\n",
        "## Tables and their keys\n",
    ]
    rows = []
    for dotted, default in flat.items():
        if default is schema._REQUIRED:
            d = "required"
        elif default is None:
            d = "derived"
        elif isinstance(default, dict):
            d = "table" if not default else _value(default)
        else:
            d = _value(default)
        if dotted == "controller":
            unit, meaning = "", "the control law (`kind`), its model and keys: below"
        else:
            unit, meaning = docs[dotted]
        rows.append((f"`{dotted}`", unit, d, meaning))
    out.append(_table(("key", "unit", "default", "meaning"), rows))
    out.append("\n## `[reference]`: trajectory keys\n")
    out.append(
        "Each trajectory kind takes its own keys (and `frame`); a key another kind takes is "
        "refused.\n\n"
    )
    rows = []
    for kind, own in trajectory_schema.KINDS.items():
        for key, default in [*own.items(), ("frame", "inertial")]:
            unit, meaning = tdocs[key]
            d = "required" if default is None else _value(default)
            rows.append((f"`{kind}`", f"`reference.{key}`", unit, d, meaning))
    out.append(_table(("trajectory", "key", "unit", "default", "meaning"), rows))
    out.append(
        "\n## `[controller]`\n\n"
        '`controller.kind` names the law: a built-in name below, `"path/to/law.py:name"` '
        "(a file of your own, relative to the case file; see "
        "[Your own control law](../guide/own-law.md)) or an installed entry point of group "
        "`spacecoop.laws`. `controller.model` is the controller's model of the robot (a "
        "preset, a system file or table; default: `plant.system`). The other keys are the "
        "law's; a per-joint list has one value per joint, arm 1's first, base to tip; a "
        "number is broadcast. Dotted keys are sub-tables: `gains.K1` is `K1` in "
        "`[controller.gains]`. Defaults marked *(paper system)* are sized for the paper's "
        f"{PAPER_N} joints on {PAPER_M} arms and must be given for another system.\n\n"
    )
    for kind in sorted(BUILTIN):
        law = BUILTIN[kind]
        out.append(f'### `kind = "{kind}"`\n\n{law.doc}.\n\n{_law_table(law)}\n')
    example = ROOT / "examples" / "laws" / "super_twisting.py"
    if example.is_file():
        law = load_law(example, "super_twisting")
        out.append(
            '### `kind = "path/super_twisting.py:super_twisting"` (example law file)\n\n'
            f"`examples/laws/super_twisting.py`, a law of the user's own: {law.doc}.\n\n"
            f"{_law_table(law)}\n"
        )
    return "\n".join(out)


# ---------------------------------------------------------------------------------------
# system file


def system_file_page() -> str:
    from spacecoop.model import io
    from spacecoop.model.presets import load_preset, preset_names

    doc = io.__doc__ or ""
    m = re.search(r"File layout[^\n]*::\n\n(.*?)\n\n(?=\S)", doc, re.DOTALL)
    if m is None:
        raise PluginError("model/io.py: its docstring no longer holds the 'File layout::' block")
    block = "\n".join(line[4:] for line in m.group(1).splitlines())
    try:
        io.loads_system(block, source="model/io.py's documented layout")
    except ValueError as exc:
        raise PluginError(f"the system-file layout of model/io.py does not load: {exc}") from exc
    after = doc[m.end() :].strip()
    after = re.sub(r":func:`([^`]+)`", r"`\1`", after)
    rows = []
    for name in preset_names():
        s = load_preset(name)
        rows.append((f"`{name}`", str(s.n_arms), str(s.n_joints), "yes" if s.target else "no"))
    return (
        "# System file\n\n"
        "A system file describes the robot: the base, an optional target, and the arms as "
        "Denavit-Hartenberg rows with each link's mass, centre of mass and inertia (the "
        "paper's Tables 1-2 for the presets). A case names one in `plant.system` and "
        "`controller.model` (a preset name, a path, or the table embedded); `spacecoop show "
        "FILE` summarises one.\n\n"
        "*Generated from the docstring of `src/spacecoop/model/io.py`; the layout below is "
        "loaded by `loads_system` when the site is built, so it is a valid file.*\n\n"
        f"```toml\n{block}\n```\n\n{after}\n\n## Presets\n\n"
        + _table(("preset", "arms", "joints", "target"), rows)
    )


# ---------------------------------------------------------------------------------------
# study file


def study_file_page() -> str:
    from spacecoop.experiments.studies import schema, spec

    keys = set(schema._TOP) | {f"report.{k}" for k in schema._REPORT}
    missing = sorted(keys - set(schema.KEY_DOCS))
    if missing:
        raise PluginError(f"studies/schema.py KEY_DOCS: missing {missing}")
    doc = spec.__doc__ or ""
    m = re.search(r"::\n\n(.*?)\n\n(?=\S)", doc, re.DOTALL)
    if m is None:
        raise PluginError("studies/spec.py: its docstring no longer holds the study-file layout")
    block = "\n".join(line[4:] for line in m.group(1).splitlines())
    rows = [(f"`{k}`", u, d) for k, (u, d) in schema.KEY_DOCS.items()]
    mc = [
        (f"`{name}`", ", ".join(modes), meaning)
        for name, (modes, meaning) in schema.MC_PARAMETERS.items()
    ]
    metrics = ", ".join(f"`{m}`" for m in spec.METRICS)
    return (
        "# Study file\n\n"
        "A study runs registered cases (or case files) many times: over a grid of case keys "
        "or over Monte Carlo samples of the plant, for several methods "
        "([Studies](../concepts/studies.md)). Registered studies are in "
        "`src/spacecoop/experiments/studies/registered/` (`spacecoop studies`).\n\n"
        "*Generated from `experiments/studies/schema.py` and `spec.py`.*\n\n"
        f"```toml\n{block}\n```\n\n## Keys\n\n"
        + _table(("key", "unit", "meaning"), rows)
        + "\n## Monte Carlo quantities\n\nOne table (or a number, the spread) per quantity "
        "in `[monte_carlo]`; the first mode is the default. Each quantity is drawn from its "
        "own stream of `(seed, index)`.\n\n"
        + _table(("quantity", "modes", "what it perturbs"), mc)
        + "\n## Rows of `runs.parquet`\n\nOne row per run: `study, method, case, seed, "
        "index`, every varied parameter (grid axes; Monte Carlo draws as "
        "`mc.<quantity>.<arm>.<link>...`), `status` (ok, diverged, failed), `message`, the "
        f"Eq. 51 `mean_<axis>` and `rms_<axis>`, and {metrics} (position in m, attitude in "
        "rad, force in N, moment in N m, chattering in N m per step, torque in N m), "
        "`samples` and the run's times.\n"
    )


# ---------------------------------------------------------------------------------------
# tuning file


def _rst(text: str) -> str:
    """Inline reST of a docstring as Markdown: ``x`` and :role:`x` as `x`."""
    text = re.sub(r":\w+:`~?\.*([^`]+)`", r"`\1`", text)
    return re.sub(r"``([^`]+)``", r"`\1`", text)


def tuning_file_page() -> str:
    from spacecoop.experiments.studies import schema as study_schema
    from spacecoop.experiments.tuning import run, spec

    keys = set(spec._TOP) | {"samples.samples", "samples.seed", "samples.<quantity>"}
    keys |= {f"search.<key>.{k}" for k in spec._SEARCH}
    for table, allowed in (("objective", spec._OBJECTIVE), ("budget", spec._BUDGET),
                           ("validation", spec._VALIDATION)):  # fmt: skip
        keys |= {f"{table}.{k}" for k in allowed}
    missing = sorted(keys - set(spec.KEY_DOCS))
    extra = sorted(set(spec.KEY_DOCS) - keys)
    if missing or extra:
        raise PluginError(f"tuning/spec.py KEY_DOCS: missing {missing}, not in the schema {extra}")
    doc = spec.__doc__ or ""
    m = re.search(r"::\n\n(.*?)\n\n(?=\S)", doc, re.DOTALL)
    if m is None:
        raise PluginError("tuning/spec.py: its docstring no longer holds the tuning-file layout")
    block = "\n".join(line[4:] for line in m.group(1).splitlines())
    after = _rst(doc[m.end() :].strip())
    rows = [(f"`{k}`", u, d) for k, (u, d) in spec.KEY_DOCS.items()]
    rdoc = run.__doc__ or ""
    f = re.search(r"writes\n\n(.*?)\n\n(?=\*\*)", rdoc, re.DOTALL)
    if f is None:
        raise PluginError("tuning/run.py: its docstring no longer lists the tuning folder")
    folder = []
    for item in re.split(r"\n(?=\S)", f.group(1)):
        head, _, body = item.partition("\n")
        folder.append(f"* {_rst(head)}: {_rst(' '.join(body.split()))}")
    quantities = ", ".join(f"`{q}`" for q in study_schema.MC_PARAMETERS)
    columns = ", ".join(f"`{c}`" for c in spec.METRICS)
    return (
        "# Tuning file\n\n"
        "A tuning file says which case keys `spacecoop tune` searches, on which Monte Carlo "
        "plants each trial is scored and what it minimises ([Tuning](../tuning.md): the "
        "command, the folder, the resume semantics and the choices; [tutorial "
        "5](../tutorials/5_small_tuning.md) runs a small one). Shipped tunings are in "
        "`src/spacecoop/experiments/tunings/` (`spacecoop tunings`).\n\n"
        "*Generated from `experiments/tuning/spec.py` (`KEY_DOCS` and the layout of its "
        "docstring) and `run.py`.*\n\n"
        f"```toml\n{block}\n```\n\n{after}\n\n## Keys\n\n"
        + _table(("key", "unit", "meaning"), rows)
        + f"\n`tie` is one of {', '.join(f'`{t}`' for t in spec.TIES)}; `budget.sampler` one "
        f"of {', '.join(f'`{s}`' for s in spec.SAMPLERS)}. The `[samples]` quantities are "
        f"those of a study's `[monte_carlo]` ({quantities}; their modes and distributions: "
        "[Study file](study-file.md#monte-carlo-quantities)). Objective and constraint "
        f"columns: {columns}, `rms_<axis>` and `mean_<axis>` (axes "
        f"{', '.join(spec.AXES)}), the columns of a study's rows.\n\n"
        "## The tuning folder\n\n`spacecoop tune TUNING --out DIR` writes\n\n"
        + "\n".join(folder)
        + "\n"
    )


# ---------------------------------------------------------------------------------------
# result file


def _shape(shape: tuple[Any, ...]) -> str:
    return "(" + ", ".join(map(str, shape)) + ")"


def result_file_page() -> str:
    from spacecoop.control.laws import BUILTIN
    from spacecoop.experiments.run.runner import REFERENCE_DOCS, REFERENCE_UNITS
    from spacecoop.sim import result

    rows = [
        (f"`{path}`", _shape(shape), unit, desc) for _, path, shape, unit, desc in result._FIXED
    ]
    rows += [
        (f"`reference/{k}`", "(K, ...)", u, REFERENCE_DOCS[k]) for k, u in REFERENCE_UNITS.items()
    ]
    logs = []
    for kind in sorted(BUILTIN):
        law = BUILTIN[kind]
        if law.factory is not None:
            continue
        values = law.validate({}, PAPER_N, PAPER_M)
        for name, (_, shape, unit) in law.logs(values).items():
            logs.append((f"`{kind}`", f"`controller/{name}`", _shape(("K", *shape)), unit))
    return (
        "# Result file and run folder\n\n"
        "`SimulationResult.save(path)` writes one HDF5 file per run, `result.h5` in a run "
        "folder (`SimulationResult.load` reads it back exactly; `load(path, max_samples=N)` "
        "reads every k-th sample; an existing file is never overwritten unless "
        "`overwrite=True`). K samples at the control period, n joints, m arms; every dataset "
        "carries a `units` attribute. For a run of a case, `config` is the case file as run "
        "and `meta_resolved_config` the resolved plant and controller parameters `simulate` "
        "recorded; for `simulate` called directly, `config` is that resolved configuration. "
        "A run that diverges (non-finite torque, blow-up, a loop opening, singular "
        "constraints) raises `SimulationDiverged`, whose `.result` holds every sample up to "
        "the last good one.\n\n"
        "*Generated from `sim/result.py` (the fixed datasets), `experiments/run/runner.py` "
        "(the reference signals) and each law's log layout.*\n\n"
        f"Root attributes: `format` (`{result.FORMAT}`), `format_version` "
        f"({result.FORMAT_VERSION}), `config` (for a run of a case the case file as run, "
        "which `spacecoop run` accepts as it is), `status` (one of "
        + ", ".join(f"`{s}`" for s in result.STATUSES)
        + "), `message`, `meta_*` (`meta_resolved_config`, timings such as "
        "`meta_reference_time_s`).\n\n## Datasets\n\n"
        + _table(("dataset", "shape", "units", "content"), rows)
        + "\nA run of a case streams its samples into the file "
        "(`simulate(..., sink=ResultWriter(...))`, `sim/recorder.py`): appendable datasets, "
        "chunked along time and compressed (`[run] compression`: "
        + ", ".join(f"`{c}`" for c in result.COMPRESSIONS)
        + f"; default `{result.DEFAULT_COMPRESSION}`, the root attribute `compression` names "
        "it). The default, Blosc LZ4 with byte shuffle, is HDF5 filter 32001: h5py reads it "
        "once `import hdf5plugin` has run (`SimulationResult.load` does it; other HDF5 tools "
        "need the HDF5 plugin path of `hdf5plugin` or a Blosc plugin); `gzip` is readable by "
        "any HDF5 build. With `[run] record_every = N` (or `spacecoop run --record-every N`) "
        "the file keeps the samples k with k % N == 0 and `meta_record_every` = N, while "
        "`metrics.csv` is computed from every sample. A run that diverges keeps every sample "
        "up to the last good one and has status `diverged`.\n\n"
        "## Controller logs (paper system, default keys)\n\n"
        + _table(("law", "dataset", "shape", "units"), logs)
        + "\n## The run folder\n\n"
        "`spacecoop run` writes `OUT/<run name>/`: `result.h5`, `metrics.csv` (Eq. 51: per "
        "axis x, y, z in m, rx, ry, rz in rad, the mean and the RMS of the target pose error), "
        "the run's figures, `case.toml` (the case as run; `spacecoop run` repeats it bit for "
        "bit) and last `complete.toml`, the completion record (see "
        "[Running cases](../guide/running.md)).\n"
    )


# ---------------------------------------------------------------------------------------
# command line


def cli_page() -> str:
    import argparse

    from spacecoop.cli import build_parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "96"
    try:
        parser = build_parser()
        out = [
            "# Command line\n",
            "*Generated from the argument parser (`spacecoop.cli.build_parser`).*\n",
            f"```text\n{parser.format_help().rstrip()}\n```\n",
        ]
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    out.append(
                        f"## `spacecoop {name}`\n\n```text\n{sub.format_help().rstrip()}\n```\n"
                    )
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(out)


# ---------------------------------------------------------------------------------------
# API


def _slug(module: str) -> str:
    return module.removeprefix("spacecoop.").replace(".", "-")


def api_pages() -> dict[str, str]:
    pages = {}
    rows = []
    for module, what in API_MODULES:
        slug = _slug(module)
        pages[f"reference/api/{slug}.md"] = f"# `{module}`\n\n::: {module}\n"
        rows.append((f"[`{module}`]({slug}.md)", what))
    pages["reference/api/index.md"] = (
        "# API\n\nThe public modules, rendered from their docstrings (numpydoc).\n\n"
        + _table(("module", "what"), rows)
    )
    return pages


# ---------------------------------------------------------------------------------------
# reproduction


def _sig(v: float) -> str:
    return f"{v:.2g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.1e}"


def reproduction_page() -> str:
    from spacecoop.experiments.paper.values import AXES, CITATION, TABLES, paper_value

    shipped = DOCS / "reproduction" / "metrics.csv"
    lines = [ln for ln in shipped.read_text("utf-8").splitlines() if ln and not ln.startswith("#")]
    rows = [r for r in csv.DictReader(lines) if r["stat"] == "rms"]
    table_of = {case: n for n, (case, stat) in TABLES.items() if stat == "rms"}
    out = [
        "# Reproduction\n",
        f"{CITATION}: RMS of the target pose error (Eq. 51b) per axis, ours beside the "
        "paper's (x, y, z in m; rx, ry, rz in rad). `make reproduce` runs the 27 registered "
        "runs (and more: spacecoop's own laws, the 300-s runs) and writes "
        "`results/paper/report.md`.\n",
        "*Generated from `docs/reproduction/metrics.csv` (the registered metrics, which "
        "`tests/test_registered_metrics.py` holds the code to) and the paper's values "
        "(`experiments/paper/data/reported_errors.csv`).*\n",
    ]
    for case in ("A", "B", "C3", "C5"):
        title = f"Table {table_of[case]}" if case in table_of else ""
        out.append(f"## Case {case} ({title})\n")
        body = []
        for r in rows:
            if r["case"] != case:
                continue
            ours = [float(r[a]) for a in AXES]
            paper = paper_value(case, "rms", r["method"], r["friction"])
            cells = [
                f"{_sig(o)} / {float(p):.2e}" if paper is not None else f"{_sig(o)} / -"
                for o, p in zip(ours, paper if paper is not None else ours, strict=True)
            ]
            body.append((f"`{r['name']}`", *cells))
        out.append(_table(("run", *(f"{a} ours / paper" for a in AXES)), body))
    n_rows = [r for r in rows if r["case"] in ("BN", "C3N", "C5N")]
    out.append(
        "\n## References planned on the nominal model (BN, C3N, C5N)\n\n"
        "Not in the paper: the same runs with the joint references planned on the "
        "controller's model instead of the plant.\n\n"
    )
    out.append(
        _table(
            ("run", *AXES), [(f"`{r['name']}`", *(_sig(float(r[a])) for a in AXES)) for r in n_rows]
        )
    )
    phi = [r for r in rows if "-phi" in r["name"]]
    out.append(
        "\n## Case A, sat boundary layer Φ\n\nThe paper does not give Φ; the default is "
        "0.05 rad/s ([Choices: control](choices/control.md)).\n\n"
    )
    out.append(
        _table(
            ("run", *AXES), [(f"`{r['name']}`", *(_sig(float(r[a])) for a in AXES)) for r in phi]
        )
    )
    report = ROOT / "results" / "paper" / "report.md"
    if report.is_file():
        text = report.read_text("utf-8")
        text = re.sub(r"!\[([^\]]*)\]\(([^)]*)\)", r"*(figure: `\2`)*", text)
        text = re.sub(r"\[([^\]]*)\]\(([^)]*)\)", r"\1 (`\2`)", text)
        text = re.sub(r"^(#+)", r"#\1", text, flags=re.MULTILINE)
        stamp = time.strftime("%Y-%m-%d %H:%M", time.localtime(report.stat().st_mtime))
        out.append(
            f"\n## Your `make reproduce` ({stamp})\n\n`results/paper/report.md` as written "
            "by your last run (figures and links point into `results/paper/`).\n\n" + text
        )
    else:
        out.append(
            "\n## Your `make reproduce`\n\nNo `results/paper/report.md` yet: after `make "
            "reproduce` this page also shows the report it writes.\n"
        )
    return "\n".join(out)


# ---------------------------------------------------------------------------------------
# tutorials

_DRIVER = r"""
import contextlib, io, json, os, sys, traceback
from pathlib import Path
cells, script, out = json.loads(Path(sys.argv[1]).read_text()), sys.argv[2], sys.argv[3]
ns = {"__name__": "__main__", "__file__": script}
results = []
for i, code in enumerate(cells):
    before = {p.name for p in Path.cwd().glob("*.png")}
    buf = io.StringIO()
    ok = True
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            exec(compile(code, f"{script} (cell {i + 1})", "exec"), ns)
        except BaseException:
            traceback.print_exc(file=buf)
            ok = False
    new = sorted({p.name for p in Path.cwd().glob("*.png")} - before)
    results.append({"output": buf.getvalue(), "figures": new})
    if not ok:
        break
Path(out).write_text(json.dumps({"cells": results, "ok": ok}))
sys.exit(0 if ok else 1)
"""


def _split(source: str) -> list[tuple[str, str]]:
    """``(kind, text)`` per cell: a cell's leading ``#`` comment lines are a ``text`` cell
    (Markdown), the rest of it a ``code`` cell."""
    cells = []
    for chunk in CELL.split(source):
        lines = chunk.strip("\n").splitlines()
        k = 0
        while k < len(lines) and (lines[k].startswith("#") or not lines[k].strip()):
            k += 1
        if k:
            text = [ln[2:] if ln.startswith("# ") else ln.lstrip("#") for ln in lines[:k]]
            cells.append(("text", "\n".join(text).strip("\n")))
        code = "\n".join(lines[k:]).strip("\n")
        if code:
            cells.append(("code", code))
    return [c for c in cells if c[1].strip()]


def _docstring(source: str) -> tuple[str, str]:
    m = re.match(r'\s*"""(.*?)"""\n', source, re.DOTALL)
    if m is None:
        raise PluginError("a tutorial starts with a docstring: its title, then its text")
    return m.group(1).strip(), source[m.end() :]


def tutorial_scripts() -> list[Path]:
    return sorted((DOCS / "tutorials").glob("[0-9]_*.py"))


def tutorial_page(script: Path) -> tuple[str, dict[str, bytes], float]:
    source = script.read_text("utf-8")
    doc, body = _docstring(source)
    title, _, intro = doc.partition("\n")
    cells = _split(body)
    code = [text for kind, text in cells if kind == "code"]
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"spacecoop-{script.stem}-") as tmp:
        work = Path(tmp)
        (work / "cells.json").write_text(json.dumps(code))
        env = {**os.environ, "MPLBACKEND": "Agg", "SPACECOOP_REPO": str(ROOT)}
        command = [sys.executable, "-c", _DRIVER, str(work / "cells.json"), str(script)]
        proc = subprocess.run(
            [*command, str(work / "out.json")],
            cwd=work, env=env, capture_output=True, text=True, timeout=900,
        )  # fmt: skip
        try:
            result = json.loads((work / "out.json").read_text())
        except (OSError, ValueError):
            raise PluginError(f"tutorial {script.name} did not run:\n{proc.stderr}") from None
        if not result["ok"]:
            last = result["cells"][-1]["output"]
            raise PluginError(
                f"tutorial {script.name} failed in cell {len(result['cells'])}:\n{last}"
            )
        figures = {
            name: (work / name).read_bytes() for cell in result["cells"] for name in cell["figures"]
        }
    seconds = time.perf_counter() - start
    out = [f"# {title}\n", intro.strip() + "\n"]
    out.append(
        f"*This page is the script `docs/tutorials/{script.name}`, run when the site was "
        f"built ({seconds:.0f} s); `make test` runs it too. Run it yourself with `python "
        f"docs/tutorials/{script.name}` from the repository.*\n"
    )
    k = 0
    for kind, text in cells:
        if kind == "text":
            out.append(text + "\n")
            continue
        out.append(f"```python\n{text}\n```\n")
        cell = result["cells"][k]
        k += 1
        if cell["output"].strip():
            out.append(f"```text\n{cell['output'].rstrip()}\n```\n")
        for name in cell["figures"]:
            out.append(f"![{html.escape(name)}]({script.stem}/{name})\n")
    return "\n".join(out), {f"tutorials/{script.stem}/{n}": b for n, b in figures.items()}, seconds


def tutorials_index(scripts: list[Path]) -> str:
    rows = []
    for s in scripts:
        title = _docstring(s.read_text("utf-8"))[0].partition("\n")[0]
        rows.append((f"[{title}]({s.stem}.md)", f"`docs/tutorials/{s.name}`"))
    return (
        "# Tutorials\n\nScripts that the site shows with their output: each is run when the "
        "site is built (`make docs`, and so `make test`), in a fresh folder, with short "
        "durations. Run one yourself from the repository with `python "
        "docs/tutorials/<name>.py`.\n\n" + _table(("tutorial", "script"), rows)
    )


# ---------------------------------------------------------------------------------------
# the hooks


def on_config(config: Any) -> Any:
    """Add the tutorials and the optional pages that exist to the nav."""
    nav = config["nav"]
    sections = {next(iter(item)): item for item in nav if isinstance(item, dict)}
    tutorials = sections["Tutorials"]["Tutorials"]
    for script in tutorial_scripts():
        title = _docstring(script.read_text("utf-8"))[0].partition("\n")[0]
        tutorials.append({title: f"tutorials/{script.stem}.md"})
    reference = sections["Reference"]["Reference"]
    for i, item in enumerate(reference):
        if isinstance(item, dict) and item.get("API") == "reference/api/index.md":
            pages = [{module: f"reference/api/{_slug(module)}.md"} for module, _ in API_MODULES]
            reference[i] = {"API": ["reference/api/index.md", *pages]}
    for section, title, path in OPTIONAL_PAGES:
        if not (DOCS / path).is_file():
            continue
        if section:
            sections[section][section].append({title: path})
        else:
            nav.insert(len(nav) - 1, {title: path})
    return config


def on_files(files: Files, config: Any) -> Files:
    """Generate the pages of this module's docstring."""
    sys.path.insert(0, str(ROOT / "src"))
    pages: dict[str, str | bytes] = {
        "reference/case-file.md": case_file_page(),
        "reference/system-file.md": system_file_page(),
        "reference/study-file.md": study_file_page(),
        "reference/tuning-file.md": tuning_file_page(),
        "reference/result-file.md": result_file_page(),
        "reference/cli.md": cli_page(),
        "reproduction.md": reproduction_page(),
        "changelog.md": (ROOT / "CHANGELOG.md").read_text("utf-8"),
        **api_pages(),
    }
    scripts = tutorial_scripts()
    pages["tutorials/index.md"] = tutorials_index(scripts)
    if os.environ.get("SPACECOOP_DOCS_TUTORIALS", "1") != "0":
        for script in scripts:
            text, figures, seconds = tutorial_page(script)
            pages[f"tutorials/{script.stem}.md"] = text
            pages.update(figures)
            print(f"spacecoop docs: tutorial {script.name} ran in {seconds:.1f} s", file=sys.stderr)
    else:  # a quick look at the other pages (never in make docs or make test)
        for script in scripts:
            pages[f"tutorials/{script.stem}.md"] = f"# {script.stem}\n\nNot run in this build.\n"
    for path, content in pages.items():
        old = files.get_file_from_path(path)
        if old is not None:
            files.remove(old)
        files.append(File.generated(config, path, content=content))
    return files
