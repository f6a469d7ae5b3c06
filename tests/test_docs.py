"""The documentation site and the README that is its front page.

The site builds strictly (``mkdocs build --strict``: a warning fails), which runs every
tutorial of ``docs/tutorials/`` and generates the reference pages from the code
(``docs/_gen/hooks.py``); the README stays at most 150 lines, its links into the site
resolve in the built site, and the numbers it and the reproduction page quote are the
registered metrics.
"""

from __future__ import annotations

import csv
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SHIPPED = ROOT / "docs" / "reproduction" / "metrics.csv"
REGISTERED = ROOT / "tests" / "data" / "metrics_main.znver3.csv"
README_LINES = 150
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site")
    command = [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)]
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    print(done.stderr[-3000:])
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-10000:]
    return out


def test_site_builds_with_every_page(site: Path) -> None:
    for page in ("index", "reproduction", "changelog", "reference/case-file",
                 "reference/system-file", "reference/study-file", "reference/tuning-file",
                 "reference/result-file",
                 "reference/cli", "reference/api/index", "tutorials/index"):  # fmt: skip
        assert (site / f"{page}.html").is_file(), page
    tutorials = sorted((ROOT / "docs" / "tutorials").glob("[0-9]_*.py"))
    assert len(tutorials) >= 3
    for script in tutorials:
        assert (site / "tutorials" / f"{script.stem}.html").is_file(), script.name


def test_readme_is_a_front_page() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_LINES, f"README.md has {len(lines)} lines"
    text = "\n".join(lines)
    assert "make docs" in text and "site/index.html" in text


def _site_path(site: Path, target: str) -> Path:
    """Where a README link into docs/ lands in the built site."""
    rel = target.split("#", 1)[0].removeprefix("docs/")
    return site / (rel[: -len(".md")] + ".html" if rel.endswith(".md") else rel)


def test_readme_links_resolve(site: Path) -> None:
    targets = LINK.findall(README.read_text(encoding="utf-8"))
    into_site = [t for t in targets if t.startswith("docs/")]
    assert into_site and "docs/index.md" in into_site
    for target in targets:
        if target.startswith(("http://", "https://")):
            continue
        where = _site_path(site, target) if target.startswith("docs/") else ROOT / target
        assert where.exists(), f"README link {target} -> {where}"


def _rows(path: Path) -> list[dict[str, str]]:
    lines = [ln for ln in path.read_text("utf-8").splitlines() if ln and not ln.startswith("#")]
    return list(csv.DictReader(lines))


def test_shipped_metrics_are_the_registered() -> None:
    # the reproduction page is built from the shipped copy; it must be the registered rows
    assert _rows(SHIPPED) == _rows(REGISTERED)


def _rounds_to(cell: float, value: float) -> bool:
    """``cell`` (two significant figures) is ``value`` rounded."""
    half = 0.5 * 10 ** (math.floor(math.log10(abs(cell))) - 1)
    return abs(cell - value) <= half * (1 + 1e-9)


def test_readme_table_is_the_shipped_metrics() -> None:
    from spacecoop.experiments.paper.values import AXES, paper_value

    rms = {r["name"]: r for r in _rows(SHIPPED) if r["stat"] == "rms"}
    section = README.read_text(encoding="utf-8").split("## What the reproduction shows", 1)[1]
    seen = 0
    for line in section.splitlines():
        m = re.match(r"\| ([A-C]\d?-\w+)(?: \((\w+)\))? \|(.*)\|\s*$", line)
        if m is None:
            continue
        name = f"{m.group(1)}-{m.group(2) or 'none'}"
        cells = [c.split("/") for c in m.group(3).split("|")]
        row = rms[name]
        paper = paper_value(row["case"], "rms", row["method"], row["friction"])
        assert paper is not None, name
        for axis, (ours, theirs) in zip(("x", "z", "rx"), cells, strict=True):
            assert _rounds_to(float(ours), float(row[axis])), (name, axis, ours, row[axis])
            theirs_value = float(paper[AXES.index(axis)])
            assert _rounds_to(float(theirs), theirs_value), (name, axis, theirs, theirs_value)
        seen += 1
    assert seen == 6
