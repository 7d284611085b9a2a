"""Lock-free latest-value exchange between the RT and the non-RT side (paper Fig. 2, design.md §6).

Two carriers, one rule: the writer publishes whole values, the reader takes the newest one and never waits.

- :class:`Latest` — threads of one process. The value is an immutable object (a frozen
  ``DynamicsSnapshot``); publishing is one reference assignment, which CPython makes atomic, so a reader
  sees either the old object or the new one, never a mix.
- :class:`SeqlockBuffer` — processes. A float64 payload in :mod:`multiprocessing.shared_memory` guarded by
  a sequence counter (a seqlock): the single writer makes the counter odd, writes, makes it even again;
  a reader copies the payload between two reads of the counter and accepts the copy only if both reads
  are equal and even. A reader never blocks: after a few failed tries it reports "nothing new" and the
  caller keeps its previous value.

Memory ordering: the seqlock relies on x86-64's total store order (stores become visible in program
order, loads are not reordered with loads) and on the 8-byte counter being aligned (atomic load/store).
CPython offers no memory fences, so :class:`SeqlockBuffer` refuses to run on other architectures; use
threads there.
"""

from __future__ import annotations

import platform
from collections.abc import Callable
from multiprocessing import shared_memory
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from controller.errors import WbcError

Array = NDArray[np.float64]
T = TypeVar("T")

#: Machines whose store/load ordering makes the fence-free seqlock correct.
SEQLOCK_MACHINES: tuple[str, ...] = ("x86_64", "AMD64", "amd64")
#: Bytes before the payload: the counter at offset 0, padded to a cache line so the payload's first
#: line is not shared with the counter.
_HEADER_BYTES = 64
#: Read attempts before :meth:`SeqlockBuffer.read` gives up for this call.
DEFAULT_TRIES = 3


class ExchangeError(WbcError):
    """Misuse of an exchange: wrong payload size, unsupported machine, unknown segment."""


class Latest(Generic[T]):
    """The newest value of type T, shared between threads of one process.

    The value must be immutable (a frozen dataclass, a tuple of read-only arrays): readers keep
    references to it after a newer one is published.
    """

    __slots__ = ("_value",)

    def __init__(self, initial: T) -> None:
        """Args:
        initial: The value readers see before the first :meth:`publish`.
        """
        self._value = initial

    def publish(self, value: T) -> None:
        """Make ``value`` the newest value (one reference assignment; never blocks)."""
        self._value = value

    def read(self) -> T:
        """The newest value (one reference load; never blocks)."""
        return self._value


class SeqlockBuffer:
    """A seqlock-guarded float64 payload in shared memory: one writer process, any number of readers.

    Create it in one process (:meth:`create`), pass :attr:`name` and :attr:`size` to the other process,
    which calls :meth:`attach`. The creator calls :meth:`unlink` when every user has closed it.
    """

    def __init__(self, shm: shared_memory.SharedMemory, size: int, owner: bool) -> None:
        """Use :meth:`create` or :meth:`attach`.

        Args:
            shm: The shared-memory segment (at least header + 8·size bytes).
            size: Payload length [float64 values].
            owner: True for the creating process (the one that unlinks).
        """
        if platform.machine() not in SEQLOCK_MACHINES:
            raise ExchangeError(
                f"the shared-memory seqlock needs x86-64 store ordering; this machine is "
                f"{platform.machine()!r}; allowed: {', '.join(SEQLOCK_MACHINES)} "
                "(use nonrt='thread' elsewhere)"
            )
        if shm.size < _HEADER_BYTES + 8 * size:
            raise ExchangeError(f"segment {shm.name!r} holds {shm.size} bytes, {size} values need more")
        self._shm = shm
        self.size = size
        self.owner = owner
        self._seq: NDArray[np.int64] = np.ndarray((1,), dtype=np.int64, buffer=shm.buf, offset=0)
        self.payload: Array = np.ndarray((size,), dtype=np.float64, buffer=shm.buf, offset=_HEADER_BYTES)

    @classmethod
    def create(cls, size: int) -> SeqlockBuffer:
        """A new zeroed segment for ``size`` float64 values (counter 0: "never written")."""
        if size < 1:
            raise ExchangeError(f"a seqlock payload needs at least 1 value, got {size}")
        shm = shared_memory.SharedMemory(create=True, size=_HEADER_BYTES + 8 * size)
        buffer = cls(shm, size, owner=True)
        buffer._seq[0] = 0
        buffer.payload[:] = 0.0
        return buffer

    @classmethod
    def attach(cls, name: str, size: int) -> SeqlockBuffer:
        """Open the segment ``name`` created by another process."""
        try:
            shm = shared_memory.SharedMemory(name=name)
        except FileNotFoundError:
            raise ExchangeError(f"no shared-memory segment {name!r} (was the creator stopped?)") from None
        return cls(shm, size, owner=False)

    @property
    def name(self) -> str:
        """The segment's name, for :meth:`attach`."""
        return self._shm.name

    def version(self) -> int:
        """The counter: even = stable (number of writes × 2), odd = a write is in progress."""
        return int(self._seq[0])

    def write(self, values: Array) -> None:
        """Publish ``values`` (size,). Writer side only; never blocks."""
        self.write_with(lambda payload: np.copyto(payload, values))

    def write_with(self, fill: Callable[[Array], None]) -> None:
        """Publish by letting ``fill`` write the payload in place (avoids an intermediate copy)."""
        seq = self._seq
        start = int(seq[0])
        seq[0] = start + 1  # odd: readers will reject what they copy from now on
        fill(self.payload)
        seq[0] = start + 2  # even again: the new value is complete

    def read(self, out: Array, tries: int = DEFAULT_TRIES) -> int | None:
        """Copy the newest complete payload into ``out`` (size,), never blocking.

        Args:
            out: Destination (size,).
            tries: Attempts before giving up when a write is in progress.

        Returns:
            The version of the copied payload, or None if every attempt overlapped a write (``out`` then
            holds garbage and must not be used).
        """
        seq = self._seq
        for _ in range(tries):
            before = int(seq[0])
            if before & 1:
                continue
            np.copyto(out, self.payload)
            if int(seq[0]) == before:
                return before
        return None

    def close(self) -> None:
        """Release this process's mapping (views into the payload become invalid)."""
        del self._seq, self.payload
        self._shm.close()

    def unlink(self) -> None:
        """Remove the segment from the system (creator only, after :meth:`close`)."""
        if self.owner:
            try:
                self._shm.unlink()
            except FileNotFoundError:
                pass
