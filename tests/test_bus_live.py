"""The controller on real Zenoh sessions over loopback, in a spawned process (one shared per module).

Checked: the state arrives at the configured rate (every 2nd tick at 500 Hz), a target command moves the
target and the simulated CoM follows, a weight command changes the weight reported in the state, each invalid
command is rejected with an event while the state stays unchanged, the PROTOCOL.md example client runs, the
probe measures, and the controller exits with 0 on SIGTERM (liveliness across a kill and a restart:
test_bus_liveliness.py); and, in process, that a diverged simulation is reset to standing and announced.
Timing is not asserted beyond generous waits (the machine is shared).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from controller.bus.client import Controller
from controller.bus.serve import ControllerNode, ControllerSettings
from controller.bus.zenoh_config import free_endpoint
from controller.runtime.loop_options import LoopContext, LoopOptions
from tests.bus_harness import (
    ROOT,
    START_TIMEOUT_S,
    client,
    collect,
    connect,
    newest,
    put,
    record,
    spawn_controller,
    stop_controller,
    wait_for,
)
from tests.falls import FAR_FORWARD, wide_com_workspace

RATE_HZ = 500.0  # [Hz] the shared controller's state rate: a sample every 2nd tick


class Live:
    def __init__(
        self,
        process: subprocess.Popen[bytes],
        session: zenoh.Session,
        ctl: Controller,
        endpoint: str,
        log: Path,
    ) -> None:
        self.process, self.session, self.ctl, self.endpoint, self.log = process, session, ctl, endpoint, log
        self.state = session.declare_subscriber(ctl.keys.state, zenoh.handlers.RingChannel(1))
        self.events = session.declare_subscriber(ctl.keys.events, zenoh.handlers.FifoChannel(1024))

    def event(self, command_id: str, timeout_s: float = 20.0) -> dict[str, Any]:
        payload = wait_for(self.events, lambda p: json.loads(p).get("id") == command_id, timeout_s)
        assert payload is not None, f"no event for {command_id}"
        return dict(json.loads(payload))

    def newest(self) -> np.void:
        return newest(self.ctl, self.state)

    def tail(self) -> str:
        """The controller's last status lines (for failure messages)."""
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-4:])


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    endpoint = free_endpoint()
    log = tmp_path_factory.mktemp("bus") / "controller.log"
    process = spawn_controller(endpoint, "--rate", str(RATE_HZ), log=log)
    try:
        with client(endpoint) as session:
            ctl = connect(session)
            harness = Live(process, session, ctl, endpoint, log)
            harness.newest()
            yield harness
            harness.state.undeclare()
            harness.events.undeclare()
        code = stop_controller(process)
        assert code == 0, f"controller exit code {code}; log:\n{log.read_text()[-3000:]}"
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_state_arrives_every_configured_tick(live: Live) -> None:
    sub = live.session.declare_subscriber(live.ctl.keys.state, zenoh.handlers.FifoChannel(4096))
    try:
        payloads = collect(sub, 2.0)
    finally:
        sub.undeclare()
    assert live.ctl.config["state_rate_hz"] == RATE_HZ
    assert len(payloads) > 20
    ticks = np.array([record(live.ctl, p)["tick"] for p in payloads])
    steps = np.diff(ticks)
    assert np.median(steps) == 2 and np.all(steps % 2 == 0)  # a sample every 2nd tick, none duplicated
    assert all(len(p) == live.ctl.dtype.itemsize for p in payloads)


def test_a_target_command_moves_the_target_and_the_com_follows(live: Live) -> None:
    before = live.newest()
    goal = before["task.com.goal"] + np.array([0.0, 0.01, 0.0])  # 10 mm sideways, towards the wall
    put(live.session, live.ctl, "target", {"task": "com", "position": goal.tolist(), "id": "t1"})
    assert live.event("t1")["kind"] == "accepted"
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        now = live.newest()
        if now["t"] > before["t"] + 1.5:  # 1.5 s simulated: the 0.2 s glide and the PD settling
            break
        time.sleep(0.05)
    np.testing.assert_allclose(now["task.com.goal"], goal, atol=1e-12)
    np.testing.assert_allclose(now["task.com.target"], goal, atol=1e-9)
    moved = np.linalg.norm(now["com"] - before["com"])
    assert np.linalg.norm(now["com"] - goal) < 5e-3 and moved > 5e-3, (now["com"], goal, live.tail())
    assert now["last_command_id"] == b"t1"


def test_targets_the_robot_cannot_hold_are_refused_with_the_reason(live: Live) -> None:
    """A right-hand target in its workspace box but beyond the arm (forward, across and low: 7 cm out of
    reach, tests/test_reach.py), and a trunk orientation past its advertised reach: both refused, nothing
    changes."""
    tasks = {t["name"]: t for t in live.ctl.config["tasks"]}
    lo, hi = tasks["rhand_pos"]["workspace"]["min"], tasks["rhand_pos"]["workspace"]["max"]
    reach = tasks["trunk_ori"]["orientation_reach"]
    assert reach["max_rad"] == pytest.approx(0.25) and reach["source"] == "default"
    before = live.newest()
    put(
        live.session,
        live.ctl,
        "target",
        {"task": "rhand_pos", "position": [hi[0], hi[1], lo[2]], "id": "far"},
    )
    event = live.event("far")
    assert event["kind"] == "rejected" and "the target of task 'rhand_pos' cannot be held" in event["message"]
    w, x, y, z = reach["orientation"]
    half = np.array([np.cos(0.2), 0.0, 0.0, np.sin(0.2)])  # 0.4 rad about the world z
    turned = [  # the Hamilton product half ⊗ held
        half[0] * w - half[3] * z,
        half[0] * x - half[3] * y,
        half[0] * y + half[3] * x,
        half[0] * z + half[3] * w,
    ]
    put(live.session, live.ctl, "target", {"task": "trunk_ori", "orientation": turned, "id": "turned"})
    event = live.event("turned")
    assert event["kind"] == "rejected" and "from its held orientation" in event["message"], event
    after = live.newest()
    for name in ("task.rhand_pos.goal", "task.trunk_ori.goal"):
        np.testing.assert_array_equal(after[name], before[name], err_msg=name)


def test_a_weight_command_changes_the_reported_weight(live: Live) -> None:
    assert live.newest()["task.rhand_pos.weight"] != 1e5
    put(live.session, live.ctl, "weight", {"task": "rhand_pos", "value": 1e5, "id": "w1"})
    assert live.event("w1")["kind"] == "accepted"
    payload = wait_for(
        live.state, lambda p: record(live.ctl, p)["last_command_id"] == b"w1", 20.0
    )  # the first sample that carries it
    assert payload is not None
    assert record(live.ctl, payload)["task.rhand_pos.weight"] == 1e5
    put(live.session, live.ctl, "weight", {"task": "contacts", "value": 3.0, "id": "w2"})
    assert live.event("w2")["kind"] == "accepted"
    payload = wait_for(live.state, lambda p: record(live.ctl, p)["last_command_id"] == b"w2", 20.0)
    assert payload is not None and record(live.ctl, payload)["contact_weight"] == 3.0


INVALID: list[tuple[str, object, str]] = [
    ("target", {"task": "nose", "position": [0, 0, 1], "id": "b1"}, "unknown task"),
    ("target", {"task": "com", "position": [0, 0], "id": "b2"}, "array of 3"),
    ("target", {"task": "com", "position": [0, 0, 3.0], "id": "b3"}, "outside its workspace"),
    ("weight", {"task": "com", "value": 1e15, "id": "b4"}, "out of range"),
    ("weight", b'{"task": "com", "value": NaN, "id": "b5"}', "not finite"),
    ("preset", {"name": "nope", "id": "b6"}, "unknown preset"),
    ("control", {"action": "explode", "id": "b7"}, "unknown action"),
    ("gains", {"task": "com", "kp": -5, "id": "b8"}, "out of range"),
]


def test_each_invalid_command_is_rejected_and_changes_nothing(live: Live) -> None:
    before = live.newest()
    for kind, obj, says in INVALID:
        put(live.session, live.ctl, kind, obj)
        command_id = json.loads(obj)["id"] if isinstance(obj, bytes) else obj["id"]  # type: ignore[index]
        event = live.event(command_id)
        assert event["kind"] == "rejected" and says in event["message"] and event["allowed"], event
    for kind, payload in (("target", b"\xff\x00garbage"), ("nonsense", b"{}")):
        put(live.session, live.ctl, kind, payload)
        found = wait_for(live.events, lambda p: json.loads(p)["kind"] == "rejected", 20.0)
        assert found is not None
    expected = before["rejected"] + len(INVALID) + 2
    found = wait_for(live.state, lambda p: record(live.ctl, p)["rejected"] >= expected, 20.0)
    assert found is not None
    after = record(live.ctl, found)
    assert after["rejected"] == expected
    assert after["commands_applied"] == before["commands_applied"]
    for name in live.ctl.dtype.names or ():
        if name.endswith((".goal", ".weight", ".kp", ".kv")) or name in ("contact_weight", "method"):
            np.testing.assert_array_equal(after[name], before[name], err_msg=name)


def test_pause_freezes_the_simulation_and_resume_continues(live: Live) -> None:
    put(live.session, live.ctl, "control", {"action": "pause", "id": "p1"})
    assert live.event("p1")["kind"] == "accepted"
    paused = wait_for(live.state, lambda p: record(live.ctl, p)["last_command_id"] == b"p1", 20.0)
    assert paused is not None and record(live.ctl, paused)["paused"] == 1
    time.sleep(0.3)
    frozen = live.newest()
    assert frozen["paused"] == 1 and frozen["t"] == record(live.ctl, paused)["t"]  # sim time stands still
    assert frozen["tick"] > record(live.ctl, paused)["tick"]  # while the loop and the stream go on
    put(live.session, live.ctl, "control", {"action": "resume", "id": "p2"})
    assert live.event("p2")["kind"] == "accepted"
    resumed = wait_for(live.state, lambda p: record(live.ctl, p)["t"] > frozen["t"] + 0.05, 20.0)
    assert resumed is not None and record(live.ctl, resumed)["paused"] == 0


def test_a_method_command_switches_the_method_and_back(live: Live) -> None:
    methods = live.ctl.config["methods"]
    assert "pinv" in methods
    put(live.session, live.ctl, "method", {"name": "pinv", "id": "m1"})
    event = live.event("m1")
    assert event["kind"] == "accepted", event
    switched = wait_for(live.state, lambda p: record(live.ctl, p)["last_command_id"] == b"m1", 20.0)
    assert switched is not None and record(live.ctl, switched)["method"] == methods.index("pinv")
    put(live.session, live.ctl, "method", {"name": live.ctl.config["method"], "id": "m2"})
    assert live.event("m2")["kind"] == "accepted"
    back = wait_for(live.state, lambda p: record(live.ctl, p)["last_command_id"] == b"m2", 20.0)
    assert back is not None and record(live.ctl, back)["method"] == methods.index(live.ctl.config["method"])


def test_the_config_reply_lists_the_tasks_and_a_loadable_scene(live: Live) -> None:
    import mujoco

    config = live.ctl.config
    assert config["protocol"] == 1 and config["robot"]["name"] == "comanplus"
    assert [t["name"] for t in config["tasks"]][:2] == ["com", "rhand_pos"]
    model = mujoco.MjModel.from_xml_string(config["robot"]["mjcf"])
    assert model.nq == config["robot"]["nq"]


def test_the_example_client_in_protocol_md_runs(live: Live, tmp_path: Path) -> None:
    text = (ROOT / "PROTOCOL.md").read_text(encoding="utf-8")
    section = text[text.index("## Example client") :]
    code = section[section.index("```python\n") + len("```python\n") : section.index("\n```\n")]
    assert len(code.splitlines()) <= 25 and "import controller" not in code
    script = tmp_path / "example.py"
    script.write_text(code.replace("tcp/127.0.0.1:7447", live.endpoint), encoding="utf-8")
    result = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert "alive: True" in result.stdout
    count = int(result.stdout.split("state: ")[1].split()[0])
    assert count > 20, (result.stdout, live.tail())
    assert wait_for(live.events, lambda p: json.loads(p)["kind"] == "accepted", 20.0) is not None


def test_probe_measures_rate_latency_effect_and_bad_input(live: Live, tmp_path: Path) -> None:
    from controller.bench.probe import measure, write_probe

    result = measure(live.session, live.ctl, listen_s=1.0)
    path = write_probe(tmp_path, result)
    saved = json.loads(path.read_text())
    assert set(saved) >= {"state_rate_hz", "latency_ms", "command_effect_ms", "bad_input_rejected"}
    assert saved["bad_input_rejected"] is True, saved["details"]
    assert saved["state_rate_hz"] > 0 and saved["details"]["commands_timed"] > 0
    assert saved["latency_ms"]["p50"] <= saved["latency_ms"]["p99"]
    assert saved["command_effect_ms"]["p50"] > 0


def _listening_addresses(pid: int) -> list[str]:
    """Local addresses of the TCP sockets in LISTEN state owned by a process (Linux /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # 0A = LISTEN
                out.append(cols[1])
    return out


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")
def test_the_controller_listens_on_loopback_only(live: Live) -> None:
    addresses = _listening_addresses(live.process.pid)
    port = int(live.endpoint.rsplit(":", 1)[1])
    assert f"0100007F:{port:04X}" in addresses, addresses  # 127.0.0.1:port (little-endian hex)
    assert all(a.startswith("0100007F:") for a in addresses), addresses


def test_a_diverged_simulation_is_reset_to_standing_and_announced(tmp_path: Path) -> None:
    """In process (no protocol command can blow the simulation up): a real node on a free loopback port, a
    real client session. MuJoCo resets a blown-up state to qpos0; the node puts the robot back in the
    standing posture and says so on ``wbc/<robot>/events``, and the state keeps coming."""
    node = ControllerNode(
        ControllerSettings(listen=free_endpoint(), state_rate_hz=RATE_HZ),
        LoopOptions(nonrt="thread", spin_s=0.0),
    )
    with node, client(node.endpoints[0]) as session:
        ctl = connect(session)
        events = session.declare_subscriber(ctl.keys.events, zenoh.handlers.FifoChannel(64))
        state = session.declare_subscriber(ctl.keys.state, zenoh.handlers.RingChannel(1))
        standing = newest(ctl, state)

        def blow_up(ctx: LoopContext) -> None:  # 10¹² rad/s, past MuJoCo's 10¹⁰ limit (BADQVEL)
            ctx.sim.data.qvel[:] = 1e12

        node.loop.commands.put(blow_up)
        payload = wait_for(events, lambda p: json.loads(p)["kind"] == "sim_diverged", 20.0)
        assert payload is not None, "no sim_diverged event"
        assert "reset to the standing posture" in json.loads(payload)["message"]
        after = newest(ctl, state)
        for _ in range(100):  # a sample encoded after the reset (its tick is later than the event's)
            if node.loop.context.divergences and after["tick"] > standing["tick"] + 50:
                break
            time.sleep(0.01)
            after = newest(ctl, state)
        assert len(node.loop.context.divergences) == 1
        np.testing.assert_allclose(after["com"], standing["com"], atol=0.005)
        events.undeclare()
        state.undeclare()


@pytest.mark.parametrize("when", ["at once", "while importing", "once running"])
def test_sigterm_at_any_moment_of_start_up_is_a_clean_stop(tmp_path: Path, when: str) -> None:
    """The studio stops its controller with SIGTERM, possibly before the controller's node is up (Python is
    still starting, or the controller imports Pinocchio, MuJoCo and Zenoh): a clean stop too, exit 0."""
    log = tmp_path / "controller.log"
    process = spawn_controller(free_endpoint(), log=log)  # as the studio spawns it (runtime/sigterm.py)
    try:
        if when == "while importing":
            time.sleep(0.3)
        elif when == "once running":
            deadline = time.monotonic() + START_TIMEOUT_S
            while "Ctrl-C stops" not in log.read_text(errors="replace"):
                assert time.monotonic() < deadline and process.poll() is None, log.read_text()
                time.sleep(0.05)
        code = stop_controller(process)
        text = log.read_text(errors="replace")
        assert code == 0, f"controller exit code {code}; log:\n{text[-3000:]}"
        if when == "at once":
            assert "stopped during start-up" in text, text
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_a_fall_is_announced_and_a_reset_brings_the_robot_back_standing(tmp_path: Path) -> None:
    """In process, a real node on a free loopback port: a CoM target far outside the feet (accepted by a
    scenario with a wide workspace) makes the robot fall; the fall comes as an event with the sim time and
    the cause, the state carries it, and ``control reset`` brings the robot back to where it stood."""
    settings = ControllerSettings(
        scenario=str(wide_com_workspace(tmp_path)), listen=free_endpoint(), state_rate_hz=RATE_HZ
    )
    node = ControllerNode(settings, LoopOptions(nonrt="thread", spin_s=0.0))
    with node, client(node.endpoints[0]) as session:
        ctl = connect(session)
        causes = ctl.config["runtime"]["fall_causes"]
        events = session.declare_subscriber(ctl.keys.events, zenoh.handlers.FifoChannel(256))
        state = session.declare_subscriber(ctl.keys.state, zenoh.handlers.RingChannel(1))
        standing = newest(ctl, state)
        assert np.isnan(standing["fell_t"]) and standing["fall_cause"] == -1
        goal = np.asarray(standing["task.com.goal"]) + FAR_FORWARD
        put(session, ctl, "target", {"task": "com", "position": goal.tolist(), "id": "away"})
        payload = wait_for(events, lambda p: json.loads(p)["kind"] == "fell", 60.0)
        assert payload is not None, "no fell event"
        fell = json.loads(payload)
        assert fell["message"] == f"The robot fell at t = {fell['t']:.2f} s ({fell['cause']})"
        assert fell["cause"] in causes and fell["t"] > float(standing["t"])
        down = newest(ctl, state)
        assert down["fell_t"] == fell["t"] and causes[down["fall_cause"]] == fell["cause"]
        put(session, ctl, "control", {"action": "reset", "id": "up"})
        answer = wait_for(events, lambda p: json.loads(p).get("id") == "up", 20.0)
        assert answer is not None and json.loads(answer)["kind"] == "accepted"
        time.sleep(1.0)  # a second of standing after the reset
        up = newest(ctl, state)
        assert np.isnan(up["fell_t"]) and up["fall_cause"] == -1
        assert abs(float(up["com"][2]) - float(standing["com"][2])) < 0.01
        np.testing.assert_allclose(up["task.com.goal"], standing["task.com.goal"], atol=1e-9)
        events.undeclare()
        state.undeclare()
