"""``DIR/tuning.md`` and ``DIR/tuning.html``: what a tuning found and how it validates.

The markdown report: the search (every key's range, its starting and tuned value), the
trials (told, infeasible, the best and the starting value), and the validation on held-out
plants as ``study-report`` gives it (failure rates, quantiles, which gains are most robust,
the paired share of samples in which the tuned gains are better, the median ratio and the
Wilcoxon signed-rank p-value). The HTML page adds Optuna's plots (optimisation history,
parameter importances, parallel coordinates; plotly, embedded: the page works offline).
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..studies.report import (
    HEADLINE,
    Runs,
    _distribution_table,
    _paired,
    _status_table,
    robustness_sentence,
)
from .run import BEST, JOURNAL, SPEC_FILE, TRIALS, VALIDATION, open_study
from .spec import Tuning, load_tuning

__all__ = ["write_tuning_report"]

REPORT_MD = "tuning.md"
REPORT_HTML = "tuning.html"


def _fmt(x: Any) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.4g}"


def _trials(study: Any, tuning: Tuning) -> list[Any]:
    from optuna.trial import TrialState

    return sorted(
        (
            t
            for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            if t.number < tuning.trials
        ),
        key=lambda t: t.number,
    )


def _search_table(tuning: Tuning, best: dict[str, float] | None) -> list[str]:
    lines = ["| parameter | range | log | tie | start | tuned |", "|---|---|---|---|---:|---:|"]
    for p in tuning.params:
        for name, start in zip(p.names, p.start, strict=True):
            tuned = _fmt(best[name]) if best else "–"
            lines.append(f"| `{name}` | [{p.low:g}, {p.high:g}] | {'yes' if p.log else 'no'} | "
                         f"{p.tie} | {start:.4g} | {tuned} |")  # fmt: skip
    return lines


def _validation(folder: Path, metric: str) -> tuple[list[str], str]:
    """The validation section and a one-line summary."""
    try:
        runs = Runs(folder / VALIDATION)
    except (ValueError, FileNotFoundError, OSError):
        return ["The validation has not run (no rows in `validation/`).", ""], ""
    lines = [*_status_table(runs), ""]
    units = {**HEADLINE}
    for m in dict.fromkeys([metric, *HEADLINE]):
        if runs.has(m):
            lines += [robustness_sentence(runs, m, units.get(m, "")), ""]
    summary = ""
    if {"start", "tuned"} <= set(runs.methods) and runs.has(metric):
        c = _paired(runs, "tuned", "start", metric)
        q = {}
        for m in ("start", "tuned"):
            v = runs.values(m, metric, bad=math.inf)
            q[m] = float(np.quantile(v, 0.95, method="inverted_cdf")) if v.size else math.inf
        p = "" if not np.isfinite(c["p"]) else f", Wilcoxon p = {c['p']:.2g}"
        summary = (
            f"On held-out plants, `{metric}` 95 % quantile: tuned {_fmt(q['tuned'])}, start "
            f"{_fmt(q['start'])}; the tuned gains are better in "
            f"{100 * c['better']:.0f} % of the {int(c['n'])} paired samples (median ratio "
            f"tuned/start {_fmt(c['ratio'])}{p})."
        )
        lines += [summary, ""]
    lines += ["### Distributions over the runs that finished", ""]
    lines += [
        *_distribution_table(runs, list(dict.fromkeys([metric, *HEADLINE, "max_torque"]))),
        "",
    ]
    return lines, summary


def _markdown(folder: Path, tuning: Tuning, study: Any) -> tuple[str, str]:
    trials = _trials(study, tuning)
    finite = [t for t in trials if math.isfinite(t.value)]
    best = min(trials, key=lambda t: (t.value, t.number)) if trials else None
    start = next((t for t in trials if t.number == 0), None)
    lines = [f"# Tuning `{tuning.name}`", ""]
    if tuning.description:
        lines += [tuning.description, ""]
    pert = ", ".join(f"{p.name} ±{p.spread:g} ({p.mode}, {p.distribution})"
                     for p in tuning.perturbations)  # fmt: skip
    cons = ", ".join(f"{c} ≤ {v:g}" for c, v in tuning.constraints.items()) or "none"
    lines += [
        f"Case `{tuning.case.name}` ([`start.toml`](start.toml)); tuning file "
        f"[`{SPEC_FILE}`]({SPEC_FILE}); Optuna study in `{JOURNAL}`, rows in `{TRIALS}/`.",
        "",
        f"- objective: the {tuning.quantile:g} quantile of `{tuning.metric}` over "
        f"{tuning.samples} Monte Carlo plants (seed {tuning.seed}: {pert}); a run that fails, "
        f"diverges or breaks a constraint ({cons}) counts as +inf",
        f"- budget: {tuning.trials} trials of "
        f"{'the case duration' if tuning.duration is None else f'{tuning.duration:g} s'}, "
        f"asked in batches of {tuning.batch}, sampler {tuning.sampler} (seed "
        f"{tuning.sampler_seed})",
        "",
        "## Trials",
        "",
        f"{len(trials)} of {tuning.trials} trials told, {len(trials) - len(finite)} infeasible "
        "(+inf).",
        "",
    ]
    if best is not None:
        lines += [
            f"Best: trial {best.number}, value {_fmt(best.value)} (starting gains, trial 0: "
            f"{_fmt(start.value if start else None)}). Its case: [`{BEST}`]({BEST}).",
            "",
        ]
    lines += ["## Search", "", *_search_table(tuning, dict(best.params) if best else None), ""]
    lines += ["## Validation on held-out plants", ""]
    lines += [
        f"Best (`tuned`) against the starting gains (`start`) on {tuning.validation_samples} "
        f"plants of seed {tuning.validation_seed} (`validation/`, a study: "
        "`spacecoop study-report validation` gives its figures).",
        "",
    ]
    section, summary = _validation(folder, next(iter(tuning.weights)))
    lines += section
    return "\n".join(lines), summary


def _figures(study: Any, tuning: Tuning) -> list[Any]:
    with warnings.catch_warnings():
        return _plots(study, tuning)


def _plots(study: Any, tuning: Tuning) -> list[Any]:
    from optuna import visualization as vis

    trials = _trials(study, tuning)
    finite = [t.value for t in trials if math.isfinite(t.value)]
    cap = 10 * max(finite) if finite else 1.0

    def target(t: Any) -> float:  # infeasible trials are drawn at 10x the worst finite value
        return float(t.value) if math.isfinite(t.value) else cap

    name = f"{tuning.metric} q{tuning.quantile:g} (inf drawn at {cap:.3g})"
    figs = []
    warnings.simplefilter("ignore")  # the importance evaluator's note on minimising
    for plot in (vis.plot_optimization_history, vis.plot_param_importances,
                 vis.plot_parallel_coordinate):  # fmt: skip
        try:
            figs.append(plot(study, target=target, target_name=name))
        except Exception as exc:  # e.g. importances of fewer than two distinct trials
            figs.append(f"<p>{plot.__name__}: not available ({type(exc).__name__}: {exc})</p>")
    return figs


def write_tuning_report(
    folder: str | os.PathLike[str], tuning: Tuning | None = None
) -> tuple[Path, Path]:
    """Write ``folder/tuning.md`` and ``folder/tuning.html`` from the tuning folder (the
    tuning as loaded from its source, else from the folder's copy of the file)."""
    import markdown

    out = Path(folder)
    if not (out / SPEC_FILE).is_file():
        raise FileNotFoundError(f"{out} holds no {SPEC_FILE}: not a tuning folder")
    tuning = tuning if tuning is not None else load_tuning(out / SPEC_FILE)
    study = open_study(out, tuning.name)
    text, _ = _markdown(out, tuning, study)
    md = out / "tuning.md"
    md.write_text(text + "\n", encoding="utf-8")
    parts = []
    first = True
    for fig in _figures(study, tuning):
        if isinstance(fig, str):
            parts.append(fig)
            continue
        parts.append(fig.to_html(full_html=False, include_plotlyjs=first))
        first = False
    body = markdown.markdown(text, extensions=["tables"])
    html = (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>tuning {tuning.name}</title><style>body{{font-family:sans-serif;"
        "max-width:1100px;margin:auto}} table{border-collapse:collapse} td,th{border:1px solid "
        "#ccc;padding:2px 6px}</style></head><body>"
        f"{body}<h2>Optuna plots</h2>{''.join(parts)}</body></html>"
    )
    page = out / REPORT_HTML
    page.write_text(html, encoding="utf-8")
    return md, page
