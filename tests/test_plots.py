"""The studio's live plots: the data each uPlot widget receives, against values computed here from the
state records themselves (a real viser server, no browser)."""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np
import pytest
import viser

from controller.bus.zenoh_config import free_port
from controller.robot.sim import Sim
from controller.scenarios.assembly import Assembly
from server.plots import SAMPLE_S, WINDOW_S, Columns, Plots, plot_specs
from server.studio_config import StudioConfig, parse_config
from tests.conftest import reply_of


@pytest.fixture(scope="module")
def config(assembled: tuple[Assembly, Sim]) -> StudioConfig:
    return parse_config(json.dumps(reply_of(*assembled)[0]))


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield srv
    srv.stop()


def _records(config: StudioConfig, n: int, seed: int) -> np.ndarray:
    """n records 1 ms apart with random plotted fields; some CoPs NaN (a contact not pressing)."""
    rng = np.random.default_rng(seed)
    r = np.zeros(n, dtype=config.dtype)
    r["t"] = 3.0 + 1e-3 * np.arange(n)
    for name in r.dtype.names or ():
        if r.dtype[name].base.kind == "f" and name not in ("t", "stamp"):
            r[name] = rng.normal(size=r[name].shape)
    for c in config.contacts:
        w = r[f"contact.{c.name}.wrench_meas"]
        w[:, 2] = -rng.uniform(5.0, 400.0, size=n)
        r[f"contact.{c.name}.cop_meas"][:, 0] = -w[:, 4] / w[:, 2]
        r[f"contact.{c.name}.cop_meas"][:, 1] = w[:, 3] / w[:, 2]
    first = config.contacts[0].name
    r[f"contact.{first}.cop_meas"][::7] = np.nan  # not pressing on every 7th record
    r["nonrt_ms"][1::3] = np.nan  # no new snapshot on those ticks
    return r


def _kept(records: np.ndarray) -> np.ndarray:
    """The records a plot keeps: the first, then each one at least SAMPLE_S after the last kept one."""
    keep, last = [], -np.inf
    for i, t in enumerate(records["t"]):
        if t - last >= SAMPLE_S:
            keep.append(i)
            last = t
    return records[keep]


def _expected(config: StudioConfig, kept: np.ndarray) -> dict[str, list[np.ndarray]]:
    """Per plot title: the series (t first) as the plot should show them, before NaN filtering."""
    out: dict[str, list[np.ndarray]] = {}
    t = kept["t"]
    for c in config.contacts:
        for axis, bounds in ((0, c.cop_x), (1, c.cop_y)):
            out[f"CoP {'xy'[axis]} {c.name} [mm]"] = [
                t,
                1e3 * kept[f"contact.{c.name}.cop_meas"][:, axis],
                1e3 * kept[f"contact.{c.name}.cop_pred"][:, axis],
                np.full(len(t), 1e3 * bounds[0]),
                np.full(len(t), 1e3 * bounds[1]),
            ]
    fz = [kept[f"contact.{c.name}.wrench_meas"][:, 2] for c in config.contacts]
    eps = [np.full(len(t), e) for e in sorted({c.eps for c in config.contacts})]
    out["f_z per contact [N] (f_z ≤ ε)"] = [t, *fz, *eps]
    use = []
    for c in config.contacts:
        w = kept[f"contact.{c.name}.wrench_meas"]
        use.append(np.sqrt(w[:, 0] ** 2 + w[:, 1] ** 2) / np.abs(w[:, 2]))
    out["friction use √(f_x²+f_y²)/|f_z| vs μ"] = [t, *use, *(np.full(len(t), c.mu) for c in config.contacts)]
    k = next(i for i, j in enumerate(config.joint_names) if "knee" in j.lower() and j.lower().startswith("l"))
    limit = float(config.torque_limits[k])
    out["joint torque [N·m] vs limits"] = [
        t,
        kept["tau"][:, k],
        np.full(len(t), limit),
        np.full(len(t), -limit),
    ]
    amend, error = [t], [t]
    for task in config.tasks:
        d = kept[f"task.{task.name}.opt"] - kept[f"task.{task.name}.ref"]
        amend.append(np.sqrt((d.reshape(len(t), -1) ** 2).sum(axis=1)))
        e = kept[f"task.{task.name}.error"]
        error.append(np.sqrt((e.reshape(len(t), -1) ** 2).sum(axis=1)))
    out["‖ẍ_opt − ẍ*‖ per task (Fig. 9)"] = amend
    out["task error ‖x_d − x‖ [m, rad]"] = error
    out["timing: RT / non-RT [ms], snapshot age [ticks]"] = [
        t,
        kept["rt_ms"],
        kept["nonrt_ms"],
        kept["age_ticks"].astype(np.float64),
    ]
    return out


def _check(plots: Plots, config: StudioConfig, kept: np.ndarray) -> None:
    expected = _expected(config, kept)
    shown = {handle.title: handle.data for _, handle in plots._handles}
    assert set(shown) == set(expected)
    for title, columns in expected.items():
        ok = np.all(np.isfinite(np.vstack(columns)), axis=0)  # a sample is drawn when all its series are
        data = shown[title]
        assert len(data) == len(columns), title
        for got, want in zip(data, columns, strict=True):
            np.testing.assert_allclose(got, want[ok], rtol=1e-12, atol=1e-12, err_msg=title)


def test_each_plot_shows_its_series_of_the_kept_samples(
    config: StudioConfig, server: viser.ViserServer
) -> None:
    plots = Plots(server, config)
    try:
        records = _records(config, 3000, seed=1)  # 3 s: fewer than a window
        for chunk in np.array_split(records, 37):  # as the render loop receives them, a few at a time
            plots.history.extend(chunk)
        plots.update()
        kept = _kept(records)
        assert 140 <= len(kept) <= 150  # one sample per SAMPLE_S (20 ms) of the 3 s
        _check(plots, config, kept)
        first = config.contacts[0].name
        cop_x = next(h for _, h in plots._handles if h.title == f"CoP x {first} [mm]")
        nan = np.isnan(kept[f"contact.{first}.cop_meas"][:, 0])
        assert nan.sum() > 0 and len(cop_x.data[0]) == len(kept) - nan.sum()  # those samples skipped
    finally:
        plots.remove()


def test_the_window_rolls_and_a_reset_starts_it_again(
    config: StudioConfig, server: viser.ViserServer
) -> None:
    plots = Plots(server, config)
    try:
        n = int(1.5 * WINDOW_S * 1000)
        records = _records(config, n, seed=2)
        for chunk in np.array_split(records, 200):
            plots.history.extend(chunk)
            plots.update()
        kept = _kept(records)[-plots.history.capacity :]
        _check(plots, config, kept)
        again = _records(config, 500, seed=3)  # time goes back: the controller was reset
        again["t"] -= 2.5
        plots.history.extend(again)
        plots.update()
        _check(plots, config, _kept(again))
    finally:
        plots.remove()


def test_a_layout_without_aligned_floats_gives_the_same_columns(config: StudioConfig) -> None:
    """A client's layout need not align its floats: such sources are read by name, with the same values."""
    sources = [ln.source for spec in plot_specs(config, config.joint_names) for ln in spec.lines]
    records = _records(config, 200, seed=4)
    names = records.dtype.names or ()
    packed_dtype = np.dtype([("pad", "u1")] + [(n, records.dtype[n]) for n in names], align=False)
    packed = np.zeros(len(records), dtype=packed_dtype)
    for n in names:
        packed[n] = records[n]
    aligned, unaligned = Columns(config.dtype, sources), Columns(packed_dtype, sources)
    offsets = [packed_dtype.fields[n][1] for n in names if packed_dtype[n].base == np.float64]  # type: ignore[index]
    assert all(o % 8 for o in offsets)  # every float field of this layout is off an 8-byte boundary
    want, got = aligned.evaluate(records), unaligned.evaluate(packed)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13, equal_nan=True)
