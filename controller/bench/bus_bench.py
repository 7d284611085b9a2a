"""``wbc-studio bus-bench``: late ticks with the state published at up to 1 kHz vs not published, one run.

One controller node (loop + bus) runs paced for ``windows × window_s`` seconds while a subscriber in another
process receives every state sample; publishing is switched on and off every window (off, on, off, on, …),
so both conditions share the same machine load, and every tick is counted in the window it belongs to. The
design budget is ≤ 0.1 % late ticks (design.md §9); the loop alone does not meet it on this shared 2-core VM
(README, Performance), so the figure to read is the difference between the two conditions.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from controller.bus.serve import ControllerNode, ControllerSettings
from controller.runtime.loop_options import LoopOptions
from controller.runtime.machine import LoadMeter

_SUBSCRIBER = """
import sys, time, zenoh
zenoh.init_log_from_env_or("error")
conf = zenoh.Config.from_json5('{mode: "client", connect: {endpoints: ["%s"]}, '
    'scouting: {multicast: {enabled: false}, gossip: {enabled: false}}}')
with zenoh.open(conf) as session:
    sub = session.declare_subscriber("%s", zenoh.handlers.FifoChannel(1 << 16))
    print("ready", flush=True)
    count, end = 0, time.monotonic() + %f
    while time.monotonic() < end:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.001)
        else:
            count += 1
    print(count, flush=True)
"""


def run_bus_bench(
    out_dir: Path,
    endpoint: str,
    rate_hz: float = 1000.0,
    window_s: float = 5.0,
    windows: int = 12,
    progress: Callable[[str], None] | None = None,
    publisher: str = "rt",
    backend: str | None = None,
) -> dict[str, Any]:
    """Run the A/B measurement and write ``DIR/bus_bench.json``; return its object (``backend``: the
    controller's, None: the scenario's)."""
    say = progress or (lambda _: None)
    # the hard deadline: late ticks are the figure, and a soft deadline waits for the snapshot instead
    settings = ControllerSettings(
        state_rate_hz=rate_hz, listen=endpoint, publisher=publisher, deadline="hard", backend=backend
    )
    duration = windows * window_s
    node = ControllerNode(settings, replace(LoopOptions(), ring_ticks=round(duration * 1000) + 10_000))
    meter = LoadMeter()
    subscriber: subprocess.Popen[str] | None = None
    switches: list[int] = []  # tick at which each window started
    try:
        node.start()
        bus = node.bus
        assert bus is not None
        bus.publishing = False
        keys = node.keys
        script = _SUBSCRIBER % (endpoint, keys.state, duration + 5.0)
        subscriber = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
        assert subscriber.stdout is not None
        subscriber.stdout.readline()  # "ready"
        time.sleep(2.0)  # let the loop settle
        meter.start()
        published0 = bus.published
        cost0, encode0 = bus.publish_ns, bus.encode_ns
        for w in range(windows):
            switches.append(node.loop.context.tick)
            bus.publishing = w % 2 == 1
            say(f"window {w + 1}/{windows}: publishing {'on' if bus.publishing else 'off'}")
            time.sleep(window_s)
        switches.append(node.loop.context.tick)
        meter.stop()
        published = bus.published - published0
        cost_us = (bus.publish_ns - cost0) / max(published, 1) * 1e-3
        encode_us = (bus.encode_ns - encode0) / max(published, 1) * 1e-3
    finally:
        node.stop()
    received = None
    if subscriber is not None:
        try:
            out, _ = subscriber.communicate(timeout=30.0)  # it stops by itself 3 s after the windows
            lines = out.split()
            received = int(lines[-1]) if lines and lines[-1].isdigit() else None
        except subprocess.TimeoutExpired:
            subscriber.kill()
    ring = node.loop.ring.arrays()
    late = ring["late"]
    tick_ns = ring["tick_ns"]
    count = node.loop.ring.count
    first = count - late.size  # tick index of the ring's first entry
    by_state: dict[str, list[float]] = {"off": [], "on": []}
    tick_times: dict[str, list[np.ndarray]] = {"off": [], "on": []}
    per_window = []
    for w in range(windows):
        a, b = switches[w] - first, switches[w + 1] - first
        a, b = max(a, 0), max(b, 0)
        cond = "on" if w % 2 == 1 else "off"
        ticks = b - a
        late_w = float(np.nansum(late[a:b]))
        by_state[cond].append(late_w)
        tick_times[cond].append(tick_ns[a:b])
        per_window.append({"publishing": cond == "on", "ticks": ticks, "late": int(late_w)})
    result: dict[str, Any] = {
        "rate_hz": node.state_rate_hz,
        "publisher": publisher,
        "backend": "python" if getattr(node.loop.assembly.controller, "native", None) is None else "native",
        "window_s": window_s,
        "windows": per_window,
    }
    for cond in ("off", "on"):
        ticks = sum(w["ticks"] for w in per_window if w["publishing"] == (cond == "on"))
        times = np.concatenate(tick_times[cond]) if tick_times[cond] else np.zeros(0)
        result[f"publishing_{cond}"] = {
            "ticks": ticks,
            "late": int(sum(by_state[cond])),
            "late_fraction": sum(by_state[cond]) / max(ticks, 1),
            "tick_ms_p50": float(np.nanpercentile(times, 50)) * 1e-6 if times.size else None,
            "tick_ms_p99": float(np.nanpercentile(times, 99)) * 1e-6 if times.size else None,
        }
    result["encode_and_publish_us_mean"] = cost_us
    result["encode_us_mean"] = encode_us
    result["samples_published"] = published
    result["samples_received"] = received
    result["samples_dropped_by_publisher_thread"] = bus.dropped
    result["machine"] = {"busy_cores": meter.busy_cores, "foreign_cores": meter.foreign_cores}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bus_bench.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return result
