"""``python -m server.screenshot PATH``: a screenshot of the real studio page (the README's docs/studio.png).

Spawns a controller on a free loopback port, serves the studio, opens it in headless Chromium
(:mod:`server.browser`), waits until the robot is drawn and the plots have a few seconds of data, and writes
the PNG.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from controller.zenoh_config import free_endpoint, free_port
from server.app import AppOptions, StudioApp
from server.browser import SCENE_CANVAS, chromium, pixel_stddev


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m server.screenshot", description=__doc__.splitlines()[0])
    parser.add_argument("path", type=Path, help="PNG to write")
    parser.add_argument("--wait", type=float, default=8.0, help="seconds of live data before the shot")
    args = parser.parse_args(argv)
    endpoint = free_endpoint()
    root = Path(__file__).resolve().parents[1]
    command = [sys.executable, "-m", "controller.cli", "controller", "--listen", endpoint]
    controller = subprocess.Popen(command, cwd=root, stdout=subprocess.DEVNULL)
    app = StudioApp(AppOptions(port=free_port(), connect=endpoint))
    try:
        app.start()
        with chromium() as context:
            page = context.new_page()
            page.goto(app.url)
            page.wait_for_selector(SCENE_CANVAS, timeout=120_000)
            page.get_by_text("controller alive").first.wait_for(timeout=120_000)
            close = page.locator("button.mantine-Notification-closeButton")
            for i in range(close.count()):
                close.nth(i).click()
            time.sleep(args.wait)
            png = page.screenshot()
        args.path.parent.mkdir(parents=True, exist_ok=True)
        args.path.write_bytes(png)
        print(f"wrote {args.path} (grey-level std {pixel_stddev(png):.1f})")
    finally:
        app.stop()
        controller.terminate()
        controller.wait(timeout=20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
