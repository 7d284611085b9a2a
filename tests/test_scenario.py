"""Scenario files and scripted trajectories: the paper's files load, malformed input fails clearly, and the
motion profiles are C² (finite differences of position and velocity match velocity and acceleration)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ConfigError, WbcError
from controller.scenarios.loader import load_scenario
from controller.scenarios.locations import config_dir, scenario_names
from controller.scenarios.spec import MotionSpec, ScenarioSpec, TaskSpec
from controller.scenarios.trajectory import motion_offset, offsets_at
from controller.scenarios.weights import load_weights, priority_weights

# The COMAN+ joints (robots/comanplus.md) and the sites the paper's scenarios use.
_SIDE_JOINTS = (
    "HipLat HipSag HipYaw KneePitch AnklePitch AnkleRoll ShSag ShLat ShYaw Elbj ForearmPlate Wrj1 Wrj2"
)
JOINTS = ["WaistLat", "WaistYaw"] + [side + joint for side in "LR" for joint in _SIDE_JOINTS.split()]
FRAMES = ["trunk", "torso", "rhand", "lhand", "lelbow", "lsole", "rsole", "lpalm"]

BASE = """
duration = 5.0
window = [1.0, 4.0]

[[tasks]]
name = "com"
kind = "com"
priority = 1

[[tasks]]
name = "hand"
kind = "position"
frame = "rhand"
priority = 2
weight = 1e4

[[contacts]]
name = "lfoot"
frame = "lsole"
mu = 0.5
cop_x = [-0.075, 0.075]
cop_y = [-0.05, 0.05]

[[motions]]
task = "hand"
axis = "x"
shape = "updown"
start = 1.0
duration = 2.0
amplitude = 0.05
"""


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def variant(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


# ---------------------------------------------------------------------------- paper files


def test_paper_scenarios_are_listed() -> None:
    assert {"paper-1", "paper-2", "paper-3"} <= set(scenario_names())
    assert (config_dir() / "scenarios" / "paper-1.toml").is_file()


@pytest.mark.parametrize("name", ["paper-1", "paper-2", "paper-3"])
def test_paper_scenarios_load_against_the_robot_names(name: str) -> None:
    spec = load_scenario(name, frames=FRAMES, joints=JOINTS)
    assert spec.name == name
    assert [t.priority for t in spec.tasks] == list(range(1, len(spec.tasks) + 1))
    assert 0.0 <= spec.window[0] < spec.window[1] <= spec.duration
    for motion in spec.motions:
        assert motion.start + motion.duration <= spec.duration
    assert {"priority", "identical", spec.default_weights} <= set(spec.weight_sets)
    for weights in spec.weight_sets.values():
        assert set(weights.tasks) == {t.name for t in spec.tasks}


def test_paper_1_matches_table_1() -> None:
    spec = load_scenario("paper-1")
    assert spec.scene == "wall"
    assert [(t.name, t.kind, t.frame, t.dim) for t in spec.tasks[:5]] == [
        ("com", "com", "", 3),
        ("rhand_pos", "position", "rhand", 3),
        ("trunk_ori", "orientation", "trunk", 3),
        ("torso_ori", "orientation", "torso", 2),
        ("rhand_ori", "orientation", "rhand", 3),
    ]
    assert spec.task("torso_ori").axis_names == ("roll", "yaw")
    posture = spec.task("posture")
    assert (posture.priority, posture.amend, posture.axes) == (6, False, ())
    feet, hand = spec.contacts[:2], spec.contacts[2]
    for foot in feet:
        assert (foot.mu, foot.fz_max, foot.cop_x, foot.cop_y) == (0.5, -30.0, (-0.075, 0.075), (-0.05, 0.05))
    assert (hand.frame, hand.mu, hand.cop_x, hand.cop_y) == ("lpalm", 0.05, (-0.005, 0.005), (-0.005, 0.005))
    assert [(m.task, m.axis, m.start, m.duration, m.amplitude) for m in spec.motions] == [
        ("com", 0, 10.0, 2.0, 0.025),
        ("rhand_pos", 0, 14.0, 2.0, 0.05),
    ]


def test_paper_2_has_eq_21_and_left_leg_limits() -> None:
    spec = load_scenario("paper-2", joints=JOINTS)
    eq21 = spec.weight_sets["priority"]
    assert [eq21.tasks[n] for n in ("com", "rhand_pos", "trunk_ori", "torso_ori", "rhand_ori")] == [
        1e7, 1e7, 1e3, 1e3, 1e3,
    ]  # fmt: skip
    assert eq21.contact == 1.0
    assert set(spec.weight_sets["identical"].tasks.values()) == {1e7}
    leg = {"LHipLat", "LHipSag", "LHipYaw", "LKneePitch", "LAnklePitch", "LAnkleRoll"}
    assert dict(spec.torque_limits) == dict.fromkeys(leg, 30.0)


def test_paper_3_matches_table_2() -> None:
    spec = load_scenario("paper-3")
    assert [(t.kind, t.dim) for t in spec.tasks[:3]] == [("com_orientation", 6), ("pose", 6), ("pose", 6)]
    assert spec.task("posture").amend
    assert spec.default_weights == "identical"
    assert list(load_weights("qp", spec).tasks.values()) == [1e9, 1e6, 1e3, 1.0]
    (ramp,) = spec.motions
    assert (ramp.task, ramp.shape, ramp.start, ramp.duration, ramp.amplitude) == ("lhand", "ramp", 11, 3, 0.2)


# ---------------------------------------------------------------------------- malformed input

MALFORMED = [
    # (id, text, frames, key path, what the message must say is allowed)
    ("unknown key", variant("priority = 1\n", "priority = 1\nkpp = 3.0\n"), None, "tasks[0].kpp",
     "allowed keys are: accel_limit, amend, axes, frame, kind, kp, kv, name, orientation_reach, priority, "
     "weight, workspace"),
    ("unknown kind", variant('kind = "position"', 'kind = "positon"'), None, "tasks[1].kind",
     "allowed values are: com, position, orientation, pose, com_orientation, posture, force"),
    ("unknown frame", variant('frame = "rhand"', 'frame = "rhnad"'), FRAMES, "tasks[1].frame",
     "frames are: lelbow, lhand, lpalm, lsole, rhand, rsole, torso, trunk"),
    ("nan", variant("weight = 1e4", "weight = nan"), None, "tasks[1].weight", "finite number"),
    ("weight too big", variant("weight = 1e4", "weight = 1e13"), None, "tasks[1].weight",
     "must be ≥ 0.001 and ≤ 1e+12"),
    ("mu zero", variant("mu = 0.5", "mu = 0.0"), None, "contacts[0].mu", "must be > 0"),
    ("mu negative", variant("mu = 0.5", "mu = -0.1"), None, "contacts[0].mu", "must be > 0"),
    ("duplicate priority", variant("priority = 2", "priority = 1"), None, "tasks[1].priority",
     "unique and contiguous 1..2"),
    ("gap in priorities", variant("priority = 2", "priority = 3"), None, "tasks[1].priority",
     "contiguous 1..2"),
    ("motion on unknown task", variant('task = "hand"', 'task = "hnad"'), None, "motions[0].task",
     "tasks are: com, hand"),
    ("motion axis", variant('axis = "x"', 'axis = "roll"'), None, "motions[0].axis", "its axes are: x, y, z"),
    ("motion after the end", variant("start = 1.0", "start = 4.0"), None, "motions[0].duration",
     "duration 5 s"),
    ("window outside duration", variant("window = [1.0, 4.0]", "window = [1.0, 6.0]"), None, "window",
     "[0, duration] = [0, 5] s"),
    ("unknown weight set", 'default_weights = "nope"\n' + BASE, None, "default_weights",
     "sets are: identical, priority"),
    ("frame on com", variant('kind = "com"', 'kind = "com"\nframe = "trunk"'), None, "tasks[0].frame",
     "remove the key (frameless kinds: com, posture)"),
    ("fz_max positive", variant("mu = 0.5", "mu = 0.5\nfz_max = 10.0"), None, "contacts[0].fz_max",
     "must be < 0"),
    ("cop order", variant("cop_x = [-0.075, 0.075]", "cop_x = [0.075, -0.075]"), None, "contacts[0].cop_x",
     "lo < hi"),
    ("motion shape", variant('shape = "updown"', 'shape = "sine"'), None, "motions[0].shape",
     "allowed values are: updown, ramp"),
    ("toml syntax", variant("mu = 0.5", "mu = = 0.5"), None, "", "invalid TOML: Invalid value (at line"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "frames", "key_path", "allowed"),
    [case[1:] for case in MALFORMED],
    ids=[case[0] for case in MALFORMED],
)
def test_malformed_input_names_file_key_and_allowed(
    tmp_path: Path, text: str, frames: list[str] | None, key_path: str, allowed: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(str(path), frames=frames)
    error = info.value
    assert error.source == str(path)
    assert error.key_path == key_path
    assert allowed in error.message
    assert str(path) in str(error) and key_path in str(error)


def test_the_base_case_is_valid(tmp_path: Path) -> None:
    spec = load_scenario(str(write(tmp_path, BASE)), frames=FRAMES, joints=JOINTS)
    assert (spec.name, spec.scene, spec.default_weights) == ("case", "floor", "priority")
    assert spec.task("hand").kp == 100.0 and spec.task("hand").weight == 1e4


def test_axes_and_workspace(tmp_path: Path) -> None:
    text = variant(
        'frame = "rhand"',
        'frame = "rhand"\naxes = ["z", "x"]\nworkspace = {min = [0, -1, 0], max = [1, 1, 2]}',
    )
    hand = load_scenario(str(write(tmp_path, text))).task("hand")
    assert (hand.axes, hand.axis_names, hand.dim) == ((0, 2), ("x", "z"), 2)
    assert hand.workspace == ((0.0, -1.0, 0.0), (1.0, 1.0, 2.0))


@pytest.mark.parametrize(
    ("extra", "key_path", "message"),
    [
        ('axes = ["x", "roll"]', "tasks[1].axes", 'distinct position axes ("x", "y", "z")'),
        ('axes = ["x", "x"]', "tasks[1].axes", "distinct position axes"),
        ("workspace = {min = [0, 0, 0], max = [1, 0, 1]}", "tasks[1].workspace", "min < max on every axis"),
        ("workspace = {lo = [0, 0, 0]}", "tasks[1].workspace.lo", "allowed keys are: max, min"),
    ],
)
def test_bad_axes_and_workspace(tmp_path: Path, extra: str, key_path: str, message: str) -> None:
    path = write(tmp_path, variant('frame = "rhand"', f'frame = "rhand"\n{extra}'))
    with pytest.raises(ConfigError) as info:
        load_scenario(str(path))
    assert info.value.key_path == key_path and message in info.value.message


def test_unknown_scenario_name_lists_the_scenarios() -> None:
    with pytest.raises(ConfigError, match=r"scenarios are: .*paper-1, paper-2, paper-3"):
        load_scenario("paper-9")


def test_torque_limit_patterns_resolve_to_joints(tmp_path: Path) -> None:
    text = BASE + '\n[torque_limits]\n"LHip*" = 30.0\nLKneePitch = 40.0\n'
    spec = load_scenario(str(write(tmp_path, text)), joints=JOINTS)
    assert dict(spec.torque_limits) == {"LHipLat": 30.0, "LHipSag": 30.0, "LHipYaw": 30.0, "LKneePitch": 40.0}
    unexpanded = load_scenario(str(write(tmp_path, text)))
    assert dict(unexpanded.torque_limits) == {"LHip*": 30.0, "LKneePitch": 40.0}


@pytest.mark.parametrize(
    ("limits", "key_path", "message"),
    [
        ("LKnee = 30.0", "torque_limits.LKnee", "matches no joint; joints are: LAnklePitch"),
        ('"L*" = 30.0\nLKneePitch = 40.0', "torque_limits.LKneePitch", "also matched by 'L*'"),
        ("LKneePitch = 0.0", "torque_limits.LKneePitch", "must be > 0"),
    ],
)
def test_bad_torque_limits(tmp_path: Path, limits: str, key_path: str, message: str) -> None:
    path = write(tmp_path, BASE + f"\n[torque_limits]\n{limits}\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(str(path), joints=JOINTS)
    assert (info.value.key_path, info.value.source) == (key_path, str(path))
    assert message in info.value.message


# ---------------------------------------------------------------------------- weights


def base_spec(tmp_path: Path, extra: str = "") -> ScenarioSpec:
    return load_scenario(str(write(tmp_path, BASE + extra)))


def test_weight_sets_fill_unlisted_tasks(tmp_path: Path) -> None:
    spec = base_spec(tmp_path, "\n[weight_sets.mine]\ncontact = 2.0\n[weight_sets.mine.tasks]\ncom = 1e8\n")
    mine = load_weights("mine", spec)
    assert (dict(mine.tasks), mine.contact) == ({"com": 1e8, "hand": 1e4}, 2.0)  # hand: its own weight
    assert dict(load_weights("identical", spec).tasks) == {"com": 1e7, "hand": 1e7}
    assert dict(load_weights("priority", spec).tasks) == {"com": 1e5, "hand": 1e4}


def test_weight_file_by_path_and_by_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = base_spec(tmp_path)
    path = write(tmp_path, "contact = 1.0\n[tasks]\ncom = 1e9\nhand = 1e2\n", "w.toml")
    assert dict(load_weights(str(path), spec).tasks) == {"com": 1e9, "hand": 1e2}
    (tmp_path / "weights").mkdir()
    (tmp_path / "weights" / "mine.toml").write_text("default = 5.0\n", encoding="utf-8")
    monkeypatch.setenv("WBC_STUDIO_CONFIG", str(tmp_path))
    assert config_dir() == tmp_path
    assert dict(load_weights("mine", spec).tasks) == {"com": 5.0, "hand": 5.0}


def test_shipped_weight_file_fits_paper_2() -> None:
    soft = load_weights("soft", load_scenario("paper-2"))
    assert soft.tasks["com"] > soft.tasks["rhand_pos"] > soft.tasks["rhand_ori"]


def test_weight_file_with_unknown_task_lists_the_tasks(tmp_path: Path) -> None:
    spec = base_spec(tmp_path)
    path = write(tmp_path, "[tasks]\ncom = 1e7\nrhnad = 1e3\n", "w.toml")
    with pytest.raises(ConfigError) as info:
        load_weights(str(path), spec)
    assert (info.value.source, info.value.key_path) == (str(path), "tasks.rhnad")
    assert "unknown task 'rhnad'; allowed tasks are: com, hand" in info.value.message


def test_unknown_weight_set_name_lists_sets_and_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"sets are: identical, priority; weight files are: .*soft"):
        load_weights("nope", base_spec(tmp_path))


def test_priority_weights_follow_priorities() -> None:
    tasks = [TaskSpec(f"t{i}", "com", "", (0, 1, 2), i) for i in range(1, 9)]
    tasks[-1] = TaskSpec("t8", "posture", "", (), 8, amend=False)
    weights = priority_weights(reversed(tasks)).tasks
    levels = [weights[f"t{i}"] for i in range(1, 8)]
    assert levels[-1] == 1e3 and levels[-2] == 1e5  # lowest amendable task, then ×10²
    assert all(a >= b for a, b in itertools.pairwise(levels))
    assert max(levels) == 1e12  # capped
    assert weights["t8"] == 1e3  # not amended: not a level


# ---------------------------------------------------------------------------- trajectories

UPDOWN = MotionSpec("com", 0, "updown", start=10.0, duration=2.0, amplitude=0.025)
RAMP = MotionSpec("lhand", 0, "ramp", start=11.0, duration=3.0, amplitude=0.2)


@pytest.mark.parametrize("motion", [UPDOWN, RAMP], ids=["updown", "ramp"])
def test_finite_differences_match_velocity_and_acceleration(motion: MotionSpec) -> None:
    h = 1e-5  # [s]
    times = np.linspace(motion.start - 0.5, motion.start + motion.duration + 0.5, 2001)
    scale = abs(motion.amplitude) / motion.duration
    for t in times:
        x_plus, v_plus, _ = motion_offset(motion, t + h)
        x_minus, v_minus, _ = motion_offset(motion, t - h)
        _, v, a = motion_offset(motion, t)
        assert (x_plus - x_minus) / (2 * h) == pytest.approx(v, abs=1e-6 * scale)
        assert (v_plus - v_minus) / (2 * h) == pytest.approx(a, abs=1e-4 * scale / motion.duration)


def test_updown_boundary_values() -> None:
    a, t0, T = UPDOWN.amplitude, UPDOWN.start, UPDOWN.duration
    k = 1.0 / (2.0 + np.sqrt(2.0))
    at_rest = {t0 - 1: 0.0, t0: 0.0, t0 + k * T: a, t0 + (1 - k) * T: -a, t0 + T: 0.0, t0 + T + 1: 0.0}
    for t, x in at_rest.items():  # knots: zero velocity and acceleration
        assert motion_offset(UPDOWN, t) == pytest.approx((x, 0.0, 0.0), abs=1e-12)
    offset, velocity, acceleration = motion_offset(UPDOWN, t0 + T / 2)  # mid-swing: fastest, no acceleration
    assert (offset, acceleration) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert velocity == pytest.approx(-1.875 * 2 * a / ((1 - 2 * k) * T))  # quintic peak speed 15/8 · D/t
    times = np.linspace(t0, t0 + T, 8001)
    accel = np.array([motion_offset(UPDOWN, t)[2] for t in times])
    peak = 10 / np.sqrt(3) * a / (k * T) ** 2  # quintic peak acceleration (10/√3) · D/t²
    outer = np.abs(accel[(times < t0 + k * T) | (times > t0 + (1 - k) * T)]).max()
    middle = np.abs(accel[(times > t0 + k * T) & (times < t0 + (1 - k) * T)]).max()
    assert outer == pytest.approx(peak, rel=1e-4)
    assert middle == pytest.approx(peak, rel=1e-4)  # the split equalises the peak accelerations


def test_ramp_boundary_values_and_hold() -> None:
    assert motion_offset(RAMP, 0.0) == (0.0, 0.0, 0.0)
    assert motion_offset(RAMP, RAMP.start + RAMP.duration / 2)[0] == pytest.approx(RAMP.amplitude / 2)
    for t in (RAMP.start + RAMP.duration, 15.0, 100.0):
        assert motion_offset(RAMP, t) == (RAMP.amplitude, 0.0, 0.0)


@pytest.mark.parametrize("motion", [UPDOWN, RAMP], ids=["updown", "ramp"])
def test_profiles_are_continuous_up_to_acceleration(motion: MotionSpec) -> None:
    knots = [motion.start + f * motion.duration for f in (0.0, 0.25, 0.75, 1.0)]
    eps = 1e-9  # [s]
    for knot in knots:
        before, after = motion_offset(motion, knot - eps), motion_offset(motion, knot + eps)
        for left, right in zip(before, after, strict=True):
            assert abs(left - right) < 1e-6 * max(1.0, abs(motion.amplitude) / motion.duration**2)
        assert math.isfinite(sum(after))


def test_offsets_at_sums_the_motions_of_one_task() -> None:
    second = MotionSpec("com", 0, "ramp", start=9.0, duration=2.0, amplitude=0.01)
    other_axis = MotionSpec("com", 2, "updown", start=10.0, duration=2.0, amplitude=0.02)
    other_task = MotionSpec("rhand_pos", 0, "updown", start=10.0, duration=2.0, amplitude=1.0)
    motions = [UPDOWN, second, other_axis, other_task]
    t = 10.3
    pos, vel, acc = offsets_at(motions, "com", 3, t)
    for row, parts in ((0, [UPDOWN, second]), (1, []), (2, [other_axis])):
        values = [motion_offset(m, t) for m in parts]
        expected = tuple(sum(v[k] for v in values) for k in range(3))
        assert (pos[row], vel[row], acc[row]) == pytest.approx(expected)
    assert offsets_at(motions, "trunk_ori", 3, t)[0].tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(WbcError, match="row 2; the task has 2 rows"):
        offsets_at(motions, "com", 2, t)


def test_the_worked_example_in_the_docs_is_valid(tmp_path: Path) -> None:
    docs = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")
    example = docs.split("### Example")[1].split("```toml\n")[1].split("```")[0]
    path = write(tmp_path, example, "wave.toml")
    spec = load_scenario(str(path), frames=FRAMES, joints=JOINTS)
    assert [t.name for t in spec.tasks] == ["com", "trunk", "hand", "posture"]
    assert dict(spec.torque_limits) == {"RKneePitch": 80.0}
