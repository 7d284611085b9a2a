"""The non-RT side as a worker process: its own interpreter, its own GIL, the other core.

Three shared-memory segments, all created (and unlinked) by the RT process:

- *state*: a seqlock over [tick, method, q (nq)] — the RT side writes it every tick (the method index into
  ``scenario.METHODS``: the snapshot follows a live method switch, e.g. to ``pinv``);
- *snapshot*: a seqlock over a flattened ``DynamicsSnapshot`` (``snapshot_codec.py``) — the worker writes;
- *control*: flags (stop, ready, failed) and the worker's error text — no locks, single writer per flag.

Beside them a pipe: after each snapshot the worker writes one byte to it (non-blocking; a full pipe drops
the byte, which is harmless), so that :meth:`NonRtProcess.wait_for` can block in ``select`` until the next
snapshot instead of spinning. The RT side drains it before each wait; it never reads it otherwise.

The worker is started with the ``spawn`` method (never ``fork``: a forked copy of a process with threads,
MuJoCo and later a Zenoh session is unsafe), ignores SIGINT (Ctrl-C stops it through the stop flag, via the
RT process), and exits by itself if its parent disappears.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import select
import signal
import threading
import time
import traceback
from multiprocessing import shared_memory
from multiprocessing.connection import Connection

import numpy as np
from numpy.typing import NDArray

from controller.baselines.methods import METHODS
from controller.runtime.exchange import SeqlockBuffer
from controller.runtime.nonrt import NonRtError, wait_for_snapshot
from controller.runtime.scheduling import renice
from controller.runtime.snapshot_codec import SnapshotChannel, SnapshotCodec
from controller.scenarios.source import AssemblySource
from controller.wbc.dynamics import DynamicsSnapshot

#: Sleep of the idle worker between looks at the posted state [s].
IDLE_POLL_S = 5e-5

Array = NDArray[np.float64]

_STOP, _READY, _FAILED, _PARENT = 0, 1, 2, 3  # int64 slots of the control segment
_FLAG_BYTES = 64
_MESSAGE_BYTES = 4096
#: How long :meth:`NonRtProcess.start` waits for the worker's first snapshot [s] (imports + model build).
START_TIMEOUT_S = 60.0


class _Control:
    """Flags and an error message in shared memory."""

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        self.shm = shm
        self.owner = owner
        self.flags: NDArray[np.int64] = np.ndarray((4,), dtype=np.int64, buffer=shm.buf, offset=0)
        self.text: NDArray[np.uint8] = np.ndarray(
            (_MESSAGE_BYTES,), np.uint8, buffer=shm.buf, offset=_FLAG_BYTES
        )

    @classmethod
    def create(cls) -> _Control:
        control = cls(shared_memory.SharedMemory(create=True, size=_FLAG_BYTES + _MESSAGE_BYTES), True)
        control.flags[:] = 0
        control.flags[_PARENT] = os.getpid()
        return control

    def fail(self, message: str) -> None:
        data = message.encode("utf-8", "replace")[-_MESSAGE_BYTES:]
        self.text[:] = 0
        self.text[: len(data)] = np.frombuffer(data, dtype=np.uint8)
        self.flags[_FAILED] = 1  # after the message: the reader checks the flag first

    def message(self) -> str:
        return self.text.tobytes().rstrip(b"\0").decode("utf-8", "replace")

    def close(self) -> None:
        del self.flags, self.text
        self.shm.close()
        if self.owner:
            self.shm.unlink()


def _pause(control: _Control, seconds: float) -> None:
    """Sleep ``seconds`` [s] in short steps, returning early when the stop flag is raised."""
    end = time.monotonic() + seconds
    while not control.flags[_STOP] and (left := end - time.monotonic()) > 0:
        time.sleep(min(left, 0.01))


def _notify(fd: int) -> None:
    """One byte down the notification pipe; a full pipe (the RT side never drains it while it does not
    wait) drops it."""
    try:
        os.write(fd, b"\1")
    except (BlockingIOError, BrokenPipeError):
        pass


def worker_main(
    source: AssemblySource,
    names: tuple[str, str, str],
    nq: int,
    snapshot_size: int,
    delay_s: float,
    notify: Connection | None = None,
) -> None:
    """Entry point of the worker process (spawned by :class:`NonRtProcess`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    notify_fd = -1
    if notify is not None:
        notify_fd = notify.fileno()
        os.set_blocking(notify_fd, False)
    control = _Control(shared_memory.SharedMemory(name=names[2]), owner=False)
    state = snapshots = None
    try:
        parent = int(control.flags[_PARENT])
        state = SeqlockBuffer.attach(names[0], 2 + nq)
        snapshots = SeqlockBuffer.attach(names[1], snapshot_size)
        ctl = source.build().controller
        latest = np.empty(2 + nq)
        while state.read(latest) is None:
            time.sleep(IDLE_POLL_S)
        first = ctl.snapshot(latest[2:].copy(), int(latest[0]), METHODS[int(latest[1])])
        codec = SnapshotCodec(first)
        if codec.size != snapshot_size:
            raise NonRtError(f"worker snapshot layout has {codec.size} values, the RT side {snapshot_size}")
        channel = SnapshotChannel(snapshots, codec)
        channel.publish(first)
        control.flags[_READY] = 1
        if notify_fd >= 0:
            _notify(notify_fd)
        done, idle = latest.copy(), 0  # the posted [tick, method, q] of the last snapshot
        while not control.flags[_STOP]:
            # a new tick, or the same tick re-posted with another q or method (a command moved the sim)
            if state.read(latest) is None or np.array_equal(latest, done):
                idle += 1
                if idle % 2000 == 0 and os.getppid() != parent:
                    return  # orphaned: the RT process is gone
                time.sleep(IDLE_POLL_S)
                continue
            done[:] = latest
            snap = ctl.snapshot(latest[2:].copy(), int(latest[0]), METHODS[int(latest[1])])
            if delay_s > 0:
                _pause(control, delay_s)
            channel.publish(snap)
            if notify_fd >= 0:
                _notify(notify_fd)
    except BaseException:
        control.fail(traceback.format_exc())
        if notify_fd >= 0:
            _notify(notify_fd)  # a waiting RT side sees the failure at once
    finally:
        for buffer in (state, snapshots):
            if buffer is not None:
                buffer.close()
        control.close()


class NonRtProcess:
    """The non-RT loop in a spawned worker process, exchanging through shared-memory seqlocks."""

    def __init__(
        self,
        source: AssemblySource,
        first: DynamicsSnapshot,
        delay_s: float = 0.0,
        nice: int = 0,
        method: int = 0,
    ) -> None:
        """Args:
        source: Builds the same controller in the worker as in the RT process.
        first: A snapshot of this controller at the start state: the RT side uses it until the worker's
            first one arrives, and it fixes the shared layout.
        delay_s: Extra sleep after each computation [s] (emulates a slower non-RT computer).
        nice: Nice value of the worker process, −20…19 (best effort: :attr:`nice_note` says if refused).
        method: Index of the method at start into ``scenario.METHODS`` (its snapshot comes first).
        """
        self._source = source
        self._first = first
        self._current = first
        self._delay_s = delay_s
        self._nice = nice
        self._method = method
        self.nice_note = ""
        self._codec = SnapshotCodec(first)
        self._nq = first.q.size
        self._state_vec = np.empty(2 + self._nq)
        self._process: mp.process.BaseProcess | None = None
        self._buffers: list[SeqlockBuffer] = []
        self._control: _Control | None = None
        self._channel: SnapshotChannel | None = None
        self._wakeup: Connection | None = None  # read end of the worker's notification pipe
        #: Names of the shared-memory segments created by :meth:`start` (all unlinked by :meth:`stop`).
        self.segments: tuple[str, ...] = ()

    def start(self, timeout_s: float = START_TIMEOUT_S) -> None:
        """Spawn the worker and wait until it has published its first snapshot.

        Raises:
            NonRtError: If the worker fails or is not ready within ``timeout_s`` [s].
        """
        state = SeqlockBuffer.create(2 + self._nq)
        snapshots = SeqlockBuffer.create(self._codec.size)
        self._buffers = [state, snapshots]
        self._control = control = _Control.create()
        self.segments = (state.name, snapshots.name, control.shm.name)
        self._channel = SnapshotChannel(snapshots, self._codec)
        self.post_state(self._first.tick, self._first.q, self._method)
        names = (state.name, snapshots.name, control.shm.name)
        context = mp.get_context("spawn")
        self._wakeup, notify = context.Pipe(duplex=False)
        os.set_blocking(self._wakeup.fileno(), False)
        process = context.Process(
            target=worker_main,
            args=(self._source, names, self._nq, self._codec.size, self._delay_s, notify),
            name="wbc-nonrt",
            daemon=True,
        )
        try:
            process.start()
        except BaseException:
            notify.close()
            self.stop()
            raise
        notify.close()  # the worker holds its own copy: its exit closes the pipe
        self._process = process
        self.nice_note = renice(process.pid or 0, self._nice)
        deadline = time.monotonic() + timeout_s
        while not control.flags[_READY]:
            if control.flags[_FAILED] or not process.is_alive() or time.monotonic() > deadline:
                reason = control.message() if control.flags[_FAILED] else "not ready in time or exited"
                self.stop()
                raise NonRtError(f"the non-RT worker did not start ({timeout_s:g} s allowed): {reason}")
            time.sleep(0.01)

    @property
    def native_id(self) -> int:
        """The worker's process id (for scheduling), 0 before start."""
        return (self._process.pid or 0) if self._process is not None else 0

    def post_state(self, tick: int, q: Array, method: int = 0) -> None:
        """RT side: publish the newest configuration (nq,) at ``tick`` and the active method's index into
        ``scenario.METHODS``, whose snapshot the worker computes (never blocks)."""
        vec = self._state_vec
        vec[0] = tick
        vec[1] = method
        vec[2:] = q
        self._buffers[0].write(vec)

    def latest(self) -> DynamicsSnapshot:
        """RT side: the newest complete snapshot (never blocks; the previous one while a write is on)."""
        assert self._channel is not None, "start() first"
        snap = self._channel.poll()
        if snap is not None:
            self._current = snap
        return self._current

    def wait_for(
        self,
        min_tick: int,
        timeout_s: float,
        stopping: threading.Event | None = None,
        newer_than: DynamicsSnapshot | None = None,
    ) -> DynamicsSnapshot | None:
        """RT side: block in ``select`` on the worker's pipe (off the CPU) until a snapshot of tick
        ``min_tick`` or later, other than ``newer_than``, is published; None if ``stopping`` is set meanwhile
        (looked at every ``CHECK_EVERY_S``).

        Raises:
            NonRtError: If the worker failed or exited, or nothing young enough came within ``timeout_s``
                [s].
        """
        assert self._wakeup is not None, "start() first"
        fd = self._wakeup.fileno()
        return wait_for_snapshot(
            lambda: self._drain(fd),  # before the poll: a publish after it leaves a byte to wake on
            self.latest,
            self.check,
            lambda seconds: select.select([fd], [], [], seconds),
            min_tick,
            timeout_s,
            stopping,
            newer_than,
            "worker",
        )

    @staticmethod
    def _drain(fd: int) -> None:
        try:
            while os.read(fd, 4096):
                pass
        except BlockingIOError:
            pass

    @property
    def busy_polls(self) -> int:
        """Polls that overlapped a write on every try (the RT side kept the previous snapshot)."""
        return self._channel.busy_polls if self._channel is not None else 0

    def check(self) -> None:
        """Raise :class:`NonRtError` if the worker failed or exited."""
        control, process = self._control, self._process
        if control is None or process is None:
            return
        if control.flags[_FAILED]:
            raise NonRtError(f"the non-RT worker failed:\n{control.message()}")
        if not process.is_alive():
            raise NonRtError(f"the non-RT worker exited (exit code {process.exitcode})")

    def stop(self) -> None:
        """Stop and join the worker, release the shared memory (idempotent)."""
        if self._control is not None:
            self._control.flags[_STOP] = 1
        if self._process is not None:
            self._process.join(timeout=5.0)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join(timeout=5.0)
            self._process.close()
            self._process = None
        for buffer in self._buffers:
            buffer.close()
            buffer.unlink()
        self._buffers = []
        self._channel = None
        if self._wakeup is not None:
            self._wakeup.close()
            self._wakeup = None
        if self._control is not None:
            self._control.close()
            self._control = None
