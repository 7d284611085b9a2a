"""SIGTERM as a clean stop from a controller process's first instant, not only once its node runs.

The studio (``server/cli_studio.py``) and the tests stop a controller with SIGTERM, possibly while it still
starts: Python's own start-up (~50 ms), then the imports of Pinocchio, MuJoCo and Zenoh (~2–3 s). Before
``serve.run`` installs its handler, SIGTERM's default action kills the process (exit −15), and a handler that
raised KeyboardInterrupt into those imports could end it by SIGINT instead (−2: the interrupt lands inside a
C extension's module init). So SIGTERM is *held* (blocked, stays pending) until the handler is in:

- :func:`popen_holding_sigterm` spawns a process with SIGTERM blocked from its first instruction (the signal
  mask survives fork and exec);
- ``wbc-studio controller`` also holds it from ``main()`` (:func:`hold`), for a controller started otherwise;
- ``serve.run`` installs its handler, then :func:`release`: a pending SIGTERM is delivered there and stops
  the start-up cleanly (exit 0).

A controller spawned by :func:`popen_holding_sigterm` also stops with its parent (:func:`stop_with_parent`):
the studio starts it in a session of its own, so a studio killed by SIGKILL, or crashed, left it running —
twice such an orphan, its RT thread busy-waiting at nice −20, starved this 2-vCPU machine for half an hour.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from typing import Any

_TERM = {signal.SIGTERM}
#: Environment variable naming the pid a spawned controller stops with (set by :func:`popen_holding_sigterm`).
PARENT_ENV = "WBC_STOP_WITH_PARENT"
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def hold() -> None:
    """Block SIGTERM in the calling thread (it stays pending until :func:`release`)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, _TERM)


def release() -> None:
    """Unblock SIGTERM in the calling thread; a pending one is delivered now."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _TERM)


def popen_holding_sigterm(args: list[str], **kwargs: Any) -> subprocess.Popen[Any]:
    """``subprocess.Popen(args, **kwargs)`` with SIGTERM blocked in the child from its start.

    The child must :func:`release` it (``wbc-studio controller`` does, in ``serve.run``), and it gets a
    SIGTERM when this process dies (:data:`PARENT_ENV`, see :func:`stop_with_parent`). Other threads of
    this process are unaffected; this thread's mask is restored before returning.
    """
    given = kwargs.pop("env", None)
    env = dict(os.environ if given is None else given)
    env[PARENT_ENV] = str(os.getpid())
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _TERM)
    try:
        return subprocess.Popen(args, env=env, **kwargs)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def stop_with_parent() -> bool:
    """If :data:`PARENT_ENV` names a pid, SIGTERM this process when that parent dies; True if armed.

    Linux's ``prctl(PR_SET_PDEATHSIG, SIGTERM)``: the kernel sends it when the parent thread that spawned us
    exits, however it ends (the studio spawns from its main thread). A parent already gone before the call
    is caught by comparing ``getppid()``: the SIGTERM is then sent at once. Either way it is a clean stop,
    also during start-up, since SIGTERM is held until ``serve.run`` releases it. Elsewhere: False, nothing.
    """
    parent = os.environ.get(PARENT_ENV, "")
    if not parent.isdigit() or not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        return False
    if os.getppid() != int(parent):  # the parent died before the prctl
        os.kill(os.getpid(), signal.SIGTERM)
    return True
