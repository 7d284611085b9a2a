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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from server.studio_config import StudioConfig

WINDOW_S = 8.0  # [s] rolling window
SAMPLE_S = 0.02  # [s] one plotted sample per 20 ms of sim time
_PALETTE = ("#e53935", "#1e88e5", "#43a047", "#fb8c00", "#8e24aa", "#00acc1", "#6d4c41", "#3949ab")


@dataclass(frozen=True)
class Field:
    """A record field, or one entry of an array field, times ``scale``."""

    name: str
    index: int | None = None
    scale: float = 1.0


@dataclass(frozen=True)
class Const:
    """A constant (a bound), drawn dashed."""

    value: float


@dataclass(frozen=True)
class Norm:
    """‖r[name] − r[minus]‖ (or ‖r[name]‖) per record."""

    name: str
    minus: str | None = None


@dataclass(frozen=True)
class FrictionUse:
    """√(f_x² + f_y²) / |f_z| of a contact wrench field (f, m)."""

    wrench: str


Source = Field | Const | Norm | FrictionUse


@dataclass(frozen=True)
class Line:
    """One series: label, where its values come from, colour, dashed (a bound)."""

    label: str
    source: Source
    colour: str
    dashed: bool = False


@dataclass(frozen=True)
class PlotSpec:
    title: str
    lines: tuple[Line, ...]


class Columns:
    """Every non-constant source of the plot table, evaluated over a batch of records at once.

    The fields the sources read are cast, with one structured ``astype``, into a float64 record of their own
    (so any client layout works: int fields such as the snapshot age, unaligned offsets); read as float64
    words, one gather then takes every plain field entry (times its scale), one gather and
    ``np.add.reduceat`` each kind of norm, one gather the friction uses — a dozen numpy calls per batch
    whatever the number of series.
    """

    def __init__(self, dtype: np.dtype, sources: Sequence[Source]) -> None:
        self.column: dict[Source, int] = {}
        for source in sources:
            if not isinstance(source, Const) and source not in self.column:
                self.column[source] = len(self.column)
        self.width = len(self.column)
        names = list(dict.fromkeys(n for source in self.column for n in _fields_of(source)))
        fields: Mapping[str, Any] = dtype.fields or {}
        missing = [n for n in names if n not in fields]
        if missing:
            raise ValueError(f"plot fields not in the state layout: {', '.join(missing)}")
        self._names = names
        self._floats = np.dtype([(n, np.float64, fields[n][0].shape) for n in names])
        plain: tuple[list[int], list[int], list[float]] = ([], [], [])  # columns, words, scales
        norms: dict[bool, tuple[list[int], list[int], list[int], list[int]]] = {
            False: ([], [], [], []),  # ‖r[name]‖: columns, words of name, -, first word of each norm
            True: ([], [], [], []),  # ‖r[name] − r[minus]‖: columns, words of name, words of minus, firsts
        }
        friction: tuple[list[int], list[int]] = ([], [])  # columns, words of (f_x, f_y, f_z)
        for source, col in self.column.items():
            if isinstance(source, Field):
                plain[0].append(col)
                plain[1].append(self._words(source.name)[0 if source.index is None else source.index])
                plain[2].append(source.scale)
            elif isinstance(source, Norm):
                group = norms[source.minus is not None]
                group[0].append(col)
                group[3].append(len(group[1]))
                group[1].extend(self._words(source.name))
                group[2].extend(self._words(source.minus) if source.minus is not None else [])
            elif isinstance(source, FrictionUse):
                friction[0].append(col)
                friction[1].extend(self._words(source.wrench)[:3])
        self._plain = (np.asarray(plain[0], np.intp), np.asarray(plain[1], np.intp), np.asarray(plain[2]))
        self._norms = [tuple(np.asarray(v, np.intp) for v in g) for g in norms.values() if g[0]]
        self._friction = (np.asarray(friction[0], np.intp), np.asarray(friction[1], np.intp))

    def _words(self, name: str) -> list[int]:
        """Word indices of a field in the float64 record."""
        sub, offset = self._floats.fields[name][:2]  # type: ignore[index]
        return list(range(offset // 8, offset // 8 + (int(np.prod(sub.shape)) if sub.shape else 1)))

    def evaluate(self, batch: np.ndarray) -> np.ndarray:
        """(len(batch), width) values of every column."""
        b = len(batch)
        out = np.empty((b, self.width))
        if b == 0:
            return out
        words = batch[self._names].astype(self._floats).view(np.float64).reshape(b, -1)
        cols, idx, scale = self._plain
        if cols.size:
            out[:, cols] = words[:, idx] * scale
        with np.errstate(divide="ignore", invalid="ignore"):
            for cols_n, a, minus, firsts in self._norms:
                d = words[:, a]
                if minus.size:
                    d -= words[:, minus]
                out[:, cols_n] = np.sqrt(np.add.reduceat(d * d, firsts, axis=1))
            cols_f, idx_f = self._friction
            if cols_f.size:
                w = words[:, idx_f].reshape(b, -1, 3)
                out[:, cols_f] = np.hypot(w[..., 0], w[..., 1]) / np.abs(w[..., 2])
        return out


def _fields_of(source: Source) -> tuple[str, ...]:
    if isinstance(source, Field):
        return (source.name,)
    if isinstance(source, Norm):
        return (source.name,) if source.minus is None else (source.name, source.minus)
    if isinstance(source, FrictionUse):
        return (source.wrench,)
    return ()


class History:
    """The last :data:`WINDOW_S` of states, one per :data:`SAMPLE_S`: their times and column values, in a
    preallocated ring (the columns of :class:`Columns`, computed once per kept record)."""

    def __init__(self, columns: Columns) -> None:
        self.columns = columns
        self.capacity = int(WINDOW_S / SAMPLE_S) + 1
        self._t = np.zeros(self.capacity)
        self._values = np.zeros((self.capacity, columns.width))
        self._n = 0  # records kept in total
        self._last_t = -np.inf
        self.version = 0  # changes whenever the kept samples do

    def clear(self) -> None:
        self._n, self._last_t = 0, -np.inf
        self.version += 1

    def extend(self, records: np.ndarray) -> None:
        """Keep every record at least :data:`SAMPLE_S` after the last kept one; a time that goes back (a
        reset) starts the window again."""
        keep: list[int] = []
        last = self._last_t
        for i, t in enumerate(np.asarray(records["t"], dtype=np.float64).tolist()):
            if t < last:  # time went back: drop what was kept, this batch's earlier samples included
                self.clear()
                keep, last = [], -np.inf
            if t - last >= SAMPLE_S:
                keep.append(i)
                last = t
        self._last_t = last
        if not keep:
            return
        batch = records[keep]
        rows = (self._n + np.arange(len(keep))) % self.capacity
        self._t[rows] = batch["t"]
        self._values[rows] = self.columns.evaluate(batch)
        self._n += len(keep)
        self.version += 1

    def ordered(self) -> tuple[np.ndarray, np.ndarray]:
        """(times (n,), values (n, width)) of the kept records, oldest first."""
        if self._n <= self.capacity:
            return self._t[: self._n], self._values[: self._n]
        start = self._n % self.capacity
        order = np.r_[start : self.capacity, 0:start]
        return self._t[order], self._values[order]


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
                        Line("measured", Field(f"contact.{c.name}.cop_meas", axis, 1e3), colour(0)),
                        Line("predicted", Field(f"contact.{c.name}.cop_pred", axis, 1e3), colour(1)),
                        Line("lower", Const(1e3 * bounds[0]), "#555555", dashed=True),
                        Line("upper", Const(1e3 * bounds[1]), "#555555", dashed=True),
                    ),
                )
            )
    fz = [
        Line(c.name, Field(f"contact.{c.name}.wrench_meas", 2), colour(i))
        for i, c in enumerate(config.contacts)
    ]
    for eps in sorted({c.eps for c in config.contacts}):
        fz.append(Line(f"ε = {eps:g} N", Const(eps), "#555555", dashed=True))
    specs.append(PlotSpec("f_z per contact [N] (f_z ≤ ε)", tuple(fz)))
    friction = [
        Line(c.name, FrictionUse(f"contact.{c.name}.wrench_meas"), colour(i))
        for i, c in enumerate(config.contacts)
    ]
    friction += [
        Line(f"μ {c.name}", Const(c.mu), colour(i), dashed=True) for i, c in enumerate(config.contacts)
    ]
    specs.append(PlotSpec("friction use √(f_x²+f_y²)/|f_z| vs μ", tuple(friction)))
    torque: list[Line] = []
    for i, joint in enumerate(joints):
        k = config.joint_names.index(joint)
        limit = float(config.torque_limits[k])
        torque += [
            Line(joint, Field("tau", k), colour(i)),
            Line(f"+limit {joint}", Const(limit), colour(i), dashed=True),
            Line(f"−limit {joint}", Const(-limit), colour(i), dashed=True),
        ]
    specs.append(PlotSpec("joint torque [N·m] vs limits", tuple(torque)))
    tasks = config.tasks
    specs.append(
        PlotSpec(
            "‖ẍ_opt − ẍ*‖ per task (Fig. 9)",
            tuple(
                Line(t.name, Norm(f"task.{t.name}.opt", f"task.{t.name}.ref"), colour(i))
                for i, t in enumerate(tasks)
            ),
        )
    )
    specs.append(
        PlotSpec(
            "task error ‖x_d − x‖ [m, rad]",
            tuple(Line(t.name, Norm(f"task.{t.name}.error"), colour(i)) for i, t in enumerate(tasks)),
        )
    )
    specs.append(
        PlotSpec(
            "timing: RT / non-RT [ms], snapshot age [ticks]",
            (
                Line("RT tick", Field("rt_ms"), colour(0)),
                Line("non-RT snapshot", Field("nonrt_ms"), colour(1)),
                Line("snapshot age", Field("age_ticks"), colour(2)),
            ),
        )
    )
    return specs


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
        # every joint's torque is a column, so that choosing another joint needs no new history
        every = plot_specs(config, config.joint_names)
        self.history = History(Columns(config.dtype, [ln.source for spec in every for ln in spec.lines]))
        self._folder = server.gui.add_folder("Plots")
        self._joints = default_joints(config)
        with self._folder:
            self.joint = server.gui.add_dropdown(
                "torque joint", config.joint_names, initial_value=self._joints[0]
            )
        self._handles: list[tuple[PlotSpec, viser.GuiUplotHandle]] = []
        self._plan: list[tuple[np.ndarray, list[int | float]]] = []  # per plot: its columns, its lines
        self._build()

        @self.joint.on_update
        async def _(event: viser.GuiEvent) -> None:
            self._joints = (str(event.target.value),)
            self._dirty = True

        self._dirty = False

    def _build(self) -> None:
        for _, handle in self._handles:
            handle.remove()
        self._handles, self._plan = [], []
        self._drawn = -1  # history version the widgets show
        column = self.history.columns.column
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
                cols: list[int] = []
                lines: list[int | float] = []  # an int: that column of the plot's block; a float: a constant
                for ln in spec.lines:
                    if isinstance(ln.source, Const):
                        lines.append(float(ln.source.value))
                    else:
                        lines.append(len(cols))
                        cols.append(column[ln.source])
                self._plan.append((np.asarray(cols, np.intp), lines))

    def update(self) -> None:
        """Redraw every plot from the history (call on the render loop): per plot one gather of its
        columns, the samples where any of them is not finite dropped."""
        if self._dirty:
            self._dirty = False
            self._build()
        if self.history.version == self._drawn:  # nothing new (paused): the widgets already show it
            return
        self._drawn = self.history.version
        t, values = self.history.ordered()
        if len(t) == 0:
            return
        finite = np.isfinite(values)
        for (_, handle), (cols, lines) in zip(self._handles, self._plan, strict=True):
            ok = finite[:, cols].all(axis=1)
            block = values[ok][:, cols].T if not ok.all() else values[:, cols].T
            tt = t[ok]
            handle.data = (tt, *(block[k] if isinstance(k, int) else np.full(len(tt), k) for k in lines))

    def remove(self) -> None:
        self._folder.remove()
        self._handles = []
        self._plan = []
