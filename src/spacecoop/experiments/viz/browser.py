"""Headless Chromium through Playwright, for screenshots of the viewer and the browser tests.

The browser is the system's Chromium (Debian: ``apt-get install chromium``), never one that
Playwright downloads. SwiftShader gives headless Chromium a software WebGL, which plotly's
3-D scenes need (without it the page shows "WebGL is not supported").
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ._files import check_free

__all__ = ["CHROMIUM_ARGS", "chromium_executable", "launch", "screenshot_view", "wait_for_plots"]

#: Software WebGL, no sandbox (root in CI), and no background traffic of the browser itself.
CHROMIUM_ARGS = (
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
)
_NAMES = ("chromium", "chromium-browser")
INSTALL_HINT = "install it with `apt-get install chromium` (Debian/Ubuntu)"


def chromium_executable() -> str | None:
    """Path of the system Chromium (``$SPACECOOP_CHROMIUM`` first), or None."""
    given = os.environ.get("SPACECOOP_CHROMIUM")
    if given:
        return given if Path(given).is_file() else None
    return next((p for p in map(shutil.which, _NAMES) if p), None)


@contextmanager
def launch() -> Iterator[Any]:
    """A headless Playwright ``Browser`` on the system Chromium.

    Raises
    ------
    ValueError
        If Playwright is not installed (``pip install 'spacecoop[browser]'``).
    FileNotFoundError
        If no Chromium is found.
    """
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise ValueError("screenshots need Playwright: pip install 'spacecoop[browser]'") from exc
    exe = chromium_executable()
    if exe is None:
        raise FileNotFoundError(
            f"no Chromium found (looked for {', '.join(_NAMES)}); {INSTALL_HINT}"
        )
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=list(CHROMIUM_ARGS), headless=True)
        try:
            yield browser
        finally:
            browser.close()


def wait_for_plots(page: Any, timeout_ms: float = 60_000) -> None:
    """Wait until every plotly graph on ``page`` has been drawn (its ``_fullLayout`` set and,
    for 3-D scenes, a WebGL canvas present)."""
    page.wait_for_function(
        """() => {
            const gds = Array.from(document.querySelectorAll('.js-plotly-plot'));
            return gds.length > 0 && gds.every(gd => gd._fullLayout &&
                (!gd._fullLayout._has('gl3d') || gd.querySelector('.gl-container canvas')));
        }""",
        timeout=timeout_ms,
    )


def screenshot_view(
    page_path: str | os.PathLike[str],
    png: str | os.PathLike[str],
    *,
    frame: float = 0.5,
    size: tuple[int, int] = (1280, 760),
    overwrite: bool = False,
) -> Path:
    """Screenshot of a viewer page (:mod:`.viewer`) at ``frame`` (fraction of the run).

    Raises
    ------
    FileExistsError
        If ``png`` exists and ``overwrite`` is False.
    """
    out = Path(png)
    check_free(out, overwrite)
    url = Path(page_path).resolve().as_uri()
    with launch() as browser:
        page = browser.new_page(viewport={"width": size[0], "height": size[1]})
        page.goto(url)
        wait_for_plots(page)
        page.evaluate(
            """async (fraction) => {
                const gd = document.getElementById('view');
                const n = gd._transitionData._frames.length;
                const name = String(Math.round(fraction * (n - 1)));
                await Plotly.animate(gd, [name], {mode: 'immediate',
                    frame: {duration: 0, redraw: true}, transition: {duration: 0}});
            }""",
            frame,
        )
        page.wait_for_timeout(500)  # let the WebGL scene repaint after the frame change
        out.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(out))
    return out
