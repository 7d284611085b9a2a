"""Headless Debian Chromium driven by playwright (design.md §8), for the browser tests, the screenshot in
the README and the latency measurement — never ``playwright install``: the system ``chromium`` is used
through ``executable_path``; WebGL runs on SwiftShader.
"""

from __future__ import annotations

import io
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from controller.errors import WbcError

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
)
VIEWPORT = {"width": 1280, "height": 800}  # for the README screenshot; tests use SMALL_VIEWPORT
SMALL_VIEWPORT = {"width": 900, "height": 640}  # software WebGL: fewer pixels, less CPU


class PageNotLive(WbcError):
    """The studio's page never showed a live controller (its status line is in the message)."""


class BrowserMissing(WbcError):
    """No Debian chromium or no playwright package on this machine."""


def chromium_path() -> str:
    """Path of the system Chromium; raises :class:`BrowserMissing` naming what was looked for."""
    for path in CHROMIUM_CANDIDATES:
        if Path(path).exists():
            return path
    found = shutil.which("chromium")
    if found:
        return found
    raise BrowserMissing(f"no chromium found (looked for {', '.join(CHROMIUM_CANDIDATES)} and on PATH)")


@contextmanager
def chromium(viewport: dict[str, int] = VIEWPORT) -> Iterator[Any]:
    """A headless Chromium (playwright ``BrowserContext``) with a fresh user-data directory."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise BrowserMissing("the playwright package is not installed (pip install -e '.[test]')") from exc
    executable = chromium_path()
    with tempfile.TemporaryDirectory(prefix="wbc-chromium-") as profile, sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=executable,
            headless=True,
            args=list(FLAGS),
            viewport=viewport,  # type: ignore[arg-type]
        )
        try:
            yield context
        finally:
            context.close()


def pixel_stddev(png: bytes) -> float:
    """Standard deviation of a PNG's grey levels (0 for a blank image)."""
    import matplotlib.image as mpimg

    image = np.asarray(mpimg.imread(io.BytesIO(png), format="png"), dtype=np.float64)
    grey = image[..., :3].mean(axis=-1) if image.ndim == 3 else image
    return float(grey.std() * (255.0 if grey.max() <= 1.0 else 1.0))


SCENE_CANVAS = "canvas[data-engine]"  # three.js tags its WebGL canvas (uPlot's canvases are untagged)


def canvas_stddev(page: Any) -> float:
    """Grey-level standard deviation of a screenshot of the 3-D canvas only."""
    box = page.locator(SCENE_CANVAS).bounding_box()
    return pixel_stddev(page.screenshot(clip=box))


def open_live_page(context: Any, url: str, timeout_ms: float = 120_000) -> Any:
    """A new page on the studio at ``url``, once the 3-D scene is drawn and the status says the controller
    is alive."""
    page = context.new_page()
    page.goto(url)
    # a locator's wait returns nothing; page.wait_for_selector would also adopt the canvas into the page's
    # main world, and in a CI run that step never finished within 60 s after the canvas was seen visible
    page.locator(SCENE_CANVAS).first.wait_for(state="visible", timeout=timeout_ms)
    try:
        page.get_by_text("controller alive").first.wait_for(timeout=timeout_ms)
    except Exception as exc:  # playwright's TimeoutError: say what the status block showed instead
        link = page.get_by_text(re.compile(r"controller (waiting|stale|lost)")).all_inner_texts()
        raise PageNotLive(
            f"the studio at {url} did not say 'controller alive' within {timeout_ms / 1e3:g} s; "
            f"its status said: {' | '.join(link) or 'no controller link line'}"
        ) from exc
    return page


def project(camera: Any, point: np.ndarray) -> np.ndarray:
    """Pixel (u, v) of a world point [m] in a viser client's camera (OpenCV axes, vertical fov), to drive
    the mouse onto a gizmo."""
    w, x, y, z = camera.wxyz
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    p = rot.T @ (point - camera.position)
    height, width = camera.image_height, camera.image_width
    focal = 0.5 * height / np.tan(0.5 * camera.fov)
    return np.array([0.5 * width + focal * p[0] / p[2], 0.5 * height + focal * p[1] / p[2]])
