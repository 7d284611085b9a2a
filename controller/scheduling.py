"""Linux scheduling of the loop's threads and worker: SCHED_FIFO, nice values, CPU pinning.

All best effort: each function returns what it obtained, or why not, as text for the status line; an
unprivileged user (no CAP_SYS_NICE) gets a normal-priority loop that still runs.
"""

from __future__ import annotations

import os


def renice(tid: int, nice: int) -> str:
    """Set the nice value of thread/process ``tid``; "" on success or for 0, else why not."""
    if not nice:
        return ""
    try:
        os.setpriority(os.PRIO_PROCESS, tid, nice)
    except OSError as exc:
        return f"nice {nice} refused: {exc}"
    return ""


def prioritise(tid: int, fifo: int | None, nice: int) -> tuple[str, str]:
    """SCHED_FIFO priority ``fifo`` (1–99) and/or ``nice`` for thread ``tid``.

    Returns:
        (policy obtained, error text or "").
    """
    wanted = ", ".join(
        ([f"SCHED_FIFO {fifo}"] if fifo is not None else []) + ([f"nice {nice}"] if nice else [])
    )
    if not wanted:
        return "normal", ""
    try:
        if fifo is not None:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(fifo))
        if nice:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    except (AttributeError, OSError) as exc:
        return f"normal (refused {wanted}: {exc})", f"cannot set {wanted}: {exc}"
    return wanted, ""


def split_cpus() -> tuple[set[int], set[int]] | None:
    """(RT CPUs, non-RT CPUs): the last allowed CPU for the RT thread, the others for the non-RT side.

    None if fewer than two CPUs are available to this process.
    """
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except AttributeError:
        return None
    if len(allowed) < 2:
        return None
    return {allowed[-1]}, set(allowed[:-1])


def pin(tid: int, cpus: set[int]) -> str:
    """Restrict thread/process ``tid`` to ``cpus``; "" on success, else why not."""
    try:
        os.sched_setaffinity(tid, cpus)
    except (AttributeError, OSError) as exc:
        return f"pinning to CPUs {sorted(cpus)} refused: {exc}"
    return ""
