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
"""

from __future__ import annotations

import signal
import subprocess
from typing import Any

_TERM = {signal.SIGTERM}


def hold() -> None:
    """Block SIGTERM in the calling thread (it stays pending until :func:`release`)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, _TERM)


def release() -> None:
    """Unblock SIGTERM in the calling thread; a pending one is delivered now."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _TERM)


def popen_holding_sigterm(args: list[str], **kwargs: Any) -> subprocess.Popen[Any]:
    """``subprocess.Popen(args, **kwargs)`` with SIGTERM blocked in the child from its start.

    The child must :func:`release` it (``wbc-studio controller`` does, in ``serve.run``). Other threads of
    this process are unaffected; this thread's mask is restored before returning.
    """
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _TERM)
    try:
        return subprocess.Popen(args, **kwargs)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
