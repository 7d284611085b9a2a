"""Live plots (uPlot via ``add_uplot``), generated from a table over the config's tasks and contacts.

A rolling :data:`WINDOW_S` of states, sampled every :data:`SAMPLE_S`, redrawn at the app's plot rate
(20–30 Hz). Samples where a plot's series are not all finite are skipped (uPlot cannot draw NaN). Plots:

- CoP x and CoP y of each contact [mm], measured and predicted, against its bounds;
- f_z per contact [N] (robot on environment, pressing < 0) against ε (f_z ≤ ε);
- friction use √(f_x² + f_y²)/|f_z| per contact against its μ;
- torques of the chosen joints [N·m] against ±limit (default: the left knee);
- ‖ẍ_opt − ẍ*‖ per task (the paper's Fig. 9: how much the QP amends each task);
- ‖x_d − x‖ per task [m or rad];
- RT tick and non-RT snapshot time [ms] and the snapshot age [ticks].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot as uplot

from server.studio_config import StudioConfig

WINDOW_S = 8.0  # [s] rolling window
SAMPLE_S = 0.02  # [s] one plotted sample per 20 ms of sim time
_PALETTE = ("#e53935", "#1e88e5", "#43a047", "#fb8c00", "#8e24aa", "#00acc1", "#6d4c41", "#3949ab")

Series = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Line:
    """One series: label, a function of the record array (n,) → (n,), colour, dashed (a bound)."""

    label: str
    values: Series
    colour: str
    dashed: bool = False


@dataclass(frozen=True)
class PlotSpec:
    title: str
    lines: tuple[Line, ...]


class History:
    """The last :data:`WINDOW_S` of states, one per :data:`SAMPLE_S`, in a preallocated ring."""

    def __init__(self, dtype: np.dtype) -> None:
        self.capacity = int(WINDOW_S / SAMPLE_S) + 1
        self._ring = np.zeros(self.capacity, dtype=dtype)
        self._n = 0  # records written in total
        self._last_t = -np.inf

    def clear(self) -> None:
        self._n, self._last_t = 0, -np.inf

    def extend(self, records: np.ndarray) -> None:
        """Append every record at least :data:`SAMPLE_S` after the last kept one."""
        for record in records:
            t = float(record["t"])
            if t < self._last_t:  # time went back (reset): start again
                self.clear()
            if t - self._last_t >= SAMPLE_S:
                self._ring[self._n % self.capacity] = record
                self._n += 1
                self._last_t = t

    def ordered(self) -> np.ndarray:
        """The kept records, oldest first (a copy)."""
        if self._n <= self.capacity:
            return self._ring[: self._n].copy()
        start = self._n % self.capacity
        return np.concatenate([self._ring[start:], self._ring[:start]])


def _field(name: str, index: int | None = None, scale: float = 1.0) -> Series:
    if index is None:
        return lambda r: scale * r[name]
    return lambda r: scale * r[name][:, index]


def _const(value: float) -> Series:
    return lambda r: np.full(len(r), value)


def _norm(name: str) -> Series:
    return lambda r: np.linalg.norm(r[name].reshape(len(r), -1), axis=1)


def _amendment(task: str) -> Series:
    return lambda r: np.linalg.norm(
        (r[f"task.{task}.opt"] - r[f"task.{task}.ref"]).reshape(len(r), -1), axis=1
    )


def _friction(contact: str) -> Series:
    def use(r: np.ndarray) -> np.ndarray:
        w = r[f"contact.{contact}.wrench_meas"]
        return np.hypot(w[:, 0], w[:, 1]) / np.abs(w[:, 2])

    return use


def default_joints(config: StudioConfig) -> tuple[str, ...]:
    """The left knee (a joint whose name has "knee" and starts with "l"), else the first joint."""
    knees = [j for j in config.joint_names if "knee" in j.lower()]
    left = [j for j in knees if j.lower().startswith("l")]
    return tuple((left or knees or list(config.joint_names[:1]))[:1])


def plot_specs(config: StudioConfig, joints: Sequence[str]) -> list[PlotSpec]:
    """The plot table of one config (one entry per plot)."""
    colour = lambda i: _PALETTE[i % len(_PALETTE)]  # noqa: E731
    specs: list[PlotSpec] = []
    for c in config.contacts:
        for axis, bounds in ((0, c.cop_x), (1, c.cop_y)):
            name = "xy"[axis]
            specs.append(
                PlotSpec(
                    f"CoP {name} {c.name} [mm]",
                    (
                        Line("measured", _field(f"contact.{c.name}.cop_meas", axis, scale=1e3), colour(0)),
                        Line("predicted", _field(f"contact.{c.name}.cop_pred", axis, scale=1e3), colour(1)),
                        Line("lower", _const(1e3 * bounds[0]), "#555555", dashed=True),
                        Line("upper", _const(1e3 * bounds[1]), "#555555", dashed=True),
                    ),
                )
            )
    fz = [
        Line(c.name, _field(f"contact.{c.name}.wrench_meas", 2), colour(i))
        for i, c in enumerate(config.contacts)
    ]
    for eps in sorted({c.eps for c in config.contacts}):
        fz.append(Line(f"ε = {eps:g} N", _const(eps), "#555555", dashed=True))
    specs.append(PlotSpec("f_z per contact [N] (f_z ≤ ε)", tuple(fz)))
    friction = [Line(c.name, _friction(c.name), colour(i)) for i, c in enumerate(config.contacts)]
    friction += [
        Line(f"μ {c.name}", _const(c.mu), colour(i), dashed=True) for i, c in enumerate(config.contacts)
    ]
    specs.append(PlotSpec("friction use √(f_x²+f_y²)/|f_z| vs μ", tuple(friction)))
    torque: list[Line] = []
    for i, joint in enumerate(joints):
        k = config.joint_names.index(joint)
        limit = float(config.torque_limits[k])
        torque += [
            Line(joint, _field("tau", k), colour(i)),
            Line(f"+limit {joint}", _const(limit), colour(i), dashed=True),
            Line(f"−limit {joint}", _const(-limit), colour(i), dashed=True),
        ]
    specs.append(PlotSpec("joint torque [N·m] vs limits", tuple(torque)))
    tasks = config.tasks
    specs.append(
        PlotSpec(
            "‖ẍ_opt − ẍ*‖ per task (Fig. 9)",
            tuple(Line(t.name, _amendment(t.name), colour(i)) for i, t in enumerate(tasks)),
        )
    )
    specs.append(
        PlotSpec(
            "task error ‖x_d − x‖ [m, rad]",
            tuple(Line(t.name, _norm(f"task.{t.name}.error"), colour(i)) for i, t in enumerate(tasks)),
        )
    )
    specs.append(
        PlotSpec(
            "timing: RT / non-RT [ms], snapshot age [ticks]",
            (
                Line("RT tick", _field("rt_ms"), colour(0)),
                Line("non-RT snapshot", _field("nonrt_ms"), colour(1)),
                Line("snapshot age", _field("age_ticks"), colour(2)),
            ),
        )
    )
    return specs


def finite_columns(x: np.ndarray, ys: Sequence[np.ndarray]) -> tuple[np.ndarray, ...]:
    """(x, *ys) restricted to the samples where x and every y are finite."""
    ok = np.isfinite(x)
    for y in ys:
        ok &= np.isfinite(y)
    return (x[ok], *(np.asarray(y, dtype=np.float64)[ok] for y in ys))


def _series(line: Line) -> uplot.Series:
    series = uplot.Series(label=line.label, stroke=line.colour, width=1.5)
    if line.dashed:
        series["dash"] = (6.0, 4.0)
        series["width"] = 1.0
    return series


class Plots:
    """The uPlot widgets of one config; :meth:`update` redraws them from a :class:`History`."""

    def __init__(self, server: viser.ViserServer, config: StudioConfig) -> None:
        self.server = server
        self.config = config
        self.history = History(config.dtype)
        self._folder = server.gui.add_folder("Plots")
        self._joints = default_joints(config)
        with self._folder:
            self.joint = server.gui.add_dropdown(
                "torque joint", config.joint_names, initial_value=self._joints[0]
            )
        self._handles: list[tuple[PlotSpec, viser.GuiUplotHandle]] = []
        self._build()

        @self.joint.on_update
        async def _(event: viser.GuiEvent) -> None:
            self._joints = (str(event.target.value),)
            self._dirty = True

        self._dirty = False

    def _build(self) -> None:
        for _, handle in self._handles:
            handle.remove()
        self._handles = []
        with self._folder:
            for spec in plot_specs(self.config, self._joints):
                empty = tuple(np.zeros(0) for _ in range(len(spec.lines) + 1))
                series = (uplot.Series(label="t [s]"), *(_series(line) for line in spec.lines))
                handle = self.server.gui.add_uplot(
                    data=empty,
                    series=series,
                    title=spec.title,
                    scales={"x": uplot.Scale(time=False, auto=True)},
                    legend=uplot.Legend(show=True, live=False),
                    aspect=2.0,
                )
                self._handles.append((spec, handle))

    def update(self) -> None:
        """Redraw every plot from the history (call on the render loop)."""
        if self._dirty:
            self._dirty = False
            self._build()
        records = self.history.ordered()
        if len(records) == 0:
            return
        t = np.asarray(records["t"], dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            for spec, handle in self._handles:
                ys = [np.asarray(line.values(records), dtype=np.float64) for line in spec.lines]
                handle.data = finite_columns(t, ys)

    def remove(self) -> None:
        self._folder.remove()
        self._handles = []
