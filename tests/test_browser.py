"""``view.html`` and ``report.html`` in a real browser: headless system Chromium (Playwright).

Checks that each page loads with no JavaScript error and no network request, that the 3-D
scene and the plots draw (non-blank pixels in their areas; no "WebGL is not supported"),
and that moving the viewer's time slider changes the drawn robot.

Without Chromium the tests skip, unless ``CI=true``: there a missing browser fails
(``.ci/run`` installs it: ``apt-get install chromium``).
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _viz_runs import short_run
from PIL import Image

from spacecoop.experiments.paper.html_report import write_html_report
from spacecoop.experiments.run.runner import read_outcome
from spacecoop.experiments.viz.browser import chromium_executable, launch, wait_for_plots
from spacecoop.experiments.viz.viewer import write_view
from spacecoop.sim import SimulationResult

WEBGL_MISSING = "WebGL is not supported"


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if chromium_executable() is None:
        reason = "no Chromium found; install it with `apt-get install chromium`"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"{reason} (CI must run the browser tests)")
        pytest.skip(reason)
    with launch() as b:
        yield b


class Page:
    """A page that records JavaScript errors and any request that leaves the file system."""

    def __init__(self, browser: Any, path: Path, size: tuple[int, int] = (1280, 760)) -> None:
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.page = browser.new_page(viewport={"width": size[0], "height": size[1]})
        self.page.on("pageerror", lambda exc: self.errors.append(f"pageerror: {exc}"))
        self.page.on(
            "console",
            lambda m: self.errors.append(f"console: {m.text}") if m.type == "error" else None,
        )
        self.page.route("**/*", self._route)
        self.page.goto(path.resolve().as_uri())
        wait_for_plots(self.page)

    def _route(self, route: Any) -> None:
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:")):
            route.continue_()
        else:  # a self-contained page fetches nothing
            self.requests.append(url)
            route.abort()

    def pixels(self, box: dict[str, float]) -> np.ndarray:
        png = self.page.screenshot(clip=box)
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)


def _inked(px: np.ndarray) -> float:
    """Fraction of pixels clearly away from white and from plotly's pale grid background."""
    return float((px.min(axis=2) < 200).mean())


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("browser")
    short_run(out, "A-afismc-none")
    short_run(out, "A-ismc_sign-none")
    return out


def test_viewer_renders_and_the_slider_moves_the_robot(browser: Any, runs: Path) -> None:
    page_path = write_view(runs / "A-afismc-none", frames=30)
    p = Page(browser, page_path)
    page = p.page
    assert WEBGL_MISSING not in page.inner_text("body")
    scene = page.locator("#view #scene").bounding_box()
    assert scene is not None and scene["width"] > 300 and scene["height"] > 300
    assert page.locator("#view .gl-container canvas").count() >= 1
    before = p.pixels(scene)
    assert _inked(before) > 0.02, "the 3-D scene is blank"
    # the 2-D panels: each has drawn curves with content in its plot area
    panels = page.locator("#view .cartesianlayer .subplot")
    assert panels.count() == 4
    for k in range(4):
        box = panels.nth(k).bounding_box()
        assert box is not None and _inked(p.pixels(box)) > 0.005, f"panel {k} is blank"
    # arm 1's drawn points as plotly holds them (a typed array after a frame change)
    arm_js = (
        "() => { const gd = document.getElementById('view');"
        " return JSON.stringify(gd.data.find(t => t.name === 'arm 1').x); }"
    )
    x0 = page.evaluate(arm_js)
    # click the slider rail at 90 % of its length: the frames jump there
    rail = page.locator("#view .slider-rail-rect").bounding_box()
    assert rail is not None
    page.mouse.click(rail["x"] + 0.9 * rail["width"], rail["y"] + rail["height"] / 2)
    page.wait_for_function(f"(x0) => ({arm_js})() !== x0", arg=x0, timeout=20_000)
    page.wait_for_timeout(500)  # the WebGL scene repaints after the data change
    after = p.pixels(scene)
    assert (np.abs(after - before).sum(axis=2) > 60).sum() > 50, "the drawn robot did not move"
    label = page.locator("#view .slider-group text.slider-label").first.text_content() or ""
    assert label.startswith("t = ") and label != "t = 0 s"
    assert p.errors == [] and p.requests == []


def test_report_renders_every_plot(browser: Any, runs: Path, tmp_path: Path) -> None:
    outcomes = [read_outcome(runs / n) for n in ("A-afismc-none", "A-ismc_sign-none")]
    records = [o.record(runs) for o in outcomes if o is not None]
    results = {"A": {o.method: SimulationResult.load(o.directory / "result.h5")
                     for o in outcomes if o is not None}}  # fmt: skip
    path = write_html_report(runs, records, results, overwrite=True)
    p = Page(browser, path, size=(1200, 900))
    plots = p.page.locator(".js-plotly-plot")
    assert plots.count() == 4  # pose errors, internal force, FFT, torques of case A
    for k in range(plots.count()):
        plot = plots.nth(k)
        plot.scroll_into_view_if_needed()
        assert plot.locator("path.js-line").count() >= 2
        box = plot.bounding_box()
        assert box is not None and box["height"] > 200
        assert _inked(np.asarray(Image.open(io.BytesIO(plot.screenshot())).convert("RGB"))) > 0.01
    text = p.page.inner_text("body")
    assert "Paper Tables 4-11" in text and "Run configurations" in text
    links = p.page.eval_on_selector_all("a[href$='case.toml']", "els => els.map(e => e.href)")
    assert len(links) == 2 and all(Path(link.removeprefix("file://")).is_file() for link in links)
    assert p.errors == [] and p.requests == []
