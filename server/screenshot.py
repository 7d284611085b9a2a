"""``python -m server.screenshot PATH``: a screenshot of the real studio page (the README's docs/studio.png).

Spawns a controller on a free loopback port, serves the studio, opens it in headless Chromium
(:mod:`server.browser`), waits until the robot is drawn and the plots have a few seconds of data, and writes
the PNG.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from server.app import local_studio
from server.browser import chromium, open_live_page, pixel_stddev


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m server.screenshot", description=__doc__.splitlines()[0])
    parser.add_argument("path", type=Path, help="PNG to write")
    parser.add_argument("--wait", type=float, default=8.0, help="seconds of live data before the shot")
    args = parser.parse_args(argv)
    with local_studio() as (app, _):
        with chromium() as context:
            page = open_live_page(context, app.url)
            close = page.locator("button.mantine-Notification-closeButton")
            for i in range(close.count()):
                close.nth(i).click()
            time.sleep(args.wait)
            png = page.screenshot()
        args.path.parent.mkdir(parents=True, exist_ok=True)
        args.path.write_bytes(png)
        print(f"wrote {args.path} (grey-level std {pixel_stddev(png):.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
