"""``python -m server.measure [--seconds S]``: the studio's figures with one browser connected.

Spawns a controller on a free loopback port, serves the studio in this process, opens it in headless
Chromium and drags the CoM gizmo's z arrow up and down by 10 mm (in five pointer moves 20 ms apart, as a hand
drags) every ~0.5 s for S seconds. Prints:

- the controller's late-tick fraction over the run (from its state records: Δlate_ticks / Δtick);
- the render loop's rate [Hz] (frames over the run) and its Python time per frame;
- drag → controller target latency: from the first pointer move of a drag to the arrival of the first state
  record (read by a separate Zenoh client, timestamped by a thread that drains it) whose CoM goal has moved
  by more than 1 mm — an upper bound that includes the browser, viser, Zenoh both ways and the controller's
  state publication; p50 and p90 [ms], and its two halves: until the studio's gizmo callback sends the
  target (browser + viser), and from there on. Drags whose goal did not move within 2 s of the last pointer
move are counted apart.

Both runs also print the cores each part used over the run (``cpu_shares``): the controller, the studio (this
process: viser, Zenoh, the render loop), Chromium's GPU process (SwiftShader's software WebGL here), its
renderer, the rest of Chromium and playwright's driver, and everything else.

``--no-canvas`` is a stand-in, named as such, for what a user whose browser renders on a GPU would get: the
same page with its 3-D canvas hidden (``display: none``: the browser then draws no WebGL), the robot
standing as with ``--stand`` (nothing can be dragged without the canvas). It is never the real figure.

With ``--stand`` nothing is dragged: the page stays open for S seconds while the robot stands, and the
run prints (JSON) whether it stood — its CoM height against the height at the start, from the state records,
and whether a fall was reported — how much slower than real time the controller ran (sim time over wall time
from the records, and the records' own ``rtf`` and ``slowdown``), and what the page's status block said
about it, read from the page once a second (the speed line: "slowed to 0.42× real time: waiting for …").
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import threading
import time
from collections import deque
from typing import Any

import numpy as np
import zenoh

from controller.bus.state_record import decode
from controller.runtime.machine import LoadMeter, ProcessUse, cpu_shares, is_controller, processes
from controller.runtime.slowdown import CAUSES
from server.app import StudioApp, local_studio
from server.bridge import client_config
from server.browser import SCENE_CANVAS, SMALL_VIEWPORT, chromium, open_live_page, project
from server.gizmos import GIZMO_SCALE_M

HOVER_S = 0.15  # [s] between pointer move, press and drag: a few frames of the page, even when starved
DRAG_STEPS = 5  # pointer moves per 10 mm drag, 20 ms apart (the first already moves the goal by 2 mm)
DRAG_M = 0.01  # [m] each drag, alternately down and up (inside the CoM workspace: −0.05 … +0.01 m in z)
WAIT_S = 2.0  # [s] a drag whose goal has not moved this long after its last pointer move is missed


class StateWatch:
    """Drains the state subscriber on its own thread: (arrival time.monotonic(), CoM goal z) per record."""

    def __init__(self, states: Any, dtype: np.dtype) -> None:
        self._states = states
        self._dtype = dtype
        self.goals: deque[tuple[float, float]] = deque(maxlen=20_000)
        self.kept: list[np.void] = []  # every 50th record (~10 Hz at the default 500 Hz)
        self.newest: np.void | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="measure-states", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            sample = self._states.try_recv()
            if sample is None:
                time.sleep(0.0005)
                continue
            record = decode(self._dtype, sample.payload.to_bytes())
            self.newest = record
            if int(record["tick"]) % 100 == 0:
                self.kept.append(record)
            self.goals.append((time.monotonic(), float(record["task.com.goal"][2])))

    def latest(self) -> np.void:
        """The newest record (waits for the first)."""
        while self.newest is None:
            time.sleep(0.001)
        return self.newest

    def moved_after(self, since: float, goal0: float) -> float | None:
        """Arrival time of the first record after ``since`` whose goal z is > 1 mm from ``goal0``."""
        for t, z in list(self.goals):
            if t >= since and abs(z - goal0) > 1e-3:
                return t
        return None

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m server.measure", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="length of the dragging run [s]")
    parser.add_argument(
        "--stand", action="store_true", help="no drags: does the robot stand, and what does the page say"
    )
    parser.add_argument(
        "--no-canvas",
        action="store_true",
        help="stand-in for a browser with a GPU: the page's 3-D canvas hidden, the robot standing (--stand)",
    )
    args = parser.parse_args(argv)
    with local_studio() as (app, endpoint), zenoh.open(client_config(endpoint)) as session:
        states = session.declare_subscriber("wbc/comanplus/state", zenoh.handlers.RingChannel(64))
        while app.built is None or app.link != "alive":
            time.sleep(0.1)
        watch = StateWatch(states, app.built.config.dtype)
        try:
            with chromium(SMALL_VIEWPORT) as context:
                page = open_live_page(context, app.url)
                if args.no_canvas:
                    page.add_style_tag(content=f"{SCENE_CANVAS} {{ display: none !important; }}")
                if args.stand or args.no_canvas:
                    figures = _stand_run(page, watch, args.seconds)
                    figures["stand_in"] = "3-D canvas hidden (not the real figure)" if args.no_canvas else ""
                    print(json.dumps(figures, indent=2, ensure_ascii=False))
                    return 0
                result = _drag_run(app, page, watch, args.seconds)
        finally:
            watch.stop()
    _report(*result)
    return 0


#: The status block's text (its speed line ends with the deadline) and its speed line
#: (``server.app.speed_line``).
STATUS_BLOCK = re.compile(r"· deadline (soft|hard)")
SPEED_LINE = re.compile(r"slowed to \d+\.\d\d× real time: [^·\n]*|real time( \(\d+\.\d\d×\))?")


def _stand_run(page: Any, watch: StateWatch, seconds: float) -> dict[str, Any]:
    """The robot standing with the page open for ``seconds`` [s]: the figures ``--stand`` prints."""
    first = watch.latest()
    meter = LoadMeter()
    meter.start()
    census = processes()
    t0, said = time.monotonic(), []
    status = page.get_by_text(STATUS_BLOCK).first  # the whole block (the speed line's head is bold)
    while time.monotonic() < t0 + seconds:
        time.sleep(1.0)
        found = SPEED_LINE.search(status.inner_text()) if status.count() else None
        said.append(found.group(0).strip() if found else "")
    last = watch.latest()
    wall = time.monotonic() - t0
    meter.stop()
    kept = np.array([r for r in watch.kept if r["tick"] >= first["tick"]], dtype=first.dtype)
    z = np.concatenate([[first["com"][2]], kept["com"][:, 2], [last["com"][2]]])
    slowed = [line for line in said if line.startswith("slowed to")]
    return {
        "seconds": wall,
        "com_z_start_m": float(first["com"][2]),
        "com_z_max_deviation_mm": 1e3 * float(np.max(np.abs(z - z[0]))),
        "com_z_samples": int(z.size),
        "sim_time_s": [float(first["t"]), float(last["t"])],
        "fell": bool(np.isfinite(kept["fell_t"]).any() or np.isfinite(last["fell_t"])),
        "fall_banner_on_page": page.get_by_text("The robot fell", exact=False).count() > 0,
        "rtf_measured": (float(last["t"]) - float(first["t"])) / wall,
        "rtf_reported_median": float(np.nanmedian(kept["rtf"])),
        "slowdown": {name: int(np.sum(kept["slowdown"] == i)) for i, name in enumerate(CAUSES)},
        "snapshot_age_max_ticks": int(kept["age_ticks"].max()),
        "late_tick_fraction": (int(last["late_ticks"]) - int(first["late_ticks"]))
        / max(int(last["tick"]) - int(first["tick"]), 1),
        "page_reads": len(said),
        "page_said_slowed": len(slowed),
        "page_last_slowed_line": slowed[-1] if slowed else "",
        "page_said_real_time": sum(line.startswith("real time") for line in said),
        "machine_busy_cores": meter.busy_cores,
        "cores_by_part": cpu_shares(census, processes(), wall, _part),
    }


def _part(process: ProcessUse) -> str:
    """Which part of the measured set-up a process is (``cpu_shares``' groups)."""
    command = process.command
    if process.pid == os.getpid():
        return "studio (this process: viser, Zenoh, render loop)"
    if is_controller(command):
        return "controller"
    if "chromium" in command or "chrome" in command:
        if "--type=gpu-process" in command:
            return "chromium GPU process (software WebGL)"
        if "--type=renderer" in command:
            return "chromium renderer"
        return "chromium, the rest"
    if "playwright" in command:
        return "playwright driver"
    return "other"


def _drag_run(app: StudioApp, page: Any, watch: StateWatch, seconds: float) -> tuple[Any, ...]:
    built = app.built
    assert built is not None and app.server is not None
    gizmo = next(g for g in built.gizmos.gizmos if g.group.key == "com")
    camera = list(app.server.get_clients().values())[-1].camera
    origin = np.asarray(gizmo.handle.position, dtype=float)
    camera.position = origin + np.array([1.0, -0.6, 0.15])
    camera.look_at = origin
    time.sleep(2.0)
    box = page.locator(SCENE_CANVAS).bounding_box()
    scale = camera.image_width / box["width"]  # the client's render size [px] per CSS pixel
    mouse = page.mouse
    first = watch.latest()
    frames0, t0 = len(app.frame_ms), time.monotonic()
    frame_count0 = app.frames_total
    census = processes()
    latencies: list[float] = []
    to_server: list[float] = []  # first pointer move → the studio's callback sends the target [ms]
    to_goal: list[float] = []  # that send → the state record shows the new goal [ms]
    missed = 0
    end, sign = time.monotonic() + seconds, -1.0
    while time.monotonic() < end:
        start = np.asarray(gizmo.handle.position, dtype=float)
        grab = start + np.array([0.0, 0.0, 0.6 * GIZMO_SCALE_M])
        a = project(camera, grab) / scale
        b = project(camera, grab + np.array([0.0, 0.0, sign * DRAG_M])) / scale
        goal0 = float(watch.latest()["task.com.goal"][2])
        mouse.move(box["x"] + a[0], box["y"] + a[1])
        time.sleep(HOVER_S)  # the gizmo picks the axis under the pointer on a frame after the move
        mouse.down()
        time.sleep(HOVER_S)
        sent = time.monotonic()
        for s in np.linspace(0.0, 1.0, DRAG_STEPS + 1)[1:]:
            p = a + s * (b - a)
            mouse.move(box["x"] + p[0], box["y"] + p[1])
            time.sleep(0.02)
        moved = time.monotonic()  # a starved page takes its time over the moves: wait from their end
        got = None
        while got is None and time.monotonic() - moved < WAIT_S:
            got = watch.moved_after(sent, goal0)
            time.sleep(0.005)
        if got is None:
            missed += 1
        else:
            latencies.append(1e3 * (got - sent))
            reached = [t for t, task, _ in built.gizmos.drag_log if task == "com" and t >= sent]
            if reached:  # the studio's gizmo callback sent the target (same clock)
                to_server.append(1e3 * (reached[0] - sent))
                to_goal.append(1e3 * (got - reached[0]))
        mouse.up()
        sign = -sign
        time.sleep(0.5)
    last = watch.latest()
    elapsed = time.monotonic() - t0
    frames = app.frames_total - frame_count0
    frame_ms = list(app.frame_ms)[-(len(app.frame_ms) - frames0) :]
    shares = cpu_shares(census, processes(), elapsed, _part)
    return first, last, elapsed, frames, frame_ms, latencies, to_server, to_goal, missed, shares


def _report(
    first: np.void,
    last: np.void,
    elapsed: float,
    frames: int,
    frame_ms: list[float],
    latencies: list[float],
    to_server: list[float],
    to_goal: list[float],
    missed: int,
    shares: dict[str, float],
) -> None:
    ticks = int(last["tick"]) - int(first["tick"])
    late = int(last["late_ticks"]) - int(first["late_ticks"])
    per_frame = float(np.median(frame_ms)) if frame_ms else float("nan")
    lat = np.asarray(latencies) if latencies else np.full(1, np.nan)
    print(f"run {elapsed:.1f} s with one browser (headless chromium, SwiftShader), machine shared")
    rtf = (float(last["t"]) - float(first["t"])) / elapsed
    print(
        f"controller late ticks: {late} of {ticks} ({100.0 * late / max(ticks, 1):.2f} %), "
        f"{rtf:.2f}× real time"
    )
    print(f"render loop: {frames / elapsed:.1f} Hz, Python time per frame p50 {per_frame:.1f} ms")
    print(
        f"drag -> controller target: {len(latencies)} drags registered ({missed} missed), "
        f"p50 {np.percentile(lat, 50):.1f} ms, p90 {np.percentile(lat, 90):.1f} ms"
    )
    if to_server:
        print(
            f"  of which browser + viser (first pointer move -> the studio sends the target) p50 "
            f"{np.percentile(to_server, 50):.1f} ms, Zenoh + controller + state back p50 "
            f"{np.percentile(to_goal, 50):.1f} ms"
        )
    print("cores by part: " + ", ".join(f"{name} {cores:.2f}" for name, cores in shares.items()))


if __name__ == "__main__":
    sys.exit(main())
