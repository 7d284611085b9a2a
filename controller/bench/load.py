"""``wbc-studio load-bench``: scenario #1's CoM move on a loaded machine, against its lock-step run.

A simulated robot has no reason to fall because the computer is slow (issue 15). This module loads the
machine with busy-looping processes of its own (nice 0, each ending by itself after a bound and killed by
pid when the run ends), runs ``wbc-studio controller`` as a user starts it (its own process and session,
default settings unless told otherwise) standing for ``stand_s`` of wall time, then scenario #1's CoM move
(±25 mm along x in 2 s, started by ``control start_scenario``: :func:`com_move_scenario`), and reads every
state sample over Zenoh. The same scenario runs lock-step in this process as the reference
(``headless.run``: the snapshot of every state computed before its step).

Figures of a run (:func:`live_figures`, :func:`lockstep_figures`):

- ``violations``: per contact, by how much the *measured* wrenches passed each bound of eq. 15 (f_z [N],
  friction ratio [-], CoP x/y [m]; ``summary.contact_figures``) — the live run's wrenches as its state
  record carries them (refreshed every 10 ms of sim time), the lock-step run's at every tick; the live run's
  also split into ``violations_standing`` (before ``start_scenario``) and ``violations_moving`` (after);
- ``com_error_mm``: mean and max ‖x_d − x‖ of the CoM task over the move and the second after it [mm];
- live only: fall and divergence events, the real-time factor (the state's ``rtf`` of each status window,
  and sim time over wall time measured here from the samples), the slowdown causes, the snapshot age, QP
  failures on the sampled ticks, the controller's status lines that said "slowed to", how busy the machine
  was before the run (other programs) and during it, the controller's exit code.

:func:`passed_beyond` lists each bound the live run passed further than the lock-step run did.
"""

from __future__ import annotations

import datetime
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from controller.bus.client import fetch_config
from controller.bus.zenoh_config import free_endpoint, open_client
from controller.errors import WbcError
from controller.runtime import headless
from controller.runtime.machine import LoadMeter, machine_info
from controller.runtime.sigterm import popen_holding_sigterm
from controller.runtime.slowdown import CAUSES
from controller.runtime.summary import contact_figures
from controller.scenarios.locations import config_dir
from controller.wbc.contacts import PlaneContact

MOVE_START_S = 1.0  # [s] after start_scenario: the CoM move begins (scenario #1: at 10 s)
MOVE_END_S = 3.0  # [s] ... and ends (2 s long, as in scenario #1)
RUN_S = MOVE_END_S + 1.0  # [s] the run ends 1 s after the move
START_TIMEOUT_S = 120.0  # [s] the controller builds its model and spawns its worker (slow when loaded)
STATUS_WINDOW_S = 1.0  # [s] of sim time: the controller's status window (LoopOptions.status_every ticks)
BEFORE_S = 2.0  # [s] the machine's load is measured this long before each run
MOVE_TIMEOUT_S = 120.0  # [s] wall time allowed for the move's RUN_S of sim time
BUSY_LOOP = "import time\nend = time.monotonic() + {seconds:.1f}\nwhile time.monotonic() < end:\n    pass\n"


def _once(text: str, old: str, new: str) -> str:
    if text.count(old) != 1:
        raise WbcError(f"scenario paper-1 changed: expected {old!r} once in it")
    return text.replace(old, new)


def com_move_scenario(directory: Path) -> Path:
    """Scenario #1 with only its CoM move, started :data:`MOVE_START_S` after the motions start (the shipped
    scenario starts it at 10 s and moves the right hand after it), lasting :data:`RUN_S`; written into
    ``directory``."""
    text = (config_dir() / "scenarios" / "paper-1.toml").read_text(encoding="utf-8")
    head, motions = text.split("# ---- motions", 1)
    head = _once(head, "duration = 20.0 ", f"duration = {RUN_S} ")
    head = _once(head, "window = [9.0, 19.0]", f"window = [{MOVE_START_S}, {RUN_S}]")
    com = "[[motions]]" + motions.split("[[motions]]")[1]
    if 'task = "com"' not in com:
        raise WbcError("scenario paper-1 changed: its first motion is no longer the CoM move")
    com = _once(com, "start = 10.0 ", f"start = {MOVE_START_S} ")
    path = directory / "paper-1-com-move.toml"
    path.write_text(head + "# ---- motions: scenario #1's CoM move only\n\n" + com, encoding="utf-8")
    return path


@contextmanager
def busy_loops(n: int, seconds: float) -> Iterator[list[int]]:
    """``n`` processes each busy-looping on a CPU for at most ``seconds`` [s] at nice 0; their pids. Each is
    killed by its pid on the way out."""
    procs: list[subprocess.Popen[bytes]] = []
    try:
        for _ in range(n):
            p = subprocess.Popen([sys.executable, "-c", BUSY_LOOP.format(seconds=seconds)])
            procs.append(p)
            try:
                os.setpriority(os.PRIO_PROCESS, p.pid, 0)
            except PermissionError:  # not allowed below this process's own nice value: it keeps that one
                pass
        yield [p.pid for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
            p.wait()


def lockstep_figures(scenario: Path) -> tuple[dict[str, Any], tuple[PlaneContact, ...]]:
    """The reference: ``scenario`` lock-step (a snapshot every tick), its figures and its contacts."""
    result = headless.run(headless.RunOptions(scenario=str(scenario)))
    s, arrays = result.summary, result.recorder.arrays()
    t = arrays["t"]
    error = arrays["err_pos/com"][(t >= MOVE_START_S) & (t <= RUN_S)]
    figures = {
        "fell": s["fell"],
        "violations": {name: c["violations"] for name, c in s["contacts"].items()},
        "com_error_mm": {"mean": 1e3 * float(error.mean()), "max": 1e3 * float(error.max())},
        "qp_failures": s["qp"]["failures"],
    }
    return figures, tuple(result.assembly.contacts)


def passed_beyond(live: dict[str, Any], lockstep: dict[str, Any]) -> list[str]:
    """Each measured bound the live run passed further than the lock-step run, in words ([] if none)."""
    out = []
    for contact, quantities in live["violations"].items():
        for quantity, value in quantities.items():
            reference = lockstep["violations"][contact][quantity]
            if value > reference:
                out.append(f"{contact} {quantity}: passed by {value:.3g}, lock-step by {reference:.3g}")
    return out


def _stop(process: subprocess.Popen[bytes]) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            return process.wait(30.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return int(process.returncode)


class _Listener:
    """A client of the controller at ``endpoint`` keeping every state sample and event it receives."""

    def __init__(self, endpoint: str) -> None:
        self.session = open_client(endpoint, START_TIMEOUT_S)
        self.ctl = fetch_config(self.session, None, START_TIMEOUT_S)
        self._states = self.session.declare_subscriber(
            self.ctl.keys.state, zenoh.handlers.FifoChannel(1 << 15)
        )
        self._events = self.session.declare_subscriber(self.ctl.keys.events, zenoh.handlers.FifoChannel(1024))
        self.payloads: list[bytes] = []
        self.events: list[dict[str, Any]] = []

    def drain(self) -> None:
        """Keep what arrived, then sleep 5 ms."""
        while (sample := self._states.try_recv()) is not None:
            self.payloads.append(sample.payload.to_bytes())
        while (event := self._events.try_recv()) is not None:
            self.events.append(json.loads(event.payload.to_bytes()))
        time.sleep(0.005)

    def newest(self) -> np.void | None:
        return np.frombuffer(self.payloads[-1], dtype=self.ctl.dtype)[0] if self.payloads else None

    def control(self, action: str) -> None:
        body = json.dumps({"action": action, "id": f"load-{action}"})
        self.session.put(
            self.ctl.keys.command("control"), body, congestion_control=zenoh.CongestionControl.BLOCK
        )

    def close(self) -> None:
        self._states.undeclare()
        self._events.undeclare()
        self.session.close()


def live_figures(
    scenario: Path,
    contacts: Sequence[PlaneContact],
    stand_s: float,
    busy: int,
    extra: Sequence[str],
    log: Path,
    say: Callable[[str], None] = lambda _: None,
) -> dict[str, Any]:
    """Run ``wbc-studio controller --scenario SCENARIO EXTRA…`` with ``busy`` busy loops beside it: stand
    ``stand_s`` [s] of wall time, then the CoM move; its figures (the module docstring). The controller's
    output goes to ``log``."""
    before = LoadMeter()  # what other programs take of the machine before this run starts
    before.start()
    time.sleep(BEFORE_S)
    before.stop()
    endpoint = free_endpoint()
    command = [sys.executable, "-m", "controller.cli", "controller", "--listen", endpoint]
    command += ["--scenario", str(scenario), *extra]
    with open(log, "wb") as out:
        process = popen_holding_sigterm(command, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    meter = LoadMeter()
    t0 = None  # [s] sim time of the first sample with the scenario's motions running
    try:
        listener = _Listener(endpoint)
        try:
            with busy_loops(busy, stand_s + MOVE_TIMEOUT_S) as pids:
                nice = [os.getpriority(os.PRIO_PROCESS, pid) for pid in pids]
                meter.start()
                loaded_at = time.time()  # [s] UNIX epoch, the clock of the records' stamp
                say(f"standing {stand_s:g} s beside {busy} busy loops")
                while time.time() < loaded_at + stand_s:
                    listener.drain()
                listener.control("start_scenario")
                say("CoM move")
                end = time.monotonic() + MOVE_TIMEOUT_S
                while time.monotonic() < end:
                    listener.drain()
                    last = listener.newest()
                    if t0 is None and last is not None and last["scenario_running"]:
                        t0 = float(last["t"])
                    if t0 is not None and last is not None and float(last["t"]) >= t0 + RUN_S:
                        break
                meter.stop()
                wall = time.time() - loaded_at
        finally:
            listener.close()
    finally:
        code = _stop(process)
    runtime, events = listener.ctl.config["runtime"], listener.events
    records = np.frombuffer(b"".join(listener.payloads), dtype=listener.ctl.dtype)
    figures = _record_figures(records, contacts, loaded_at, t0)
    lines = log.read_text(encoding="utf-8", errors="replace").splitlines()
    slowed = [line for line in lines if "slowed to" in line]
    figures.update(
        {
            "deadline": str(runtime["deadline"]),
            "max_snapshot_age": int(runtime["max_snapshot_age"]),
            "extra_arguments": list(extra),
            "stand_s": stand_s,
            "busy_loops": busy,
            "busy_nice": nice,
            "wall_s": wall,
            "finished": t0 is not None and float(records["t"][-1]) >= t0 + RUN_S,
            "events": {
                k: sum(e.get("kind") == k for e in events) for k in ("fell", "sim_diverged", "qp_failure")
            },
            "fall_messages": [str(e.get("message")) for e in events if e.get("kind") == "fell"],
            "status_lines": sum(line.startswith("t=") for line in lines),
            "status_lines_slowed": len(slowed),
            "last_slowed_line": slowed[-1].split("— ", 1)[-1] if slowed else "",
            "machine_busy_cores_before": before.busy_cores,  # [cores] over BEFORE_S, before the run
            "machine_busy_cores": meter.busy_cores,  # [cores] during the run
            "exit_code": code,
        }
    )
    return figures


def _record_figures(
    records: np.ndarray, contacts: Sequence[PlaneContact], loaded_at: float, t0: float | None
) -> dict[str, Any]:
    """The figures read from the state samples (the module docstring)."""
    if not len(records):
        raise WbcError("the controller published no state")
    t = records["t"]
    # the samples that report a status window run wholly under load: from the second window boundary on
    t_loaded = float(t[min(int(np.searchsorted(records["stamp"], loaded_at)), len(t) - 1)])  # [s] sim time
    loaded = records[t >= t_loaded + 2 * STATUS_WINDOW_S]
    if len(loaded) < 2:
        raise WbcError(f"the run under load was too short: {len(loaded)} samples after its first windows")
    _, first = np.unique(records["meas_t"], return_index=True)  # each measurement once
    wrench = np.hstack([records[f"contact.{c.name}.wrench_meas"][first] for c in contacts])
    standing = records["meas_t"][first] < (t0 if t0 is not None else np.inf)

    def violations(rows: np.ndarray) -> dict[str, dict[str, float]]:
        return {name: m["violations"] for name, m in contact_figures(wrench[rows], contacts).items()}

    move = (t >= (t0 or np.inf) + MOVE_START_S) & (t <= (t0 or np.inf) + RUN_S)
    error = np.linalg.norm(records["task.com.error"][move], axis=1)
    rtf = loaded["rtf"][np.isfinite(loaded["rtf"])]
    span_wall = float(loaded["stamp"][-1] - loaded["stamp"][0])
    age = records["age_ticks"]
    return {
        "samples": len(records),
        "sim_time_s": float(t[-1]),
        "fell_t": [float(x) for x in np.unique(records["fell_t"][np.isfinite(records["fell_t"])])],
        "violations": violations(np.ones(len(first), dtype=bool)),
        "violations_standing": violations(standing),  # before start_scenario
        "violations_moving": violations(~standing),
        "com_error_mm": {
            "mean": 1e3 * float(error.mean()) if error.size else float("nan"),
            "max": 1e3 * float(error.max()) if error.size else float("nan"),
        },
        "rtf": {
            "measured": float(loaded["t"][-1] - loaded["t"][0]) / span_wall
            if span_wall > 0
            else float("nan"),
            "reported_median": float(np.median(rtf)) if rtf.size else float("nan"),
            "reported_max": float(rtf.max()) if rtf.size else float("nan"),
        },
        "slowdown": {name: int(np.sum(loaded["slowdown"] == i)) for i, name in enumerate(CAUSES)},
        "age_ticks": {
            "p50": float(np.percentile(age, 50)),
            "p99": float(np.percentile(age, 99)),
            "max": int(age.max()),
        },
        "qp_failures_sampled": int(np.sum(records["qp_ok"] == 0)),
    }


def run_load_bench(
    out: Path,
    runs: Sequence[str],
    stand_s: float,
    busy: int = 2,
    repeat: int = 1,
    say: Callable[[str], None] = lambda _: None,
) -> dict[str, Any]:
    """The lock-step reference, then each of ``runs`` (a max snapshot age in ticks, or "hard" for the hard
    deadline) ``repeat`` times in turn under the same load; writes and returns ``OUT/load_bench.json``."""
    out.mkdir(parents=True, exist_ok=True)
    scenario = com_move_scenario(out)
    say("lock-step reference")
    reference, contacts = lockstep_figures(scenario)
    result: dict[str, Any] = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": machine_info(),
        "scenario": "paper-1's CoM move (±25 mm along x in 2 s), 1 s after start_scenario",
        "lockstep": reference,
        "runs": [],
    }
    for i in range(repeat):
        for run in runs:
            extra = ["--deadline", "hard"] if run == "hard" else ["--max-snapshot-age", str(int(run))]
            say(f"round {i + 1}/{repeat}: {' '.join(extra)}")
            live = live_figures(
                scenario, contacts, stand_s, busy, extra, out / f"controller-{run}-{i}.log", say
            )
            live["passed_beyond_lockstep"] = passed_beyond(live, reference)
            result["runs"].append(live)
            (out / "load_bench.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return result
