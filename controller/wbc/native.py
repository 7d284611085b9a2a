"""The native core (``controller/native/``, C++17): this package's controller on Pinocchio's and proxsuite's
C++ APIs, bound as ``controller._native`` (nanobind).

The Python modules of ``controller.wbc`` stay the reference the maths is read in; the C++ files mirror them
file for file under the same names (``native/dynamics.cpp`` implements ``dynamics.py``). This module hands
the native side what it is built from — the very objects the Python controller is built from:

- the Pinocchio model, joint by joint and frame by frame (:func:`model_spec`: ids, placements, inertias,
  armature and gravity equal the Python model's; ``tests/test_native_model.py`` checks the algorithms);
- the tasks, the contacts and the numerical settings (:func:`task_spec`, :func:`contact_spec`).

``pip install -e .`` compiles the module (``CMakeLists.txt``); :func:`load` says how to rebuild it when a C++
source is newer than the compiled module (``pip install --no-build-isolation -e .``: only what changed).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from controller.errors import WbcError
from controller.wbc.contacts import PlaneContact
from controller.wbc.dynamics import DynamicsSnapshot
from controller.wbc.tasks.task import Task

#: Where the C++ sources live (their modification times tell whether the module is stale).
SOURCE_DIR = Path(__file__).resolve().parents[1] / "native"
#: Joint types the native model builder takes, by Pinocchio's short name.
_JOINT_TYPES = {
    "JointModelFreeFlyer": "free",
    "JointModelRX": "rx",
    "JointModelRY": "ry",
    "JointModelRZ": "rz",
    "JointModelRevoluteUnaligned": "revolute",
}

_MODULE: ModuleType | None = None


def load() -> ModuleType:
    """``controller._native``, imported once.

    Raises:
        WbcError: If the module is not built, or older than a C++ source (with the command that rebuilds it).
    """
    global _MODULE
    if _MODULE is not None:
        return _MODULE
    try:
        from controller import _native  # type: ignore[attr-defined]
    except ImportError as exc:
        raise WbcError(
            f"the native core is not built ({exc}); build it with `pip install -e .` in the repository, "
            "or use --backend python"
        ) from exc
    built = Path(_native.__file__).stat().st_mtime
    newer = sorted(p.name for p in SOURCE_DIR.glob("*.[ch]pp") if p.stat().st_mtime > built)
    if newer:
        raise WbcError(
            f"the native core is older than {', '.join(newer)}: rebuild it with "
            "`pip install --no-build-isolation -e .` (only what changed; `pip install -e '.[dev]'` first if "
            "the build requirements are missing), or use --backend python"
        )
    _MODULE = _native
    return _native


def _rows9(rotations: Sequence[np.ndarray]) -> np.ndarray:
    """3 × 3 rotations → (n, 9) row-major."""
    return np.asarray([np.asarray(r, dtype=float).reshape(9) for r in rotations]).reshape(-1, 9)


def model_spec(model: pin.Model) -> Any:
    """The native ``ModelSpec`` of a Pinocchio model: joints, their bodies' inertias, frames, armature.

    Raises:
        WbcError: For a joint type the native builder does not take (it lists the ones it does).
    """
    native = load()
    spec = native.ModelSpec()
    joints = range(1, model.njoints)
    types, axes = [], []
    for j in joints:
        joint = model.joints[j]
        name = joint.shortname()
        if name not in _JOINT_TYPES:
            allowed = ", ".join(_JOINT_TYPES)
            raise WbcError(f"joint {model.names[j]!r} is a {name}; the native core takes: {allowed}")
        types.append(_JOINT_TYPES[name])
        axes.append(
            np.asarray(joint.extract().axis, dtype=float) if name.endswith("Unaligned") else np.zeros(3)
        )
    spec.joint_names = [model.names[j] for j in joints]
    spec.joint_types = types
    spec.parents = [int(model.parents[j]) for j in joints]
    spec.joint_axes = np.asarray(axes).reshape(-1, 3)
    spec.joint_translations = np.asarray([model.jointPlacements[j].translation for j in joints]).reshape(
        -1, 3
    )
    spec.joint_rotations = _rows9([model.jointPlacements[j].rotation for j in joints])
    spec.masses = np.asarray([model.inertias[j].mass for j in joints], dtype=float)
    spec.levers = np.asarray([model.inertias[j].lever for j in joints]).reshape(-1, 3)
    spec.inertias = _rows9([model.inertias[j].inertia for j in joints])
    frames = list(model.frames)[1:]  # frame 0, the universe, the native model makes itself
    spec.frame_names = [f.name for f in frames]
    spec.frame_parent_joints = [int(f.parentJoint) for f in frames]
    spec.frame_parent_frames = [int(f.parentFrame) for f in frames]
    spec.frame_types = [int(f.type) for f in frames]
    spec.frame_translations = np.asarray([f.placement.translation for f in frames]).reshape(-1, 3)
    spec.frame_rotations = _rows9([f.placement.rotation for f in frames])
    spec.armature = np.asarray(model.armature, dtype=float)
    spec.gravity = np.asarray(model.gravity.linear, dtype=float)
    return spec


def task_spec(task: Task) -> Any:
    """The native ``TaskSpec`` of a task (its parts' frame, selected rows, priority, gains, amendability)."""
    spec = load().TaskSpec()
    spec.name = task.name
    spec.kind = task.kind
    frames = [p.frame_id for p in task.parts if hasattr(p, "frame_id")]
    spec.frame_id = int(frames[0]) if frames else -1
    spec.rows = [int(r) for r in task.rows]
    spec.priority = int(task.priority)
    spec.kp = float(task.kp)
    spec.kv = float(task.kv)
    spec.amend = bool(task.amend)
    spec.accel_limit = math.nan if task.accel_limit is None else float(task.accel_limit)
    return spec


def contact_spec(contact: PlaneContact) -> Any:
    """The native ``ContactSpec`` of a plane contact (its bounds as the controller uses them)."""
    spec = load().ContactSpec()
    spec.name = contact.name
    spec.frame_id = int(contact.frame_id)
    spec.mu = float(contact.mu)
    spec.fz_max = float(contact.fz_max)
    spec.cop_x_min, spec.cop_x_max = (float(x) for x in contact.cop_x)
    spec.cop_y_min, spec.cop_y_max = (float(y) for y in contact.cop_y)
    return spec


def robot(model: pin.Model) -> Any:
    """A native ``Robot`` (the model alone, with the algorithms the tests compare) built from ``model``."""
    return load().Robot(model_spec(model))


#: The matrix fields of a ``DynamicsSnapshot`` that the native snapshot carries under the same names.
SNAPSHOT_MATRICES: tuple[str, ...] = (
    "jbar_c_t", "lambda_c", "jbar_c_t_s", "j_phi", "j_jbar_c", "s_phi", "t_tasks", "t_w", "grasp",
)  # fmt: skip
#: Backends of the controller: the native core (C++) or the Python reference.
BACKENDS: tuple[str, ...] = ("native", "python")
#: proxsuite's QPSolverOutput names in the order of its C++ enum (the native step reports the index).
QP_STATUS_NAMES: tuple[str, ...] = (
    "PROXQP_SOLVED",
    "PROXQP_MAX_ITER_REACHED",
    "PROXQP_PRIMAL_INFEASIBLE",
    "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE",
    "PROXQP_DUAL_INFEASIBLE",
    "PROXQP_NOT_RUN",
)


def settings_spec(settings: Any) -> Any:
    """The native ``Settings`` of a ``step.ControllerSettings``."""
    out = load().Settings()
    for name in (
        "decomposition",
        "resolution",
        "wrench_cost",
        "wrench_scale",
        "qp_eps_abs",
        "qp_max_iter",
        "capture_gain",
        "capture_margin",
        "joint_limit_kp",
        "joint_limit_kv",
        "joint_limit_margin",
    ):
        setattr(out, name, getattr(settings, name))
    return out


class NativeBackend:
    """The native core's controller for one task and contact set: the non-RT snapshot and the RT step.

    ``WholeBodyController`` (``step.py``) owns one when ``settings.backend == "native"`` and hands its ticks
    to it; its inputs are what the Python step takes, its outputs the same numbers in flat buffers.
    """

    def __init__(
        self,
        model: pin.Model,
        tasks: Sequence[Task],
        contacts: Sequence[PlaneContact],
        torque_limit: np.ndarray,
        task_weights: Sequence[float],
        contact_weight: float,
        settings: Any,
    ) -> None:
        native = load()
        spec = native.ControllerSpec()
        spec.model = model_spec(model)
        spec.tasks = [task_spec(t) for t in tasks]
        spec.contacts = [contact_spec(c) for c in contacts]
        spec.torque_limit = np.asarray(torque_limit, dtype=float)
        spec.joint_lower = model.lowerPositionLimit[7:].copy()  # the actuated joints' ranges [rad]
        spec.joint_upper = model.upperPositionLimit[7:].copy()
        spec.task_weights = [float(h) for h in task_weights]
        spec.contact_weight = float(contact_weight)
        spec.settings = settings_spec(settings)
        self.core = native.Controller(spec)
        self.tasks = tuple(tasks)
        self.targets = np.empty(self.core.target_size)  # the last packed targets (the step reads them)
        offsets = self.core.target_offsets()
        self._slots = [
            _TargetSlots(self.targets, task, offsets[4 * i : 4 * i + 4]) for i, task in enumerate(self.tasks)
        ]
        self._packed: list[object | None] = [None] * len(self.tasks)  # the TaskTarget each task's slots hold
        #: The sequence of targets packed last (the state encoder reuses the flat vector for the same list).
        self.packed_targets: object | None = None
        #: Offsets of torque, torque_raw, reference, xdd_opt, amendment, errors, contact_wrench,
        #: contact_margin and the size of a step's output buffer.
        self.step_offsets = tuple(self.core.step_offsets())
        #: The output buffer of the last tick (``StepOutput``'s arrays are views into it), None before one:
        #: the state encoder reads it with the RT state that tick left in the core.
        self.output: np.ndarray | None = None
        self._adopted: tuple[object, Any] | None = None  # (a Python-made snapshot, its native handle)

    # ---- snapshots
    def snapshot(self, q: np.ndarray, tick: int, resolution: str, task_slices: tuple[slice, ...]) -> Any:
        """The native snapshot at q as a ``DynamicsSnapshot`` (``native``: its handle)."""
        return self.wrap(self.core.snapshot(np.asarray(q, dtype=float), tick, resolution), task_slices)

    def snapshot_soon(
        self, q: np.ndarray, tick: int, resolution: str, task_slices: tuple[slice, ...]
    ) -> Callable[[], Any]:
        """Start the snapshot at q on the native core's own non-RT thread (``native/nonrt_thread.hpp``) and
        return the function that waits for it: the caller's Python work overlaps the computation."""
        self.core.snapshot_begin(np.asarray(q, dtype=float), tick, resolution)
        return lambda: self.wrap(self.core.snapshot_end(), task_slices)

    @staticmethod
    def wrap(handle: Any, task_slices: tuple[slice, ...]) -> Any:
        """A native snapshot handle as a ``DynamicsSnapshot`` (:class:`NativeSnapshot`: its matrices are
        views of the handle's, made when first read)."""
        return NativeSnapshot(handle, task_slices)

    def handle(self, snap: Any) -> Any:
        """The native copy of ``snap``: its own, or adopted once from its arrays (Python's, a worker's)."""
        if snap.native is not None:
            return snap.native
        if self._adopted is not None and self._adopted[0] is snap:
            return self._adopted[1]
        copy = load().DynamicsSnapshot()
        copy.tick = int(snap.tick)
        copy.q = np.asarray(snap.q, dtype=float)
        for name in SNAPSHOT_MATRICES:
            setattr(copy, name, np.asarray(getattr(snap, name), dtype=float))
        copy.lambdas = [np.asarray(m, dtype=float) for m in snap.lambdas]
        copy.task_full_rank = [bool(f) for f in snap.task_full_rank]
        copy.w_rank = int(snap.w_rank)
        copy.compute_ns = int(snap.compute_ns)
        handle = self.core.adopt(copy)
        self._adopted = (snap, handle)
        return handle

    # ---- targets and values
    def values(self, flat: np.ndarray) -> list[np.ndarray]:
        """Part values in the flat layout of a target's value slots → one array per part (rotations 3 × 3)."""
        out, at = [], 0
        for task in self.tasks:
            for part in task.parts:
                if part.rotational:
                    out.append(flat[at : at + 9].reshape(3, 3))
                    at += 9
                else:
                    out.append(flat[at : at + part.dim])
                    at += part.dim
        return out

    def pack(self, targets: Sequence[Any]) -> np.ndarray:
        """Targets (``TaskTarget`` per task) into the flat vector of native/tasks.hpp's TargetLayout.

        Each task's slots are views into that vector, made once; a task whose target is the very object
        packed there last time is skipped (``TaskTarget`` is frozen and nothing writes into its arrays: the
        target generator hands the same object while a task does not move).

        Raises:
            WbcError: For a target count other than the task count, or a target that does not fit its task.
        """
        if len(targets) != len(self._slots):
            raise WbcError(f"{len(targets)} targets for {len(self._slots)} tasks")
        packed = self._packed
        for i, target in enumerate(targets):
            if target is not packed[i]:
                packed[i] = None
                self._slots[i].fill(target)
                packed[i] = target
        self.packed_targets = targets
        return self.targets


#: How each matrix field of a ``DynamicsSnapshot`` reads from a native handle.
_LAZY_FIELDS: dict[str, Callable[[Any], Any]] = {
    "q": lambda h: np.asarray(h.q),
    **{name: operator.attrgetter(name) for name in SNAPSHOT_MATRICES},
    "lambdas": lambda h: tuple(h.lambdas),
    "task_full_rank": lambda h: tuple(bool(f) for f in h.task_full_rank),
    "w_rank": lambda h: int(h.w_rank),
}


class NativeSnapshot(DynamicsSnapshot):
    """A ``DynamicsSnapshot`` over a native handle. ``tick``, ``compute_ns``, ``task_slices`` and ``native``
    are set at once; every other field is read from the handle when first asked for and kept (a view of the
    handle's matrix): the RT tick on the native backend reads none of them, and making them all costs
    ~30 µs a snapshot in Python. Equal, printable, pickled and flattened (``snapshot_codec.py``) as any
    ``DynamicsSnapshot``."""

    def __init__(self, handle: Any, task_slices: tuple[slice, ...]) -> None:
        put = object.__setattr__  # the dataclass is frozen
        put(self, "native", handle)
        put(self, "task_slices", task_slices)
        put(self, "tick", int(handle.tick))
        put(self, "compute_ns", int(handle.compute_ns))

    def __getattr__(self, name: str) -> Any:  # only called for a field not read yet
        read = _LAZY_FIELDS.get(name)
        if read is None or "native" not in self.__dict__:
            raise AttributeError(name)
        value = read(self.__dict__["native"])
        object.__setattr__(self, name, value)
        return value

    @property
    def qp_terms(self) -> tuple[np.ndarray, ...]:  # a property: the dataclass has a class default for it
        terms = self.__dict__.get("_qp_terms")
        if terms is None:
            h = self.__dict__["native"]
            terms = (h.t_rho, h.e, h.pe, h.epe, h.c_contact, h.wt)
            object.__setattr__(self, "_qp_terms", terms)
        return terms

    def __reduce__(self) -> Any:  # pickled as the plain DynamicsSnapshot it reads as (without the handle)
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(DynamicsSnapshot)}
        values["native"] = None
        return (DynamicsSnapshot, tuple(values.values()))


class _TargetSlots:
    """One task's slots in the flat target vector: views for its part values (a rotation as 3 × 3,
    row-major), ẋ_d, ẍ_d and, for a force task, F* (NaN: none given)."""

    def __init__(self, flat: np.ndarray, task: Task, offsets: Sequence[int]) -> None:
        values, velocity, acceleration, force = offsets
        self.name = task.name
        self.values: list[np.ndarray] = []
        for part in task.parts:
            size = 9 if part.rotational else part.dim
            slot = flat[values : values + size]
            self.values.append(slot.reshape(3, 3) if part.rotational else slot)
            values += size
        self.velocity = flat[velocity : velocity + task.full_dim]
        self.acceleration = flat[acceleration : acceleration + task.full_dim]
        self.force = flat[force : force + task.dim] if task.is_force else None

    def fill(self, target: Any) -> None:
        """Copy ``target`` (a ``TaskTarget``) into the slots."""
        try:
            for slot, value in zip(self.values, target.values, strict=True):
                slot[...] = value
            self.velocity[...] = target.velocity
            self.acceleration[...] = target.acceleration
            if self.force is not None:
                self.force[...] = math.nan if target.force is None else target.force
        except ValueError as exc:
            raise WbcError(f"the target of task {self.name!r} does not fit it ({exc})") from exc
