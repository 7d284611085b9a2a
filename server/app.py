"""The web studio: one viser server, one render loop, one Zenoh bridge to the controller.

The render loop (its own thread, :attr:`AppOptions.rate_hz`) is the only code that touches the scene and
the widgets' state: per frame it polls the bridge, rebuilds everything when a (new) config arrives, poses
the scene, the gizmos and the panels from the newest state in one ``server.atomic()`` block, and every
:attr:`AppOptions.plot_every` frames redraws the plots. Viser callbacks only publish commands.

When the controller is lost (liveliness token gone) or stale (no state for 0.5 s) a banner shows, the
gizmos hide and the plots freeze; when it comes back the bridge fetches its config again and the loop
rebuilds: plots cleared, gizmos seeded from the controller's current targets. When the robot fell (the
state's ``fell_t``) a banner says when and why with the Reset button under it, and the plots stay frozen at
the fall until a reset.
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from controller.bus.zenoh_config import free_endpoint, free_port
from controller.errors import WbcError
from controller.runtime.sigterm import popen_holding_sigterm
from controller.runtime.slowdown import slowdown_text
from server.bridge import DEFAULT_CONNECT, DEFAULT_ROBOT, Bridge, Poll
from server.gizmos import TargetGizmos
from server.panels import Panels
from server.plots import Plots
from server.scene import StudioScene
from server.studio_config import StudioConfig

#: Initial camera [m, world]: in front of the robot and to its right, looking at the pelvis.
CAMERA_POSITION = (2.0, -1.8, 1.4)
CAMERA_LOOK_AT = (0.0, 0.0, 0.75)
STATUS_EVERY = 8  # status text and widget mirroring every this many frames (5 Hz at 40 Hz)
_OPEN_TRY_S = 0.5  # [s] each attempt to open the Zenoh session waits this long for the controller


class StudioError(WbcError):
    """The page cannot be served as asked: the port or the host; names the value and what is allowed."""


def check_port(port: int) -> int:
    """``port`` if it is a TCP port (1–65535), else a :class:`StudioError` naming it."""
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise StudioError(f"port {port} is not a TCP port of the page: allowed 1–65535")
    return port


def check_host(host: str) -> None:
    """A :class:`StudioError` unless the page can bind ``host`` (an address of this machine).

    Binds a throw-away socket to (host, any port), which sends nothing. Viser itself would retry 1000 ports
    on an address it cannot bind and then wait forever.
    """
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as probe:
            probe.bind(address)
    except OSError as exc:
        raise StudioError(
            f"cannot serve the page on host {host!r} ({exc.strerror or exc}): use 127.0.0.1 (the default) "
            "or an address of this machine"
        ) from exc


@dataclass(frozen=True)
class AppOptions:
    """Options of the web studio.

    Attributes:
        host: interface viser binds (127.0.0.1 unless asked otherwise).
        port: HTTP port of the page.
        connect: Zenoh endpoint of the controller.
        robot: robot name in the Zenoh keys (``wbc/<robot>/…``).
        rate_hz: render-loop rate [Hz] (30–60: viser batches messages at 60 Hz).
        plot_every: redraw the plots every this many frames (40 Hz / 2 = 20 Hz).
    """

    host: str = "127.0.0.1"
    port: int = 8080
    connect: str = DEFAULT_CONNECT
    robot: str = DEFAULT_ROBOT
    rate_hz: float = 40.0
    plot_every: int = 2

    def __post_init__(self) -> None:
        check_port(self.port)


@dataclass
class _Built:
    config: StudioConfig
    scene: StudioScene
    gizmos: TargetGizmos
    panels: Panels
    plots: Plots


class StudioApp:
    """The web side of WBC Studio; :meth:`start` returns once the page is served."""

    def __init__(self, options: AppOptions = AppOptions()) -> None:
        self.options = options
        self.bridge = Bridge(options.robot, options.connect)
        self.server: viser.ViserServer | None = None
        self.built: _Built | None = None
        self.link = "waiting"
        self.latest: np.void | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._epoch = 0
        self._frames: deque[float] = deque(maxlen=400)  # frame start times [s, monotonic]
        self._rt: deque[float] = deque(maxlen=2000)  # RT tick times of the last samples [ms]
        self._nonrt: deque[float] = deque(maxlen=500)  # non-RT snapshot times [ms]
        self._waiting: viser.GuiMarkdownHandle | None = None
        self._shown_link = ""
        self.frame_ms: deque[float] = deque(maxlen=400)  # Python time per frame [ms]
        self.frames_total = 0  # frames run since start
        self.port = options.port  # the port served: viser takes the next free one when it is in use

    @property
    def url(self) -> str:
        return f"http://{self.options.host}:{self.port}"

    @property
    def port_note(self) -> str:
        """What to tell the user when the page is not on the port asked for ("" when it is)."""
        if self.port == self.options.port:
            return ""
        return f"port {self.options.port} is in use: serving on {self.port}"

    # ---- life cycle --------------------------------------------------------------------------------
    def start(self) -> None:
        """Serve the page, open the Zenoh session and start the render loop.

        Raises:
            StudioError: If the host is not an address of this machine.
        """
        check_host(self.options.host)
        self.server = server = viser.ViserServer(
            host=self.options.host, port=self.options.port, label="WBC Studio", verbose=False
        )
        self.port = server.get_port()
        server.scene.set_up_direction("+z")
        # no HDRI (fetched from the web, and slow on software WebGL) and no shadows: plain lights
        server.scene.configure_environment_map(hdri=None)
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        server.scene.add_light_hemisphere("/light/sky", ground_color=(120, 120, 130), intensity=1.0)
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT
        server.initial_camera.up = (0.0, 0.0, 1.0)
        server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self._waiting = server.gui.add_markdown(
            f"Waiting for the controller of **{self.options.robot}** at `{self.options.connect}` …"
        )
        self._thread = threading.Thread(target=self._loop, name="studio-render", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the loop, close the Zenoh session and the server (also after Ctrl-C inside :meth:`start`)."""
        self._stop.set()
        thread = self._thread
        if thread is not None and thread.is_alive():
            thread.join(timeout=5.0 + _OPEN_TRY_S)
        if thread is None or not thread.is_alive():  # else the render thread closes it when it ends
            self.bridge.close()
        if self.server is not None:
            self.server.stop()

    def render_hz(self) -> float:
        """Render-loop rate over the last frames [Hz] (nan before two frames)."""
        frames = list(self._frames)
        if len(frames) < 2 or frames[-1] == frames[0]:
            return float("nan")
        return (len(frames) - 1) / (frames[-1] - frames[0])

    # ---- the render loop ---------------------------------------------------------------------------
    def _loop(self) -> None:
        try:
            # the page is served and says it waits; the session opens once the controller answers
            while not self._stop.is_set() and not self.bridge.open(timeout_s=_OPEN_TRY_S):
                pass
            self._render()
        finally:
            if self._stop.is_set():  # an attempt that succeeded after stop() looked: close it here
                self.bridge.close()

    def _render(self) -> None:
        period = 1.0 / self.options.rate_hz
        deadline = time.monotonic()
        frame = 0
        while not self._stop.is_set():
            start = time.monotonic()
            self._frames.append(start)
            self.frames_total += 1
            self._frame(self.bridge.poll(start), start, frame)
            frame += 1
            self.frame_ms.append(1e3 * (time.monotonic() - start))
            deadline += period
            slack = deadline - time.monotonic()
            if slack > 0:
                self._stop.wait(slack)
            elif slack < -period:  # more than a frame behind: re-sync instead of catching up
                deadline = time.monotonic()

    def _frame(self, poll: Poll, now: float, frame: int) -> None:
        assert self.server is not None
        if poll.config is not None and poll.epoch != self._epoch:
            if self.built is not None and self.built.config.same_layout(poll.config):
                self.built.plots.history.clear()  # the same controller layout back: keep the widgets
                self.built.gizmos.reseed()
            else:
                self._rebuild(poll.config)
            self._epoch = poll.epoch
            self.latest = None
        built = self.built
        self.link = poll.link
        if built is None:
            return
        if len(poll.samples):
            self.latest = poll.samples[-1]
            self._rt.extend(np.asarray(poll.samples["rt_ms"], dtype=float).tolist())
            nonrt = np.asarray(poll.samples["nonrt_ms"], dtype=float)
            self._nonrt.extend(nonrt[np.isfinite(nonrt)].tolist())
            if poll.link == "alive":
                built.plots.history.extend(before_the_fall(poll.samples))
        alive = poll.link == "alive"
        with self.server.atomic():
            if self.latest is not None and len(poll.samples):
                built.scene.update(self.latest)
            built.gizmos.update(self.latest, alive, built.scene.site_position, now)
            if frame % STATUS_EVERY == 0 or poll.events or poll.link != self._shown_link:
                built.panels.update(self.latest, poll.link, self._status(poll), poll.events)
                self._shown_link = poll.link
        if alive and frame % self.options.plot_every == 0:
            built.plots.update()

    def _rebuild(self, config: StudioConfig) -> None:
        assert self.server is not None
        if self._waiting is not None:
            self._waiting.remove()
            self._waiting = None
        old = self.built
        if old is not None:
            old.plots.remove()
            old.panels.remove()
            old.gizmos.remove()
            old.scene.remove()
        self._rt.clear()
        self._nonrt.clear()
        scene = StudioScene(self.server, config)
        scene.build()
        panels = Panels(self.server, config, self.bridge.send)
        plots = Plots(self.server, config)
        gizmos = TargetGizmos(self.server, config, self.bridge.send)
        self.built = _Built(config, scene, gizmos, panels, plots)

    def _status(self, poll: Poll) -> str:
        cfg, r = poll.config, self.latest
        head = f"**controller {poll.link}**"
        if cfg is not None:
            head += f" · {cfg.robot}" + (f" · scenario {cfg.scenario}" if cfg.scenario else "")
        if r is None or cfg is None:
            return head + "  \nno state yet"
        method = int(r["method"])
        name = cfg.methods[method] if 0 <= method < len(cfg.methods) else str(method)
        rt = np.asarray(self._rt) if self._rt else np.zeros(1)
        nonrt = np.asarray(self._nonrt) if self._nonrt else np.zeros(1)
        code = int(r["qp_status"])
        qp = cfg.qp_statuses[code].removeprefix("PROXQP_") if 0 <= code < len(cfg.qp_statuses) else str(code)
        ticks = max(int(r["tick"]), 1)
        late = int(r["late_ticks"])
        paused = " · **paused**" if bool(r["paused"]) else ""
        return (
            f"{head} · method {name}{paused} · t = {float(r['t']):.2f} s  \n"
            f"{speed_line(r, cfg.deadline)}  \n"
            f"QP {qp}, {int(r['qp_iterations'])} iterations · "
            f"RT p50 {np.percentile(rt, 50):.3f} / p99 {np.percentile(rt, 99):.3f} ms · "
            f"non-RT p50 {np.percentile(nonrt, 50):.2f} ms  \n"
            f"late ticks {late} ({100.0 * late / ticks:.2f} %) · snapshot age {int(r['age_ticks'])} ticks · "
            f"state age {1e3 * poll.state_age_s:.0f} ms · render {self.render_hz():.0f} Hz"
        )

    def serve_forever(self) -> None:
        """:meth:`start`, then block until Ctrl-C (or :meth:`stop` from another thread)."""
        self.start()
        try:
            while not self._stop.wait(0.5):
                pass
        finally:
            self.stop()


def before_the_fall(samples: np.ndarray) -> np.ndarray:
    """The samples the plots take: all of them until the robot fell, none after (the plots freeze at the
    fall; a reset sends the time back to 0 and they start again)."""
    names = samples.dtype.names or ()
    if "fell_t" not in names or not len(samples):
        return samples
    fell = np.asarray(samples["fell_t"], dtype=float)
    keep = ~np.isfinite(fell) | (np.asarray(samples["t"], dtype=float) <= fell)
    return samples if keep.all() else samples[keep]


def speed_line(record: np.void, deadline: str) -> str:
    """ "**slowed to 0.42× real time**: waiting for the dynamics snapshot (non-RT p50 13.0 ms)", or "real
    time" — and the deadline (``slowdown.py``: the same words as the controller's status line)."""
    names = record.dtype.names or ()
    if "slowdown" not in names:
        return "real-time factor: not reported by this controller"
    rtf = float(record["rtf"])
    text = slowdown_text(
        rtf, int(record["slowdown"]), float(record["nonrt_p50_ms"]), float(record["tick_p99_ms"]),
        float(record["rt_cpu"]),
    )  # fmt: skip
    mode = f" · deadline {deadline}" if deadline else ""
    if text:
        head, _, why = text.partition(": ")
        return f"**{head}**: {why}{mode}"
    return (f"real time ({rtf:.2f}×)" if math.isfinite(rtf) else "real time") + mode


@contextmanager
def connected_studio(endpoint: str, timeout_s: float = 30.0) -> Iterator[StudioApp]:
    """A studio in this process on a free loopback port, connected to the controller at ``endpoint``:
    yields once its page is built from that controller's config; stops it on exit.

    Raises:
        AssertionError: If it is not connected within ``timeout_s`` [s] (the link it had is named).
    """
    app = StudioApp(AppOptions(port=free_port(), connect=endpoint))
    app.start()
    try:
        end = time.monotonic() + timeout_s
        while app.built is None or app.link != "alive":
            assert time.monotonic() < end, f"the studio did not connect (link {app.link})"
            time.sleep(0.1)
        yield app
    finally:
        app.stop()


@contextmanager
def local_studio() -> Iterator[tuple[StudioApp, str]]:
    """A controller process and a studio in this process, both on free loopback ports (the screenshot and the
    measurement scripts): yields the started app and the controller's Zenoh endpoint; stops both on exit."""
    endpoint = free_endpoint()
    root = Path(__file__).resolve().parents[1]
    command = [sys.executable, "-m", "controller.cli", "controller", "--listen", endpoint]
    # its own session, as `wbc-studio` starts it (Linux autogroups: see tests/test_web.py's Controller); it
    # stops with this process (controller/runtime/sigterm.py)
    controller = popen_holding_sigterm(command, cwd=root, stdout=subprocess.DEVNULL, start_new_session=True)
    app = StudioApp(AppOptions(port=free_port(), connect=endpoint))
    try:
        app.start()
        yield app, endpoint
    finally:
        app.stop()
        controller.terminate()
        controller.wait(timeout=20)
