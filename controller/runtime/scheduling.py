"""Linux scheduling of the loop's threads and worker: SCHED_FIFO, nice values, CPU pinning.

All best effort: each function returns what it obtained, or why not, as text for the status line; an
unprivileged user (no CAP_SYS_NICE) gets a normal-priority loop that still runs.
"""

from __future__ import annotations

import ctypes
import os
import sys

PR_SET_TIMERSLACK = 29  # linux/prctl.h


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
    """SCHED_FIFO priority ``fifo`` (1–99; None or 0: none) and/or ``nice`` for thread ``tid``, each on its
    own: a refused FIFO still leaves the nice value.

    Returns:
        (policy obtained, error text or "").
    """
    obtained: list[str] = []
    refused: list[str] = []
    if fifo:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(fifo))
            obtained.append(f"SCHED_FIFO {fifo}")
        except (AttributeError, OSError) as exc:
            refused.append(f"SCHED_FIFO {fifo}: {exc}")
    if nice:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
            obtained.append(f"nice {nice}")
        except (AttributeError, OSError) as exc:
            refused.append(f"nice {nice}: {exc}")
    policy = ", ".join(obtained) or "normal"
    if refused:
        why = "; ".join(refused)
        return f"{policy} (refused {why})", f"cannot set {why}"
    return policy, ""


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


def set_timer_slack(ns: int) -> str:
    """Set the calling thread's timer slack [ns] (Linux ``prctl(PR_SET_TIMERSLACK)``, no privilege needed).

    The slack is how late the kernel may fire a sleeping thread's timer, 50 µs by default: a
    ``time.sleep(0)`` then takes ~56 µs off the CPU (measured here), so a loop that "busy-waits" on it
    actually sleeps ~87 % of its wait in 50 µs naps and may wake late. At 1 ns it returns in ~7 µs and the
    thread stays on its CPU. Returns "" on success, else why not.
    """
    if not sys.platform.startswith("linux"):
        return f"timer slack not set: {sys.platform} is not Linux"
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(max(1, int(ns))), 0, 0, 0) != 0:
            return f"timer slack {ns} ns refused: {os.strerror(ctypes.get_errno())}"
    except (AttributeError, OSError) as exc:
        return f"timer slack not set: {exc}"
    return ""
