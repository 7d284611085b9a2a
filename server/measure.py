"""``python -m server.measure [--seconds S]``: the studio's figures with one browser connected.

Spawns a controller on a free loopback port, serves the studio in this process, opens it in headless
Chromium and drags the CoM gizmo's z arrow up and down by 10 mm every 0.5 s for S seconds. Prints:

- the controller's late-tick fraction over the run (from its state records: Δlate_ticks / Δtick);
- the render loop's rate [Hz] (frames over the run) and its Python time per frame;
- drag → controller target latency: from the ``mouse.move`` call that moves the gizmo to the first state
  record (read with a separate Zenoh client) whose CoM goal has moved — an upper bound that includes the
  browser, viser, Zenoh both ways and the controller's state publication; p50 and p90 [ms], and its two
  halves: until the studio's gizmo callback sends the target (browser + viser), and from there on.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import zenoh

from server.app import local_studio
from server.bridge import client_config
from server.browser import SCENE_CANVAS, SMALL_VIEWPORT, chromium, open_live_page, project
from server.gizmos import GIZMO_SCALE_M


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m server.measure", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="length of the dragging run [s]")
    args = parser.parse_args(argv)
    with local_studio() as (app, endpoint), zenoh.open(client_config(endpoint)) as session:
        states = session.declare_subscriber("wbc/comanplus/state", zenoh.handlers.RingChannel(64))
        while app.built is None or app.link != "alive":
            time.sleep(0.1)
        dtype = app.built.config.dtype

        def latest() -> np.void:
            last = None
            while last is None:
                while (sample := states.try_recv()) is not None:
                    last = sample
                time.sleep(0.001)
            return np.frombuffer(last.payload.to_bytes(), dtype=dtype)[0]

        with chromium(SMALL_VIEWPORT) as context:
            page = open_live_page(context, app.url)
            gizmo = next(g for g in app.built.gizmos.gizmos if g.group.key == "com")
            camera = list(app.server.get_clients().values())[-1].camera  # type: ignore[union-attr]
            origin = np.asarray(gizmo.handle.position, dtype=float)
            camera.position = origin + np.array([1.0, -0.6, 0.15])
            camera.look_at = origin
            time.sleep(2.0)
            box = page.locator(SCENE_CANVAS).bounding_box()
            first = latest()
            frames0, t0 = len(app.frame_ms), time.monotonic()
            frame_count0 = app.frames_total
            latencies: list[float] = []
            to_server: list[float] = []  # mouse.move → the studio's callback sends the target [ms]
            to_goal: list[float] = []  # that send → the state record shows the new goal [ms]
            end, sign = time.monotonic() + args.seconds, -1.0
            while time.monotonic() < end:
                start = np.asarray(gizmo.handle.position, dtype=float)
                grab = start + np.array([0.0, 0.0, 0.6 * GIZMO_SCALE_M])
                a = project(camera, grab)
                b = project(camera, grab + np.array([0.0, 0.0, sign * 0.01]))
                goal0 = float(latest()["task.com.goal"][2])
                page.mouse.move(box["x"] + a[0], box["y"] + a[1])
                page.mouse.down()
                sent = time.monotonic()
                page.mouse.move(box["x"] + b[0], box["y"] + b[1])
                while time.monotonic() - sent < 2.0:
                    if abs(float(latest()["task.com.goal"][2]) - goal0) > 1e-3:
                        got = time.monotonic()
                        latencies.append(1e3 * (got - sent))
                        log = app.built.gizmos.drag_log
                        reached = [t for t, task, _ in log if task == "com" and t >= sent]
                        if reached:  # the studio's gizmo callback sent the target (same clock)
                            to_server.append(1e3 * (reached[0] - sent))
                            to_goal.append(1e3 * (got - reached[0]))
                        break
                page.mouse.up()
                sign = -sign
                time.sleep(0.5)
            last = latest()
            elapsed = time.monotonic() - t0
            frames = app.frames_total - frame_count0
        ticks = int(last["tick"]) - int(first["tick"])
        late = int(last["late_ticks"]) - int(first["late_ticks"])
        frame_ms = sorted(list(app.frame_ms)[-(len(app.frame_ms) - frames0) :] or [float("nan")])
        lat = np.asarray(latencies) if latencies else np.full(1, np.nan)
        print(f"run {elapsed:.1f} s with one browser (headless chromium, SwiftShader), machine shared")
        print(f"controller late ticks: {late} of {ticks} ({100.0 * late / max(ticks, 1):.2f} %)")
        print(
            f"render loop: {frames / elapsed:.1f} Hz, Python time per frame p50 "
            f"{frame_ms[len(frame_ms) // 2]:.1f} ms"
        )
        print(
            f"drag -> controller target: {len(latencies)} drags registered, "
            f"p50 {np.percentile(lat, 50):.1f} ms, p90 {np.percentile(lat, 90):.1f} ms"
        )
        if to_server:
            print(
                f"  of which browser + viser (mouse.move -> the studio sends the target) p50 "
                f"{np.percentile(to_server, 50):.1f} ms, Zenoh + controller + state back p50 "
                f"{np.percentile(to_goal, 50):.1f} ms"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
