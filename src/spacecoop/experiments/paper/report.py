"""The Markdown report of a reproduction run: our errors next to the paper's Tables 4-11.

:func:`write_report` turns a list of :class:`RunRecord` (one per simulation run, with its two
Eq. 51 metrics rows from :func:`~spacecoop.experiments.analysis.metrics.metrics_rows`) into
``report.md``. Numbers carry 3 significant digits.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
import uuid
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import spacecoop

from .values import (
    AXES,
    CITATION,
    TABLES,
    method_order,
    paper_methods,
    paper_value,
    reported_errors,
    twin_case,
)  # fmt: skip

__all__ = ["MARKS", "OWN", "RunRecord", "long_section", "report_sections", "write_report"]

#: Mark of the rows of a method the paper's tables do not have (spacecoop's own controllers).
OWN = "*(spacecoop's own)*"
#: How runs that did not finish are marked in the report.
MARKS = {"ok": "", "diverged": "**DIVERGED**", "failed": "**FAILED**"}
_CASE_ORDER = ("A", "B", "C3", "C5", "BN", "C3N", "C5N")
_N_CASES = ("BN", "C3N", "C5N")
_CASE_TEXT = {
    "A": "nominal model",
    "B": "uncertain model + friction + disturbance",
    "C3": "case B with a 3 ms delay",
    "C5": "case B with a 5 ms delay",
}
_STAT_TEXT = {"mean": "mean error (Eq. 51a)", "rms": "RMS error (Eq. 51b)"}
_HEADER = (
    "| method | friction | run | quantity | "
    + " | ".join(f"{a} ({'m' if len(a) == 1 else 'rad'})" for a in AXES)
    + " |"
)
_RULE = "|---|---|---|---|" + "---:|" * 6
_MIN_AXES_FOR_YES = 4  # the paper's "almost all directions": Table 5 has AFISMC lowest on 4 of 6


@dataclasses.dataclass
class RunRecord:
    """What the report needs to know about one simulation run.

    Attributes
    ----------
    name : str
        E.g. "A-afismc-none".
    case : str
        "A", "B", "C3", "C5" (Tables 4-11) or "BN", "C3N", "C5N" (references planned on the
        controller's nominal model, compared with their twin's table).
    method, friction : str
        As in ``reported_errors.csv``: "ismc_sign", "ismc_sat", "afismc"; "none", "linear",
        "stribeck".
    status : {"ok", "diverged", "failed"}
    message : str
        Why the run stopped early (empty if ok).
    rows : list of dict
        The two rows (mean, rms) of :func:`~spacecoop.experiments.analysis.metrics.metrics_rows`;
        empty if the run produced none.
    wall_time_s : float
        Wall-clock time of the run [s].
    figures : list of str or Path
        The run's figures, relative to the report folder.
    config : str
        The run configuration (TOML text).
    phi : float or None
        Boundary-layer width Φ of the sat law [rad/s], if it applies.
    case_file : str or Path or None
        The run's ``case.toml``, relative to the report folder; the report links it.
    modified : str
        How the run differs from the paper's run of its case, e.g. "duration 3 s"
        (:func:`~spacecoop.experiments.cases.modified_from_paper`); empty if it does not.
        A modified run is marked and never compared with the paper's values.
    """

    name: str
    case: str
    method: str
    friction: str
    status: str = "ok"
    message: str = ""
    rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    wall_time_s: float = float("nan")
    figures: list[str | Path] = dataclasses.field(default_factory=list)
    config: str = ""
    phi: float | None = None
    case_file: str | Path | None = None
    modified: str = ""

    def values(self, stat: str) -> NDArray[np.float64] | None:
        """Our (x, y, z, rx, ry, rz) for ``stat`` ("mean" signed, or "rms"), or None."""
        for row in self.rows:
            if row.get("stat") == stat:
                return np.array([float(row[a]) for a in AXES])
        return None

    @property
    def label(self) -> str:
        """Run name, Φ if set, and the failure mark."""
        text = f"`{self.name}`" + ("" if self.phi is None else f" (Φ = {_num(self.phi)})")
        text += f" (modified: {self.modified})" if self.modified else ""
        mark = MARKS.get(self.status, f"**{self.status.upper()}**")
        return f"{text} {mark}".strip()


def _num(v: float | None) -> str:
    """3 significant digits: 1.08e-05."""
    if v is None:
        return "—"
    return f"{v:.2e}" if np.isfinite(v) else str(v)


def _sig3(v: float) -> str:
    """3 significant digits, trailing zeros kept: 1.50, 0.500, 123, 1.23e+03."""
    if not np.isfinite(v):
        return "—"
    text = f"{v:#.3g}"
    return text[:-1] if text.endswith(".") else text


def _ratio(a: float, b: float) -> str:
    return _sig3(a / b) if b != 0 else "—"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _cells(values: Iterable[str]) -> str:
    return " | ".join(values) + " |"


def _keys(
    case: str, paper_case: str, stat: str, runs: Sequence[RunRecord]
) -> list[tuple[str, str]]:
    """(method, friction) rows: the paper's table rows first, then ours it does not have."""
    keys = [(r["method"], r["friction"]) for r in reported_errors()
            if (r["case"], r["stat"]) == (paper_case, stat)]  # fmt: skip
    keys += [(r.method, r.friction) for r in runs if r.case == case]
    return list(dict.fromkeys(keys))


def _comparison(case: str, paper_case: str, stat: str, runs: Sequence[RunRecord]) -> list[str]:
    """One Markdown table: per method row our value(s), the paper's and ours/paper. A method
    the paper does not have (spacecoop's own, group "beyond") is marked :data:`OWN` and gets
    no paper value and no ratio."""
    lines = [_HEADER, _RULE]
    known = paper_methods()
    for method, friction in _keys(case, paper_case, stat, runs):
        own = method not in known
        paper = None if own else paper_value(paper_case, stat, method, friction)
        lead = f"| {method}{f' {OWN}' if own else ''} | {friction} | "
        matches = [r for r in runs if (r.case, r.method, r.friction) == (case, method, friction)]
        if not matches:
            lines.append(lead + "— | ours | " + _cells(["not run"] * 6))
        for run in matches:
            ours = run.values(stat)
            if ours is None:
                lines.append(lead + f"{run.label} | ours | " + _cells(["—"] * 6))
                continue
            mag = np.abs(ours)
            quantity = "ours \\|mean\\|" if stat == "mean" else "ours"
            lines.append(lead + f"{run.label} | {quantity} | " + _cells(map(_num, mag)))
            if stat == "mean":
                signs = ["-" if v < 0 else "+" for v in ours]
                lines.append(lead + f"{run.label} | sign of our mean | " + _cells(signs))
            if paper is not None and not run.modified:  # a modified run is not comparable
                ratios = [_ratio(a, b) for a, b in zip(mag, paper, strict=True)]
                lines.append(lead + f"{run.label} | ours/paper | " + _cells(ratios))
        if own:
            lines.append(lead + "paper | not in the paper | " + _cells(["—"] * 6))
            continue
        values = map(_num, paper) if paper is not None else ["n/a"] * 6
        lines.append(lead + "paper | paper | " + _cells(values))
    return lines


def _section(title: str, text: str) -> list[str]:
    """The lines that open a report section: its heading, a blank line and the text."""
    return [f"## {title}", "", text]


def _paper_tables(runs: Sequence[RunRecord]) -> list[str]:
    out = _section(
        "Paper Tables 4-11",
        "Per axis: our value (for mean tables |mean|, its sign in the next row: the extracted "
        "paper text lost the minus signs, so the paper's values are magnitudes), the paper's "
        f"value and the ratio ours/paper (> 1: our error is larger). Rows marked {OWN} are "
        'spacecoop\'s own controllers (case group "beyond", on the same plant, trajectory and '
        "sampling): the paper has no value for them, so they have no ratio.",
    )
    modified = sorted({r.modified for r in runs if r.modified})
    if modified:
        out[-1] += (
            " Runs marked *modified* were not run as the paper ran them ("
            + "; ".join(modified)
            + ", where the paper's runs last 10 s): their values are shown for reference, "
            "with no ratio to the paper's, which they cannot be compared with."
        )
    for table, (case, stat) in TABLES.items():
        out += ["", f"### Table {table}: case {case} ({_CASE_TEXT[case]}), {_STAT_TEXT[stat]}", ""]
        out += _comparison(case, case, stat, runs)
    return out


def _n_cases(runs: Sequence[RunRecord]) -> list[str]:
    present = [c for c in _N_CASES if any(r.case == c for r in runs)]
    if not present:
        return []
    out = _section(
        "Cases planned on the nominal model (BN, C3N, C5N)",
        "The N cases repeat B, C3 and C5 with the joint references planned (Eq. 8-9) on the "
        "controller's nominal model instead of the uncertain plant. This is what a real robot "
        "can do: it does not know its true inertias, so it can only plan on its model. The "
        "free base of the real plant then reacts differently to the planned joint motion, "
        "and the target leaves the helix even if the joints track their references "
        "perfectly; a joint-space controller cannot see that error. Only feedback of the "
        "measured target pose (re-planning or a task-space loop) removes it. Each N case is "
        "compared with the paper table of its twin, then with our own twin run (ratio N / "
        "non-N, > 1: planning on the nominal model costs accuracy).",
    )
    all_ratios: list[float] = []
    for case in present:
        twin = twin_case(case)
        for table, (paper_case, stat) in TABLES.items():
            if paper_case == twin:
                out += ["", f"### Case {case} vs Table {table} (case {twin}), {_STAT_TEXT[stat]}"]
                out += [""] + _comparison(case, twin, stat, runs)
        out += ["", f"### Case {case} vs our case {twin}: ratio of errors N / non-N", ""]
        out += [
            "| method | friction | stat | " + " | ".join(AXES) + " |",
            "|---|---|---|" + "---:|" * 6,
        ]
        for method, friction in _keys(case, twin, "rms", runs):
            n_run = _first(runs, case, method, friction)
            t_run = _first(runs, twin, method, friction)
            for stat in ("mean", "rms"):
                a = n_run.values(stat) if n_run else None
                b = t_run.values(stat) if t_run else None
                if a is None or b is None:
                    continue
                ratios = np.abs(a) / np.where(b == 0, np.nan, np.abs(b))
                if stat == "rms":
                    all_ratios += [float(v) for v in ratios if np.isfinite(v)]
                cells = [_sig3(v) for v in ratios]
                out.append(f"| {method} | {friction} | {stat} | " + _cells(cells))
    if all_ratios:
        med, lo, hi = np.median(all_ratios), min(all_ratios), max(all_ratios)
        out += ["", f"RMS errors N / non-N over all methods and axes: median {_sig3(med)}, "
                f"range {_sig3(lo)} to {_sig3(hi)}."]  # fmt: skip
    return out


def _first(runs: Sequence[RunRecord], case: str, method: str, friction: str) -> RunRecord | None:
    """The first run of (case, method, friction) with metrics, else the first at all."""
    matches = [r for r in runs if (r.case, r.method, r.friction) == (case, method, friction)]
    with_rows = [r for r in matches if r.status == "ok" and r.values("rms") is not None]
    found = with_rows or matches
    return found[0] if found else None


def _count_wins(afismc: NDArray[np.float64], others: list[NDArray[np.float64]]) -> list[str]:
    return [a for i, a in enumerate(AXES) if all(afismc[i] < o[i] for o in others)]


def _verdicts(runs: Sequence[RunRecord]) -> list[str]:
    out = _section(
        "Did AFISMC beat sign and sat on RMS?",
        'The paper claims AFISMC has the smaller tracking error "in almost all directions". '
        f'Per case: the axes where AFISMC\'s RMS is below both others ("yes" from '
        f"{_MIN_AXES_FOR_YES} of 6 on, the paper's own count for Table 5), at the friction "
        "model the sign and sat runs use.",
    )
    out.append("")
    for case in [c for c in _CASE_ORDER if any(r.case == c for r in runs)]:
        sign = [r for r in runs if r.case == case and r.method == "ismc_sign"]
        friction = sign[0].friction if sign else ("none" if case == "A" else "linear")
        afismc = _first(runs, case, "afismc", friction)
        rivals = [_first(runs, case, m, friction) for m in ("ismc_sign", "ismc_sat")]
        head = f"- Case {case} (friction: {friction}): "
        if afismc is None or afismc.status != "ok" or afismc.values("rms") is None:
            why = "no AFISMC run" if afismc is None else f"AFISMC {afismc.status}"
            msg = f": {_cell(afismc.message)}" if afismc is not None and afismc.message else ""
            out.append(head + f"cannot be decided, {why}{msg}.")
            continue
        ok = [
            r for r in rivals if r is not None and r.status == "ok" and r.values("rms") is not None
        ]
        lost = [f"{r.method} {r.status}" for r in rivals if r is not None and r not in ok]
        if not ok:
            out.append(head + "cannot be decided, no sign/sat run finished"
                       + (f" ({', '.join(lost)})" if lost else "") + ".")  # fmt: skip
            continue
        rms = afismc.values("rms")
        assert rms is not None
        wins = _count_wins(rms, [v for r in ok if (v := r.values("rms")) is not None])
        verdict = "Yes" if len(wins) >= _MIN_AXES_FOR_YES else "No"
        text = f"{verdict}: AFISMC RMS below {' and '.join(r.method for r in ok)} on "
        text += f"{len(wins)} of 6 axes ({', '.join(wins) or 'none'})"
        if lost:
            text += f"; {', '.join(lost)} (AFISMC finished)"
        p_af = paper_value(twin_case(case), "rms", "afismc", friction)
        p_rivals = [paper_value(twin_case(case), "rms", r.method, friction) for r in ok]
        if p_af is not None and all(p is not None for p in p_rivals):
            p_wins = _count_wins(p_af, [p for p in p_rivals if p is not None])
            text += f"; paper: {len(p_wins)} of 6 ({', '.join(p_wins) or 'none'})"
        out.append(head + text + ".")
    return out


def _overview(runs: Sequence[RunRecord]) -> list[str]:
    out = ["## Runs", "", "| run | case | method | friction | Φ (rad/s) | status | wall time (s) "
           "| message |", "|---|---|---|---|---:|---|---:|---|"]  # fmt: skip
    for r in runs:
        status = MARKS.get(r.status) or r.status
        phi = _num(r.phi) if r.phi is not None else ""
        wall = _sig3(r.wall_time_s)
        out.append(f"| `{r.name}` | {r.case} | {r.method} | {r.friction} | {phi} | {status} | "
                   f"{wall} | {_cell(r.message)} |")  # fmt: skip
    bad = [r for r in runs if r.status != "ok"]
    if bad:
        out += ["", "Runs that did not finish (a diverged run's metrics, if shown, cover the "
                "samples before it stopped):", ""]  # fmt: skip
        for r in bad:
            why = _cell(r.message) or "(no message)"
            out.append(f"- {MARKS.get(r.status) or r.status} `{r.name}`: {why}")
    return out


def _image(path: str | os.PathLike[str]) -> str:
    p = Path(path).as_posix()
    return f"![{Path(path).stem}]({p})"


def _figures(runs: Sequence[RunRecord], case_figures: Mapping[str, Sequence[Any]]) -> list[str]:
    if not case_figures and not any(r.figures for r in runs):
        return []
    out = ["## Figures"]
    for case, paths in case_figures.items():
        out += ["", f"### Case {case}", ""] + [_image(p) for p in paths]
    for r in runs:
        if r.figures:
            out += ["", f"<details><summary>Figures of {r.name}</summary>", ""]
            out += [_image(p) for p in r.figures] + ["", "</details>"]
    return out


def _configs(runs: Sequence[RunRecord]) -> list[str]:
    out = _section(
        "Run configurations",
        "Each run's configuration is its `case.toml` (system paths absolute): "
        "`spacecoop run <run folder>/case.toml` repeats the run. The fully resolved "
        "configuration is also stored in the run's `result.h5` (attribute `config`).",
    )
    out.append("")
    for r in runs:
        if r.case_file is not None:
            out.append(f"- [`{r.name}`]({Path(r.case_file).as_posix()})")
        else:
            out.append(f"- `{r.name}`: no case file recorded")
    return out


def report_sections(
    runs: Sequence[RunRecord],
    *,
    extra_sections: list[str] | None = None,
    case_figures: Mapping[str, Sequence[str | os.PathLike[str]]] | None = None,
) -> list[tuple[str, str]]:
    """The report as (section key, Markdown) pairs, in order: ``"head"``, ``"runs"``,
    ``"tables"``, ``"n_cases"``, ``"verdicts"``, ``"figures"``, ``"configs"``, then
    ``"extra"`` for each of ``extra_sections``. Empty sections are left out. The HTML report
    (:mod:`.html_report`) renders the same sections, with interactive figures."""
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    head = [
        "# spacecoop: reproduction of Section 4 of Li et al., Sensors 2024", "",
        f"spacecoop {spacecoop.__version__}, {now}.", "",
        f"Reproduces the simulations of {CITATION} (doi:10.3390/s24123718): two 6-joint arms "
        "on a free-floating base carry a common target along the helix of Eq. 50. Metrics "
        "(Eq. 51) per axis over all samples: e = x_d - x for the position; for the attitude "
        "the rotation vector (axis times angle, inertial frame) of R_d R^T. Cases: A nominal "
        "model; B uncertain model, friction and disturbance; C3/C5 case B with 3 / 5 ms "
        "delay; BN/C3N/C5N as B/C3/C5 with references planned on the nominal model.",
    ]  # fmt: skip
    parts = [
        ("head", head),
        ("runs", _overview(runs)),
        ("tables", _paper_tables(runs)),
        ("n_cases", _n_cases(runs)),
        ("verdicts", _verdicts(runs)),
        ("figures", _figures(runs, case_figures or {})),
        ("configs", _configs(runs)),
    ]
    out = [(key, "\n".join(lines)) for key, lines in parts if lines]
    out += [("extra", s.strip("\n")) for s in extra_sections or []]
    return out


def write_report(
    out_dir: str | os.PathLike[str],
    runs: Sequence[RunRecord],
    *,
    overwrite: bool = False,
    extra_sections: list[str] | None = None,
    case_figures: Mapping[str, Sequence[str | os.PathLike[str]]] | None = None,
) -> Path:
    """Write ``out_dir/report.md`` comparing the runs with the paper's Tables 4-11.

    Parameters
    ----------
    out_dir : path-like
        Report folder (created if missing); figure paths are relative to it.
    runs : sequence of RunRecord
        All runs, any order; several runs of one (case, method, friction) all get rows.
    overwrite : bool, default False
        Replace an existing report; otherwise FileExistsError.
    extra_sections : list of str, optional
        Markdown appended verbatim at the end (e.g. the runner's Φ sweep table).
    case_figures : mapping of str to sequence of path, optional
        Per case code, the figures of :func:`~spacecoop.experiments.viz.figures.case_figures`,
        relative to ``out_dir``; shown before the per-run figures.

    Returns
    -------
    Path
        The report file.
    """
    out = Path(out_dir)
    path = out / "report.md"
    if not overwrite and os.path.lexists(path):
        raise FileExistsError(f"{path} already exists; pass overwrite=True to replace it")
    sections = report_sections(runs, extra_sections=extra_sections, case_figures=case_figures)
    text = "\n\n".join(md for _, md in sections)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".report.md.{uuid.uuid4().hex}.tmp"
    try:
        tmp.write_text(text + "\n", encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _outcome(run: Any) -> str:
    """A long run's outcome: "ran 300 s", "**DIVERGED** at t = 24.3 s: <why>" or "**FAILED**"."""
    wm = run.windows
    if wm is None:
        return f"{MARKS['failed']}: {_cell(run.message)}".rstrip(": ")
    if wm.divergence_time is None:
        return f"ran {wm.t_end:.4g} s"
    why = f": {_cell(run.message)}" if run.message else ""
    return f"{MARKS['diverged']} at t = {wm.divergence_time:.4g} s{why}"


def _long_cells(wm: Any) -> list[str]:
    """Largest position axis, largest rotation axis, force error and |P s| RMS of one pooled
    window, or dashes."""
    if wm is None:
        return ["—"] * 4
    p = wm.pose_rms[0]
    return [_num(float(p[:3].max())), _num(float(p[3:].max())), _num(float(wm.force_rms[0])),
            _num(float(wm.s_inconsistent_rms[0])) if np.isfinite(wm.s_inconsistent_rms[0])
            else "—"]  # fmt: skip


def long_section(
    runs: Sequence[Any],
    figures: Mapping[str, str | os.PathLike[str]] | None = None,
    *,
    windows_csv: str | os.PathLike[str] | None = None,
) -> str:
    """The long-horizon section (Markdown): per case code its figure of per-window RMS curves,
    a table of the RMS over the first window (the paper's 10 s) and over the whole run per
    method (to its end or to where it diverged), and the divergence times.

    Parameters
    ----------
    runs : sequence of :class:`~spacecoop.experiments.analysis.windows.LongRun`
    figures : mapping of case code to path, optional
        :func:`~spacecoop.experiments.viz.figures.long_figures`, relative to the report folder.
    windows_csv : path, optional
        The CSV of every window, relative to the report folder; the section links it.
    """
    figures = figures or {}
    width = next((float(r.windows.t0[1] - r.windows.t0[0]) for r in runs
                  if r.windows is not None and r.windows.t0.size > 1), 10.0)  # fmt: skip
    out = [
        "## Long horizon: per-window RMS over minutes",
        "",
        'The long-horizon cases (group "long") run up to 300 s on a trajectory that stays '
        "reachable (the base-relative circle of Eq. 50, no climb): LA on case A's plant and "
        "gains, LB on case B's (uncertain model, linear friction, disturbance). Per "
        f"{width:g}-s window: the RMS (Eq. 51b over the window's samples) of the largest "
        "position axis and of the largest rotation axis, the RMS of |f_Id − f_I|, and the RMS "
        "of |P s|, the closure-inconsistent part of the joint-space sliding variable s "
        "(docs/long_horizon.md; evaluated every 50th sample; — for a law without a "
        "joint-space s). A run that diverges stops there: its windows and its whole-run RMS "
        "cover the samples before. Numbers as measured.",
    ]
    if windows_csv is not None:
        out += ["", f"Every window of every run: [`{Path(windows_csv).as_posix()}`]"
                f"({Path(windows_csv).as_posix()})."]  # fmt: skip
    by_code: dict[str, list[Any]] = {}
    for r in runs:
        by_code.setdefault(r.code, []).append(r)
    diverged: list[str] = []
    head = ("| method | run | outcome | " + " | ".join(
        f"{q} {span}" for span in (f"0-{width:g} s", "whole run")
        for q in ("pos [m]", "rot [rad]", "force [N]", "\\|P s\\| [rad/s]")) + " |")  # fmt: skip
    for code in sorted(by_code):
        group = by_code[code]
        order = method_order(r.method for r in group)
        group = sorted(group, key=lambda r: (order.index(r.method), r.name))
        out += ["", f"### Case {code}", ""]
        if code in figures:
            out += [_image(figures[code]), ""]
        out += [head, "|---|---|---|" + "---:|" * 8]
        for r in group:
            own = "" if r.method in paper_methods() else f" {OWN}"
            cells = _long_cells(r.first) + _long_cells(r.whole)
            out.append(f"| {r.method}{own} | `{r.name}` | {_outcome(r)} | " + _cells(cells))
            if r.windows is not None and r.windows.divergence_time is not None:
                diverged.append(f"`{r.name}` at t = {r.windows.divergence_time:.4g} s")
    out += ["", ("Diverged: " + "; ".join(diverged) + ".") if diverged
            else "No long-horizon run diverged."]  # fmt: skip
    return "\n".join(out)
