"""A daemon thread whose end is an event of its own, so that waiting for it survives an interrupted wait.

CPython 3.11's ``Thread.join`` cannot be trusted once a signal handler has raised into it (Ctrl-C's
KeyboardInterrupt, or ``serve.run``'s SIGTERM handler): ``_wait_for_tstate_lock``'s ``except`` branch
(bpo-45274) sees the running thread's own lock held, releases it and marks the thread stopped. Every later
``join()`` then returns at once and ``is_alive()`` is False while the thread still runs. For the controller
that meant: SIGTERM landed in the main thread's ``loop.wait(0.25)``, ``ControlLoop.stop()`` "joined" an RT
thread that was still stepping, and the interpreter finalised under it; the RT thread, back from a native
call that had released the GIL, was ended by ``pthread_exit`` through nanobind's ``noexcept`` frames:
``terminate called without an active exception``, exit −6 (3 of 30 stops, core dump, gdb: ``core.step``).

:class:`JoinableThread` sets an event in the thread's own ``finally``: :meth:`join` waits on it, which an
exception from a signal handler interrupts without corrupting anything.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


class JoinableThread:
    """A daemon ``threading.Thread`` running ``target(*args)``, joined by an event it sets when it ends."""

    def __init__(self, target: Callable[..., object], name: str, args: tuple[Any, ...] = ()) -> None:
        self._target, self._args = target, args
        self._ended = threading.Event()
        self._thread = threading.Thread(target=self._main, name=name, daemon=True)

    def _main(self) -> None:
        try:
            self._target(*self._args)
        finally:
            self._ended.set()

    def start(self) -> None:
        """Start the thread (once)."""
        self._thread.start()

    @property
    def native_id(self) -> int | None:
        """The thread's OS id (for scheduling), None before :meth:`start`."""
        return self._thread.native_id

    @property
    def name(self) -> str:
        return self._thread.name

    def join(self, timeout_s: float | None = None) -> bool:
        """Wait until the target has returned (or raised), at most ``timeout_s`` [s]; True if it has.

        An exception raised into this wait (KeyboardInterrupt) propagates and leaves the thread joinable.
        """
        if self._thread.ident is None:  # never started
            return True
        return self._ended.wait(timeout_s)

    def is_alive(self) -> bool:
        """True from :meth:`start` until the target has ended."""
        return self._thread.ident is not None and not self._ended.is_set()
