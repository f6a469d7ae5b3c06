"""What a reproduction writes beside its run folders: case figures and animations,
``metrics.csv``, the long-horizon summary and the two reports.

``DIR/figures/<code>_*.png``
    :func:`~spacecoop.experiments.viz.figures.case_figures` over the methods of each case code.
``DIR/figures/<code>_animation.gif``
    The 3-D scene of one run per case (:data:`GIF_METHOD`,
    :mod:`~spacecoop.experiments.viz.animate`).
``DIR/long/windows.csv``, ``DIR/long/figures/<code>_windows.png``
    Every 10-s window of each long run and the per-window RMS curves.
``DIR/metrics.csv``, ``DIR/report.md``, ``DIR/report.html``
    Every run's Eq. 51 rows; :func:`~spacecoop.experiments.paper.report.write_report` and,
    the same content with interactive figures,
    :func:`~spacecoop.experiments.paper.html_report.write_html_report`.

A figure or an animation that cannot be drawn is reported on the console and left out; the
rest of the report is written.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from rich.console import Console

from ...sim.result import SimulationResult
from ..analysis import metrics, windows
from ..run.runner import RESULT_FILE, RunOutcome
from ..viz import figures
from . import report
from .values import AXES

__all__ = ["FIGURE_DIR", "LONG_DIR", "PHI_DIR", "case_results", "write_outputs", "write_reports"]

#: Sub-folders of a reproduction: the Φ sweep's runs, the figures, the long runs.
PHI_DIR = "phi_sweep"
FIGURE_DIR = "figures"
LONG_DIR = "long"


def rms_section(outcomes: Sequence[RunOutcome], duration: float | None, base: str) -> str:
    """The report section of the Φ sweep of ``base``: each run's RMS pose errors."""
    head = "| Φ (rad/s) | run | " + " | ".join(
        f"{a} ({'m' if len(a) == 1 else 'rad'})" for a in AXES
    )
    lines = [
        "## Case A, TDE + ISMC (sat): boundary layer Φ",
        "",
        "The paper does not give Φ, the width of sat(s/Φ); the case files use 0.05 rad/s. "
        f"RMS pose errors (Eq. 51b) of `{base}` over Φ"
        + ("" if duration is None else f", {duration:g} s runs")
        + ":",
        "",
        head + " |",
        "|---:|---|" + "---:|" * len(AXES),
    ]
    for o in sorted(outcomes, key=lambda o: (o.phi is None, o.phi or 0.0)):
        rms = next((r for r in o.rows if r.get("stat") == "rms"), None)
        cells = [f"{float(rms[a]):.2e}" for a in AXES] if rms else ["–"] * len(AXES)
        mark = report.MARKS.get(o.status, o.status)
        phi = "?" if o.phi is None else f"{o.phi:g}"
        run = f"`{o.name}` {mark}".strip()
        lines.append(f"| {phi} | {run} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _method_key(outcome: RunOutcome) -> str:
    """Legend key of a run among its case's runs: the method, plus the friction model when it
    is not the case's usual one ("afismc", "afismc-stribeck")."""
    if outcome.friction in ("none", "linear"):
        return outcome.method
    return f"{outcome.method}-{outcome.friction}"


def case_results(main: Sequence[RunOutcome]) -> dict[str, dict[str, SimulationResult]]:
    """Per case code, the saved result of each of its runs by method key."""
    by_code: dict[str, dict[str, SimulationResult]] = {}
    for o in main:
        h5 = o.directory / RESULT_FILE
        if h5.is_file():
            by_code.setdefault(o.case, {})[_method_key(o)] = SimulationResult.load(
                h5, max_samples=figures.FIGURE_SAMPLES
            )
    return by_code


def case_figures(
    by_code: Mapping[str, Mapping[str, SimulationResult]], out: Path, console: Console
) -> dict[str, list[Path]]:
    written: dict[str, list[Path]] = {}
    for code, results in by_code.items():
        try:
            paths = figures.case_figures(results, out / FIGURE_DIR, case_code=code)
        except Exception as exc:  # keep the report even if one figure cannot be drawn
            console.print(f"[red]case {code}: figures failed: {exc!r}")
            continue
        written[code] = [Path(os.path.relpath(p, out)) for p in paths]
    return written


#: Method whose run animates each case in the reports (else the case's first run).
GIF_METHOD = "afismc"
#: The reports' GIFs: small, without axes, 2.5x real time at 8 frames/s (a 10 s run gives 33
#: frames), so that seven of them add seconds, not minutes, to a reproduction.
GIF_FPS, GIF_SPEED, GIF_SIZE = 8, 2.5, (420, 360)


def case_gifs(
    by_code: Mapping[str, Mapping[str, SimulationResult]], out: Path, console: Console
) -> dict[str, Path]:
    """``figures/<code>_animation.gif`` of each case (paths relative to ``out``)."""
    from ..viz.animate import render_animation
    from ..viz.scene import build_scene

    written: dict[str, Path] = {}
    for code, results in by_code.items():
        key = GIF_METHOD if GIF_METHOD in results else next(iter(results))
        result = results[key]
        path = out / FIGURE_DIR / f"{code}_animation.gif"
        try:
            if result.n_samples == 0:
                continue
            duration = float(result.t[-1] - result.t[0])
            frames = max(2, int(round(duration / GIF_SPEED * GIF_FPS)) + 1)
            scene = build_scene(result, frames=frames, name=f"case {code}: {key}")
            path.parent.mkdir(parents=True, exist_ok=True)
            render_animation(scene, path, fps=GIF_FPS, size_px=GIF_SIZE, axes=False)
        except Exception as exc:  # a missing animation must not lose the report
            console.print(f"[red]case {code}: animation failed: {exc!r}")
            continue
        written[code] = Path(os.path.relpath(path, out))
    return written


def long_section(out: Path, long_runs: Sequence[RunOutcome], console: Console) -> list[str]:
    """The long-horizon section of the reports (none without long runs); writes
    ``long/windows.csv`` and the figures ``long/figures/<code>_windows.png``."""
    if not long_runs:
        return []
    try:
        summaries = windows.summarise_runs([o.directory for o in long_runs])
        csv_path = windows.write_windows_csv(summaries, out / LONG_DIR / "windows.csv")
    except Exception as exc:  # the run folders stay; the rest of the report must not be lost
        console.print(f"[red]long-horizon summary failed: {exc!r}")
        return [f"## Long horizon: per-window RMS over minutes\n\nThe long runs in "
                f"`{LONG_DIR}/` could not be summarised: {exc!r}"]  # fmt: skip
    try:
        drawn = figures.long_figures(summaries, out / LONG_DIR / FIGURE_DIR, overwrite=True)
    except Exception as exc:  # keep the section (its table) even if the figure cannot be drawn
        console.print(f"[red]long-horizon figures failed: {exc!r}")
        drawn = {}
    rel = {code: os.path.relpath(p, out) for code, p in drawn.items()}
    return [report.long_section(summaries, rel, windows_csv=os.path.relpath(csv_path, out))]


def write_outputs(
    out: Path,
    main: Sequence[RunOutcome],
    sweep: Sequence[RunOutcome],
    long_runs: Sequence[RunOutcome],
    duration: float | None,
    sweep_base: str,
    console: Console,
) -> Path:
    """Everything of the module docstring from the outcomes of the main runs, the Φ sweep of
    ``sweep_base`` and the long runs; returns the path of ``report.md``."""
    by_code = case_results(main)
    case_figs = case_figures(by_code, out, console)
    for code, gif in case_gifs(by_code, out, console).items():
        case_figs.setdefault(code, []).insert(0, gif)
    rows = [row for o in [*main, *long_runs] for row in o.rows]
    metrics.write_metrics_csv(rows, out / "metrics.csv", overwrite=True)
    extra = long_section(out, long_runs, console)
    extra += [rms_section(sweep, duration, sweep_base)] if sweep else []
    return write_reports(out, [*main, *long_runs], extra, case_figs, by_code)


def write_reports(
    out: Path,
    runs: Sequence[RunOutcome],
    extra: list[str],
    case_figs: Mapping[str, Sequence[Path]],
    by_code: Mapping[str, Mapping[str, SimulationResult]],
) -> Path:
    """``report.md`` and ``report.html`` (same sections, the latter with interactive figures)."""
    from .html_report import write_html_report

    records = [o.record(out) for o in runs]
    path = report.write_report(out, records, overwrite=True, extra_sections=extra,
                               case_figures=case_figs)  # fmt: skip
    write_html_report(out, records, by_code, extra_sections=extra, case_figures=case_figs,
                      overwrite=True)  # fmt: skip
    return path


_FIGURE_ORDER = ("trajectory", "pose_errors", "internal_force", "internal_force_fft", "torques")


def figure_order(path: Path) -> tuple[int, str]:
    """Case figures in the order ``case_figures`` writes them (others after, by name)."""
    kind = path.stem.split("_", 1)[-1]
    return (_FIGURE_ORDER.index(kind) if kind in _FIGURE_ORDER else len(_FIGURE_ORDER), path.name)
