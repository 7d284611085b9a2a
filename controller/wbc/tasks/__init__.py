"""Tasks of the OS-WBC: CoM, frame position/orientation/pose, CoM + orientation, posture, force.

:func:`build_task` turns a validated :class:`~controller.scenarios.spec.TaskSpec` into a :class:`Task`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from controller.errors import ModelError
from controller.wbc.tasks.parts import ComPart, FrameOrientationPart, FramePositionPart, Part, PosturePart
from controller.wbc.tasks.stack import TaskStack
from controller.wbc.tasks.task import COM_KINDS, Task, TaskTarget

__all__ = ["COM_KINDS", "Task", "TaskStack", "TaskTarget", "build_task", "com_task_index"]


def _parts(kind: str, frame_id: Callable[[], int], nv: int) -> tuple[Part, ...]:
    builders: Mapping[str, Callable[[], tuple[Part, ...]]] = {
        "com": lambda: (ComPart(),),
        "position": lambda: (FramePositionPart(frame_id()),),
        "force": lambda: (FramePositionPart(frame_id()),),
        "orientation": lambda: (FrameOrientationPart(frame_id()),),
        "pose": lambda: (FramePositionPart(frame_id()), FrameOrientationPart(frame_id())),
        "com_orientation": lambda: (ComPart(), FrameOrientationPart(frame_id())),
        "posture": lambda: (PosturePart(nv),),
    }
    if kind not in builders:
        raise ModelError(f"unknown task kind {kind!r}; kinds are: {', '.join(builders)}")
    return builders[kind]()


def build_task(
    *,
    name: str,
    kind: str,
    frame: str,
    axes: tuple[int, ...],
    priority: int,
    kp: float,
    kv: float,
    frame_ids: Mapping[str, int],
    nv: int,
    amend: bool = True,
    accel_limit: float | None = None,
) -> Task:
    """Build a task; ``axes`` selects rows of the stacked parts (all rows when empty)."""

    def frame_id() -> int:
        if frame not in frame_ids:
            raise ModelError(
                f"task {name!r}: unknown frame {frame!r}; frames are: {', '.join(sorted(frame_ids))}"
            )
        return frame_ids[frame]

    parts = _parts(kind, frame_id, nv)
    full = sum(p.dim for p in parts)
    rows = tuple(axes) if axes else tuple(range(full))
    return Task(
        name=name,
        kind=kind,
        parts=parts,
        rows=rows,
        priority=priority,
        kp=kp,
        kv=kv,
        amend=amend,
        accel_limit=accel_limit,
        is_force=kind == "force",
        frame=frame,
    )


def com_task_index(tasks: Sequence[Task]) -> int | None:
    """Index of the first task that controls the centre of mass (:data:`COM_KINDS`), None without one."""
    return next((i for i, t in enumerate(tasks) if t.kind in COM_KINDS), None)
