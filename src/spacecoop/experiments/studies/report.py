"""``spacecoop study-report DIR``: ``DIR/study.md`` and figures from ``DIR/runs.parquet``.

Per method: the failure rate (runs that diverged or failed), and for every metric the
median, 5 % and 95 % quantiles over the runs that finished; box plots per method; for grids
the headline metric per grid point, a heat map over two axes (``[report] heatmap``, else the
first two axes with more than one value; the median over any other axis) or, for one axis,
a line per method. Then one sentence per headline metric saying which method is most robust
and by how much.

"Most robust" is read as the lowest 95 % quantile of the metric over all runs, a run that
failed or diverged counting as infinitely bad: the worst cases are what a user of a
controller has to live with, and a method that fails in more than 5 % of the samples
cannot win. "By how much" is the ratio of the 95 % quantiles to the runner-up's, and a
paired comparison with every other method over the samples (or grid points) both finished:
the share in which the winner is better, the median ratio of their values, and the
two-sided Wilcoxon signed-rank p-value of the log ratios.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..paper.values import AXES
from .run import RUNS, SPEC_FILE
from .schema import MC_PARAMETERS
from .store import read_runs

__all__ = ["HEADLINE", "Runs", "robustness_sentence", "write_study_report"]

REPORT_FILE = "study.md"
FIGURE_DIR = "figures"
#: Metrics that get a sentence and a box plot, with their units.
HEADLINE = {"rms_position": "m", "rms_attitude": "rad", "rms_force": "N"}
_TABLE = {
    **HEADLINE,
    **{f"rms_{a}": ("m" if len(a) == 1 else "rad") for a in AXES},
    "max_position": "m",
    "rms_moment": "N m",
    "chattering": "N m/step",
}


class Runs:
    """The rows of a study as numpy columns, sorted by (method, index)."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        table = read_runs(Path(folder) / RUNS)
        if table.num_rows == 0:
            raise ValueError(f"{folder}: {RUNS} holds no runs")
        cols = {n: table.column(n).to_numpy(zero_copy_only=False) for n in table.column_names}
        order = np.lexsort((cols["index"].astype(np.int64), cols["method"].astype(str)))
        self.cols = {n: c[order] for n, c in cols.items()}
        self.methods = list(dict.fromkeys(self.cols["method"].astype(str)))

    def column(self, name: str) -> np.ndarray:
        return self.cols[name]

    def has(self, name: str) -> bool:
        return name in self.cols

    def mask(self, method: str) -> np.ndarray:
        return np.asarray(self.cols["method"] == method)

    def ok(self) -> np.ndarray:
        return np.asarray(self.cols["status"] == "ok")

    def values(self, method: str, metric: str, *, bad: float = math.nan) -> np.ndarray:
        """``metric`` of ``method``'s runs (by index), ``bad`` where the run did not finish."""
        m = self.mask(method)
        v = (
            np.asarray(self.cols[metric][m], dtype=float)
            if metric in self.cols
            else np.full(int(m.sum()), math.nan)
        )
        return np.where(self.ok()[m] & np.isfinite(v), v, bad)

    def index(self, method: str) -> np.ndarray:
        return np.asarray(self.cols["index"][self.mask(method)], dtype=np.int64)


def _fmt(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{x:.3g}"


def _perturbation_text(name: str, spec: Any) -> str:
    spec = spec if isinstance(spec, dict) else {"spread": spec}
    mode = spec.get("mode", MC_PARAMETERS.get(name, (("?",), ""))[0][0])
    return f"{name} ±{spec['spread']:g} ({mode}, {spec.get('distribution', 'uniform')})"


def _paired(runs: Runs, a: str, b: str, metric: str) -> dict[str, float]:
    """Paired comparison of methods a and b on the indices both finished."""
    ia, ib = runs.index(a), runs.index(b)
    va, vb = runs.values(a, metric), runs.values(b, metric)
    common, xa, xb = np.intersect1d(ia, ib, return_indices=True)
    pa, pb = va[xa], vb[xb]
    keep = np.isfinite(pa) & np.isfinite(pb) & (pa > 0) & (pb > 0)
    pa, pb = pa[keep], pb[keep]
    out = {"n": float(pa.size), "better": math.nan, "ratio": math.nan, "p": math.nan}
    if pa.size == 0:
        return out
    d = np.log(pa) - np.log(pb)
    out["better"] = float(np.mean(d < 0))
    out["ratio"] = float(np.exp(np.median(d)))
    if pa.size >= 2 and np.any(d != 0):
        from scipy.stats import wilcoxon

        out["p"] = float(wilcoxon(d).pvalue)
    return out


def robustness_sentence(runs: Runs, metric: str, unit: str, what: str = "samples") -> str:
    """Which method is most robust on ``metric`` and by how much (module docstring)."""
    p95 = {}
    for m in runs.methods:
        v = runs.values(m, metric, bad=math.inf)
        # no interpolation: between two failed runs it would be inf - inf
        p95[m] = float(np.quantile(v, 0.95, method="inverted_cdf")) if v.size else math.inf
    ranked = sorted(runs.methods, key=lambda m: p95[m])
    best = ranked[0]
    if not np.isfinite(p95[best]):
        return (
            f"On `{metric}` no method finishes 95 % of its runs, so none is robust by this measure."
        )
    if len(ranked) == 1:
        return f"On `{metric}`, `{best}` has a 95 % quantile of {_fmt(p95[best])} {unit}."
    second = ranked[1]
    factor = p95[second] / p95[best] if p95[best] > 0 else math.inf
    text = (
        f"On `{metric}`, `{best}` is the most robust: 95 % of its runs stay within "
        f"{_fmt(p95[best])} {unit}, against {_fmt(p95[second])} {unit} for `{second}` "
        f"({_fmt(factor)}× higher)."
    )
    parts = []
    for other in ranked[1:]:
        c = _paired(runs, best, other, metric)
        if c["n"] == 0:
            continue
        p = "" if not np.isfinite(c["p"]) else f", Wilcoxon p = {c['p']:.1g}"
        parts.append(
            f"lower than `{other}`'s in {100 * c['better']:.0f} % of the "
            f"{int(c['n'])} {what} both finished (median ratio "
            f"{_fmt(c['ratio'])}{p})"
        )
    if parts:
        text += " Paired, its value is " + "; ".join(parts) + "."
    return text


def _distribution_table(runs: Runs, metrics: Sequence[str]) -> list[str]:
    lines = ["| metric | method | median | 5 % | 95 % |", "|---|---|---:|---:|---:|"]
    for metric in metrics:
        if not runs.has(metric):
            continue
        for m in runs.methods:
            v = runs.values(m, metric)
            v = v[np.isfinite(v)]
            q = np.quantile(v, [0.5, 0.05, 0.95]) if v.size else [math.nan] * 3
            unit = _TABLE.get(metric, "")
            lines.append(f"| {metric} [{unit}] | {m} | " + " | ".join(_fmt(x) for x in q) + " |")
    return lines


def _status_table(runs: Runs) -> list[str]:
    lines = [
        "| method | case | runs | ok | diverged | failed | failure rate |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    status = runs.column("status").astype(str)
    for m in runs.methods:
        mask = runs.mask(m)
        s = status[mask]
        case = ", ".join(dict.fromkeys(runs.column("case")[mask].astype(str)))
        n, ok = s.size, int(np.sum(s == "ok"))
        div, fail = int(np.sum(s == "diverged")), int(np.sum(s == "failed"))
        lines.append(f"| {m} | {case} | {n} | {ok} | {div} | {fail} | {100 * (n - ok) / n:.1f} % |")
    return lines


def _box_figure(runs: Runs, metrics: Sequence[str], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [m for m in metrics if runs.has(m)]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 4.0), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        data = []
        for m in runs.methods:
            v = runs.values(m, metric)
            data.append(v[np.isfinite(v) & (v > 0)])
        ax.boxplot(data, whis=(5, 95), showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(runs.methods) + 1), runs.methods, rotation=20)
        ax.set_yscale("log")
        ax.set_title(f"{metric} [{_TABLE.get(metric, '')}]")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("per method: box 25-75 %, whiskers 5-95 %, median line")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _grid_axes(runs: Runs, spec: dict[str, Any]) -> list[str]:
    names = []
    for name, val in spec.get("grid", {}).items():
        if runs.has(name) and len(val if isinstance(val, list) else val.get("values", [])) > 1:
            names.append(name)
    return names


def _grid_figure(runs: Runs, axes: Sequence[str], metric: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = runs.methods
    if len(axes) == 1:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for m in methods:
            mask = runs.mask(m)
            x = runs.column(axes[0])[mask]
            v = runs.values(m, metric)
            ax.plot(x, np.where(np.isfinite(v), v, np.nan), "o-", label=m)
            bad = ~np.isfinite(v)
            if np.any(bad):
                ax.plot(
                    x[bad],
                    np.full(
                        int(bad.sum()), np.nanmax(runs.values(m, metric)) if np.any(~bad) else 1.0
                    ),
                    "x",
                    color="k",
                )
        ax.set_xlabel(axes[0])
        ax.set_ylabel(f"{metric} [{_TABLE.get(metric, '')}]")
        ax.set_yscale("log")
        if np.issubdtype(np.asarray(runs.column(axes[0])).dtype, np.number):
            ax.set_xscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        ax.set_title(f"{metric} over {axes[0]} (x: run failed or diverged)")
    else:
        a, b = axes[:2]
        xa = list(dict.fromkeys(runs.column(a).tolist()))
        xb = list(dict.fromkeys(runs.column(b).tolist()))
        fig, axs = plt.subplots(1, len(methods), figsize=(4.6 * len(methods), 3.8), squeeze=False)
        allv = np.concatenate([runs.values(m, metric) for m in methods])
        finite = allv[np.isfinite(allv) & (allv > 0)]
        lo, hi = (np.log10(finite.min()), np.log10(finite.max())) if finite.size else (0, 1)
        im = None
        for ax, m in zip(axs[0], methods, strict=True):
            mask = runs.mask(m)
            va, vb, v = runs.column(a)[mask], runs.column(b)[mask], runs.values(m, metric)
            grid = np.full((len(xb), len(xa)), np.nan)
            for i, ya in enumerate(xa):
                for j, yb in enumerate(xb):
                    sel = (va == ya) & (vb == yb)
                    cell = v[sel]
                    if cell.size:
                        grid[j, i] = np.median(cell) if np.all(np.isfinite(cell)) else np.inf
            shown = np.where(np.isfinite(grid), np.log10(np.where(grid > 0, grid, np.nan)), np.nan)
            im = ax.imshow(shown, origin="lower", aspect="auto", vmin=lo, vmax=hi, cmap="viridis")
            for j, i in zip(*np.nonzero(np.isinf(grid)), strict=True):
                ax.text(i, j, "x", ha="center", va="center", color="red")
            ax.set_xticks(range(len(xa)), [str(x) for x in xa])
            first = ax is axs[0][0]  # one y axis label for the row of maps
            ax.set_yticks(range(len(xb)), [str(x) for x in xb] if first else [])
            ax.set_xlabel(a)
            if first:
                ax.set_ylabel(b)
            ax.set_title(m)
        if im is not None:
            fig.colorbar(im, ax=axs[0].tolist(), label=f"log10 {metric}")
        fig.suptitle(f"median {metric} (x: failed or diverged)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _grid_table(runs: Runs, axes: Sequence[str], metric: str) -> list[str]:
    if not axes:
        return []
    head = "| " + " | ".join(axes) + " | " + " | ".join(runs.methods) + " |"
    lines = [head, "|" + "---|" * len(axes) + "---:|" * len(runs.methods)]
    first = runs.methods[0]
    mask = runs.mask(first)
    for k in range(int(mask.sum())):
        keys = [runs.column(a)[mask][k] for a in axes]
        cells = []
        for m in runs.methods:
            mm = runs.mask(m)
            sel = np.ones(int(mm.sum()), bool)
            for a, key in zip(axes, keys, strict=True):
                sel &= runs.column(a)[mm] == key
            v = runs.values(m, metric)[sel]
            st = runs.column("status")[mm][sel]
            cells.append(
                _fmt(float(np.median(v)))
                if v.size and np.all(np.isfinite(v))
                else ", ".join(dict.fromkeys(st.astype(str))) or "–"
            )
        lines.append("| " + " | ".join(map(str, keys)) + " | " + " | ".join(cells) + " |")
    return lines


def write_study_report(folder: str | os.PathLike[str]) -> Path:
    """Write ``folder/study.md`` and ``folder/figures/*.png`` (replacing earlier ones: they
    are derived from ``runs.parquet``, which is never touched)."""
    out = Path(folder)
    spec_path = out / SPEC_FILE
    if not spec_path.is_file():
        raise FileNotFoundError(f"{out} holds no {SPEC_FILE}: not a study folder")
    spec = tomllib.loads(spec_path.read_text(encoding="utf-8"))
    runs = Runs(out)
    figs = out / FIGURE_DIR
    figs.mkdir(exist_ok=True)
    metric = str(spec.get("report", {}).get("metric", "rms_position"))
    kind = "grid" if "grid" in spec else "monte_carlo" if "monte_carlo" in spec else "single"
    what = "samples" if kind == "monte_carlo" else "grid points"
    lines = [f"# Study `{spec['name']}`", "", str(spec.get("description", "")), ""]
    mc = spec.get("monte_carlo", {})
    if mc:
        q = ", ".join(_perturbation_text(k, v) for k, v in mc.items() if k != "samples")
        lines += [f"Monte Carlo: {mc['samples']} samples, seed {spec.get('seed', 0)}; {q}.", ""]
    n = runs.column("status").size
    lines += [f"{n} runs. Study file: [`{SPEC_FILE}`]({SPEC_FILE}); cases as run: `cases/`.", ""]
    lines += ["## Runs", "", *_status_table(runs), ""]
    lines += ["## Which controller is most robust", ""]
    for m, unit in HEADLINE.items():
        if runs.has(m):
            lines += [robustness_sentence(runs, m, unit, what), ""]
    lines += [
        "## Distributions over the runs that finished",
        "",
        *_distribution_table(runs, list(_TABLE)),
        "",
    ]
    box = _box_figure(runs, list(HEADLINE), figs / "distributions.png")
    lines += [f"![distributions]({box.relative_to(out).as_posix()})", ""]
    axes = _grid_axes(runs, spec)
    heat = spec.get("report", {}).get("heatmap")
    if axes:
        shown = list(heat) if heat else axes[:2]
        lines += [f"## Grid: median `{metric}`", "", *_grid_table(runs, axes, metric), ""]
        fig = _grid_figure(runs, shown, metric, figs / f"grid_{metric}.png")
        lines += [f"![grid]({fig.relative_to(out).as_posix()})", ""]
    status = runs.column("status").astype(str)
    bad = np.nonzero(status != "ok")[0]
    if bad.size:
        lines += [
            "## Runs that did not finish (first 20)",
            "",
            "| method | index | status | message |",
            "|---|---:|---|---|",
        ]
        for i in bad[:20]:
            msg = str(runs.column("message")[i]).replace("|", "\\|")[:200]
            lines.append(
                f"| {runs.column('method')[i]} | {runs.column('index')[i]} | {status[i]} | {msg} |"
            )
        lines.append("")
    if runs.has("run_time_s"):
        t = np.asarray(runs.column("run_time_s"), dtype=float)
        lines += [
            f"Worker time per run: median {np.nanmedian(t):.2f} s, total {np.nansum(t):.0f} s.",
            "",
        ]
    path = out / REPORT_FILE
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
