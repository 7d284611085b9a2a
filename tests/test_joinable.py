"""A stop that a signal interrupted still waits for the RT thread (controller/runtime/joinable.py).

A SIGTERM or Ctrl-C raised into the main thread's wait for the loop used to mark the running RT thread as
ended (CPython 3.11's ``Thread.join``); the controller then finalised the interpreter under it and aborted
(exit −6). Here the interrupt is a SIGALRM whose handler raises, as ``serve.run``'s SIGTERM handler does.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

import pytest

from controller.runtime.control_loop import ControlLoop
from controller.runtime.joinable import JoinableThread
from controller.runtime.loop_options import LoopOptions

ALARM_S = 0.2  # [s] when the interrupt lands, inside a wait of WAIT_S
WAIT_S = 5.0  # [s]


class Interrupted(Exception):
    pass


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Interrupted


@contextmanager
def alarm(after_s: float) -> Iterator[None]:
    """SIGALRM after ``after_s`` [s]; its handler raises :class:`Interrupted` in the main thread."""
    previous = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, after_s)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def _os_thread_exists(native_id: int) -> bool:
    return os.path.exists(f"/proc/self/task/{native_id}")


def test_an_interrupted_join_leaves_the_thread_alive_and_joinable() -> None:
    release = threading.Event()
    thread = JoinableThread(release.wait, "blocked")
    assert thread.join(0.0) and not thread.is_alive()  # not started: nothing to wait for
    thread.start()
    with alarm(ALARM_S), pytest.raises(Interrupted):
        thread.join(WAIT_S)
    assert thread.is_alive() and not thread.join(0.05)  # still running, and a join still waits for it
    release.set()
    assert thread.join(WAIT_S) and not thread.is_alive()


def test_a_stop_after_an_interrupted_wait_ends_the_rt_thread_before_returning() -> None:
    loop = ControlLoop(LoopOptions(nonrt="thread", paced=True, deadline="hard"))
    loop.start()
    try:
        rt = next(t for t in threading.enumerate() if t.name == "wbc-rt")
        assert rt.native_id is not None
        with alarm(ALARM_S), pytest.raises(Interrupted):
            loop.wait(WAIT_S)  # as serve.run's main thread waits, when SIGTERM arrives
        assert _os_thread_exists(rt.native_id)
    finally:
        loop.stop()
    assert not _os_thread_exists(rt.native_id)  # the OS thread is gone, not only marked so
    assert loop.status is not None and loop.status.ticks > 50
