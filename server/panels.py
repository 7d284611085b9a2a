"""The side panel, generated from the controller's config — never one hand-written block per task.

- **Status**: link (alive / stale / lost), scenario, method, sim time, QP status and iterations, RT tick
  p50/p99, non-RT time, late ticks, snapshot age, render rate, and why the controller runs slower than real
  time when it does; a banner when the controller is lost, and one when the robot fell ("The robot fell at
  t = 8.80 s (left foot lost contact) — Reset") with the Reset button right under it.
- **Weights H_i**: a slider over log₁₀ H_i (10⁰ … 10¹², labelled marks) per task and one for H_{m+1}
  (the contact-wrench weight, task name ``contacts`` on the wire).
- **Gains**: k_p [1/s²] and k_v [1/s] number fields per task.
- **Controller**: method (proposed / pinv / qp / hqp), presets, pause / resume / reset, the scenarios.
- **Events**: the controller's last answers; a rejected value is reverted to the controller's value and
  the rejection shown here and as a notification.

Widgets are shared by every tab (``server.gui``); callbacks only publish. The render loop keeps widgets
in step with the controller's state unless a user touched them in the last :data:`HOLD_S`.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from server.studio_config import StudioConfig

HOLD_S = 1.5  # [s] after a user edit, the state does not overwrite the widget
LOG_RANGE = (0.0, 12.0)  # log₁₀ H range of the weight sliders (10⁰ … 10¹²)
CONTACTS = "contacts"  # the wire name of H_{m+1}
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")

Send = Callable[[str, Mapping[str, Any]], str]


def power_label(exponent: int) -> str:
    """``10⁶`` for 6."""
    return "10" + str(exponent).translate(_SUPERSCRIPT)


def weight_marks() -> tuple[tuple[float, str], ...]:
    """Labelled marks of a log₁₀ weight slider: 10⁰, 10³, …, 10¹²."""
    return tuple((float(e), power_label(e)) for e in range(int(LOG_RANGE[0]), int(LOG_RANGE[1]) + 1, 3))


Command = Callable[[Any], tuple[str, Mapping[str, Any]]]


def _reader(field: str) -> Callable[[np.void], float]:
    return lambda record: float(record[field])


def _log_reader(field: str) -> Callable[[np.void], float]:
    return lambda record: float(np.log10(max(float(record[field]), 1e-300)))


def _weight_command(task: str) -> Command:
    return lambda value: ("weight", {"task": task, "value": 10.0 ** float(value)})


def _gain_command(task: str, gain: str) -> Command:
    return lambda value: ("gains", {"task": task, gain: float(value)})


#: Event kinds shown as a notification as well as in the log (QP failures only in the log: they come in
#: bursts).
NOTIFIED_EVENTS = ("rejected", "error", "sim_diverged", "fell")


def fall_sentence(record: np.void, causes: tuple[str, ...]) -> str:
    """ "The robot fell at t = 8.80 s (left foot lost contact)" when the state says it fell, else ""."""
    try:
        t, code = float(record["fell_t"]), int(record["fall_cause"])
    except (ValueError, KeyError):  # a controller without falls in its state
        return ""
    if not math.isfinite(t):
        return ""
    cause = causes[code] if 0 <= code < len(causes) else f"cause {code}"
    return f"The robot fell at t = {t:.2f} s ({cause})"


@dataclass
class _Field:
    """A widget mirrored from a state field: ``read(record)`` gives the controller's value."""

    handle: Any
    read: Callable[[np.void], float]
    touched: float = -math.inf
    tolerance: float = 1e-6


class Panels:
    """The GUI of one config; :meth:`update` runs on the render loop."""

    def __init__(self, server: viser.ViserServer, config: StudioConfig, send: Send) -> None:
        self.server = server
        self.config = config
        self.send = send
        self._fields: dict[str, _Field] = {}
        self._pending: dict[str, str] = {}  # command id → field key, to revert a rejected value
        self._events: deque[str] = deque(maxlen=6)
        gui = server.gui
        self.banner = gui.add_html(
            "<div style='background:#c62828;color:white;padding:6px;border-radius:4px;font-weight:600'>"
            "Controller lost — waiting for it to come back</div>",
            visible=False,
        )
        self.fall_banner = gui.add_html("", visible=False)
        self.fall_reset = gui.add_button("Reset the robot", color="red", visible=False)

        @self.fall_reset.on_click
        async def _(event: viser.GuiEvent) -> None:
            self.send("control", {"action": "reset"})

        self.status = gui.add_markdown("waiting for the controller …")
        self._folders: list[Any] = [self.banner, self.fall_banner, self.fall_reset, self.status]
        self._weights()
        self._gains()
        self._controls()
        with self._folder("Events"):
            self.event_log = gui.add_markdown("no events yet")

    def _folder(self, label: str, expand: bool = True) -> Any:
        folder = self.server.gui.add_folder(label, expand_by_default=expand)
        self._folders.append(folder)
        return folder

    # ---- building ------------------------------------------------------------------------------------
    def _weights(self) -> None:
        gui = self.server.gui
        with self._folder("Weights H_i (log₁₀)"):
            rows = [(t.name, f"H{t.priority} {t.name}", t.weight) for t in self.config.tasks]
            rows.append((CONTACTS, "H_m+1 contacts", self.config.contact_weight))
            for name, label, weight in rows:
                slider = gui.add_slider(
                    label,
                    min=LOG_RANGE[0],
                    max=LOG_RANGE[1],
                    step=0.1,
                    initial_value=float(np.clip(np.log10(max(weight, 1e-300)), *LOG_RANGE)),
                    marks=weight_marks(),
                    hint=f"log₁₀ of the weight of {name}; moves H by ×10 per unit",
                )
                field_name = "contact_weight" if name == CONTACTS else f"task.{name}.weight"
                key = f"weight:{name}"
                self._fields[key] = _Field(slider, _log_reader(field_name), tolerance=0.05)
                self._bind(key, slider, _weight_command(name))

    def _gains(self) -> None:
        gui = self.server.gui
        with self._folder("Gains k_p [1/s²], k_v [1/s]"):
            for task in self.config.tasks:
                for gain, value in (("kp", task.kp), ("kv", task.kv)):
                    number = gui.add_number(f"{task.name} {gain}", float(value), step=1.0)
                    key = f"{gain}:{task.name}"
                    self._fields[key] = _Field(number, _reader(f"task.{task.name}.{gain}"))
                    self._bind(key, number, _gain_command(task.name, gain))

    def _controls(self) -> None:
        gui, cfg = self.server.gui, self.config
        with self._folder("Controller"):
            if cfg.methods:
                method = gui.add_dropdown("method", cfg.methods, initial_value=cfg.method or cfg.methods[0])
                methods = cfg.methods
                self._fields["method"] = _Field(method, _reader("method"))

                @method.on_update
                async def _(event: viser.GuiEvent) -> None:
                    if event.client is not None:
                        self._touch("method")
                        self.send("method", {"name": str(event.target.value)})

                self._method_names = methods
            run = gui.add_button_group("run", ("pause", "resume", "reset"))

            @run.on_click
            async def _(event: viser.GuiEvent) -> None:
                self.send("control", {"action": str(event.target.value)})

            if cfg.presets:
                presets = gui.add_button_group("preset", cfg.presets)

                @presets.on_click
                async def _(event: viser.GuiEvent) -> None:
                    self.send("preset", {"name": str(event.target.value)})

            if cfg.scenario:
                # the controller plays the motions of the scenario it loaded; others need a restart
                play = gui.add_button_group(f"scenario {cfg.scenario}", ("play", "stop"))

                @play.on_click
                async def _(event: viser.GuiEvent) -> None:
                    if event.target.value == "play":
                        self.send("control", {"action": "start_scenario", "scenario": cfg.scenario})
                    else:
                        self.send("control", {"action": "stop_scenario"})

                others = [s for s in cfg.scenarios if s != cfg.scenario]
                if others:
                    gui.add_markdown(
                        f"Other scenarios ({', '.join(others)}): restart the controller with "
                        "`wbc-studio controller --scenario NAME`."
                    )

    def _bind(self, key: str, handle: Any, command: Command) -> None:
        @handle.on_update
        async def _(event: viser.GuiEvent) -> None:  # on the event loop: publish only
            if event.client is None:  # our own write from the state
                return
            self._touch(key)
            kind, payload = command(event.target.value)
            self._pending[self.send(kind, payload)] = key
            if len(self._pending) > 256:
                self._pending.pop(next(iter(self._pending)))

    def _touch(self, key: str) -> None:
        self._fields[key].touched = time.monotonic()

    # ---- per frame ----------------------------------------------------------------------------------
    def update(
        self, record: np.void | None, link: str, status: str, events: tuple[Mapping[str, Any], ...]
    ) -> None:
        """Mirror the state into the widgets, show the status and the controller's answers."""
        now = time.monotonic()
        self.banner.visible = link in ("lost", "stale")
        if link == "stale":
            self.banner.content = self.banner.content.replace("lost —", "not publishing (stale) —")
        elif "stale" in self.banner.content:
            self.banner.content = self.banner.content.replace("not publishing (stale) —", "lost —")
        self.status.content = status
        self._fall(record if link == "alive" else None)
        for event in events:
            self._event(event, record)
        if record is None or link != "alive":
            for f in self._fields.values():
                f.handle.disabled = link != "alive"
            return
        for key, f in self._fields.items():
            f.handle.disabled = False
            if now - f.touched < HOLD_S:
                continue
            try:
                value = f.read(record)
            except (ValueError, KeyError):
                continue
            if not math.isfinite(value):
                continue
            if key == "method":
                index = int(value)
                if 0 <= index < len(self._method_names) and f.handle.value != self._method_names[index]:
                    f.handle.value = self._method_names[index]
            elif abs(float(f.handle.value) - value) > f.tolerance:
                f.handle.value = value

    def _fall(self, record: np.void | None) -> None:
        """The fall banner and its Reset button, shown while the state says the robot fell."""
        sentence = fall_sentence(record, self.config.fall_causes) if record is not None else ""
        if sentence:
            content = (
                "<div style='background:#b71c1c;color:white;padding:6px;border-radius:4px;font-weight:600'>"
                f"{sentence} — Reset</div>"
            )
            if self.fall_banner.content != content:
                self.fall_banner.content = content
        if self.fall_banner.visible != bool(sentence):
            self.fall_banner.visible = self.fall_reset.visible = bool(sentence)

    def _event(self, event: Mapping[str, Any], record: np.void | None) -> None:
        kind = str(event.get("kind", "?"))
        message = str(event.get("message", ""))
        allowed = event.get("allowed")
        text = f"**{kind}** {event.get('command', '')}: {message}" + (
            f" (allowed: {allowed})" if allowed else ""
        )
        self._events.appendleft(text)
        self.event_log.content = "\n\n".join(self._events)
        key = self._pending.pop(str(event.get("id", "")), None)
        if kind in NOTIFIED_EVENTS:
            for client in self.server.get_clients().values():
                client.add_notification(
                    title=f"controller: {kind}", body=text, auto_close_seconds=5.0, color="red"
                )
            if key is not None:  # revert the widget to the controller's value at once
                f = self._fields[key]
                f.touched = -math.inf
                if record is not None and key != "method":
                    value = f.read(record)
                    if math.isfinite(value):
                        f.handle.value = value

    def remove(self) -> None:
        for handle in reversed(self._folders):
            handle.remove()
        self._folders.clear()
        self._fields.clear()
