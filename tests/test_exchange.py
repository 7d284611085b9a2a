"""The latest-value exchanges never hand out a mix of two updates (hammered from both sides).

- ``Latest`` (threads): a writer thread publishes immutable records as fast as it can while reader threads
  check every record they get is internally consistent, with a 10 µs GIL switch interval to force
  interleavings.
- ``SeqlockBuffer`` (processes): a spawned writer fills a 1.6 MB payload with one value per write while
  this process reads; every accepted read must be uniform. The same run also copies the payload without
  the sequence check and must see torn copies — proof that the hammer really overlaps reads and writes.
  Then the roles swap (this process writes, a spawned reader checks).
- The snapshot codec round-trips a real ``DynamicsSnapshot`` bit for bit into read-only arrays.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import threading
import time
from dataclasses import dataclass, fields

import numpy as np
import pytest

from controller.robot.sim import Sim
from controller.runtime.exchange import ExchangeError, Latest, SeqlockBuffer
from controller.runtime.snapshot_codec import LOCAL_FIELDS, SnapshotChannel, SnapshotCodec
from controller.scenarios.assembly import assemble, load_spec
from controller.wbc.dynamics import DynamicsSnapshot
from tests.hammer import PAYLOAD, WRITE_GAP_S, read_loop, write_loop

HAMMER_MAX_S = 10.0  # [s] upper bound of the in-process hammer until it overlaps a write
HAMMER_S = 1.0  # [s]
MIN_ACCEPTED = 10  # checked reads that must get through [-]


@dataclass(frozen=True)
class _Record:
    serial: int
    values: tuple[int, ...]


def test_latest_reference_swap_is_never_torn() -> None:
    shared: Latest[_Record] = Latest(_Record(0, (0,) * 64))
    stop = threading.Event()
    bad: list[_Record] = []
    reads = [0, 0]

    def write() -> None:
        serial = 0
        while not stop.is_set():
            serial += 1
            shared.publish(_Record(serial, (serial,) * 64))

    def read(slot: int) -> None:
        last = 0
        while not stop.is_set():
            record = shared.read()
            if any(v != record.serial for v in record.values) or record.serial < last:
                bad.append(record)
            last = record.serial
            reads[slot] += 1

    saved = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)
    try:
        threads = [threading.Thread(target=write)] + [
            threading.Thread(target=read, args=(i,)) for i in (0, 1)
        ]
        for t in threads:
            t.start()
        time.sleep(0.5)
        stop.set()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(saved)
    assert not bad
    assert min(reads) > 1000


def test_seqlock_reader_in_this_process_never_sees_a_torn_payload() -> None:
    buffer = SeqlockBuffer.create(PAYLOAD)
    writer = mp.get_context("spawn").Process(target=write_loop, args=(buffer.name, HAMMER_MAX_S + 0.5))
    writer.start()
    try:
        while buffer.version() == 0:  # the child is importing numpy
            time.sleep(0.01)
        out = np.empty(PAYLOAD)
        accepted = busy = torn_accepted = torn_naive = 0
        start = time.monotonic()
        # At least HAMMER_S, and on until the unchecked copy has caught a write in progress (on a quiet
        # machine that can take longer) and a dozen checked reads got through the writer's stream of
        # writes (on a loaded one most reads overlap a write and are refused), at most HAMMER_MAX_S.
        while (now := time.monotonic() - start) < HAMMER_S or (
            (torn_naive == 0 or accepted <= MIN_ACCEPTED) and now < HAMMER_MAX_S
        ):
            version = buffer.read(out)
            if version is None:
                busy += 1
            else:
                accepted += 1
                torn_accepted += not np.all(out == out[0])
                assert version % 2 == 0
            np.copyto(out, buffer.payload)  # the same copy without the sequence check
            torn_naive += not np.all(out == out[0])
    finally:
        writer.terminate()  # it writes for HAMMER_MAX_S; the reader has seen enough
        writer.join()
        buffer.close()
        buffer.unlink()
    assert torn_accepted == 0
    assert accepted > MIN_ACCEPTED
    assert torn_naive > 0, "the hammer never overlapped a write: the test proves nothing"


def test_seqlock_reader_in_another_process_never_sees_a_torn_payload() -> None:
    buffer = SeqlockBuffer.create(PAYLOAD)
    result = SeqlockBuffer.create(3)
    reader = mp.get_context("spawn").Process(target=read_loop, args=(buffer.name, HAMMER_S, result.name))
    reader.start()
    try:
        value = 0.0
        while reader.is_alive():
            value += 1.0
            buffer.write_with(lambda payload, v=value: payload.fill(v))
            time.sleep(WRITE_GAP_S)
        reader.join()
        accepted, torn, last = result.payload
    finally:
        for b in (buffer, result):
            b.close()
            b.unlink()
    assert reader.exitcode == 0
    assert torn == 0
    assert accepted > 10 and 0 < last <= value


def test_seqlock_rejects_a_wrong_size_and_a_missing_segment() -> None:
    with pytest.raises(ExchangeError, match="at least 1 value"):
        SeqlockBuffer.create(0)
    with pytest.raises(ExchangeError, match="no shared-memory segment"):
        SeqlockBuffer.attach("wbc-test-no-such-segment", 4)


@pytest.fixture(scope="module")
def snapshot() -> DynamicsSnapshot:
    spec, robot = load_spec("paper-1")
    ctl = assemble(spec, robot).controller
    return ctl.snapshot(Sim(robot).state().q, tick=7)


def _same(a: DynamicsSnapshot, b: DynamicsSnapshot) -> bool:
    for f in fields(DynamicsSnapshot):
        if f.name in LOCAL_FIELDS:  # the native handle stays in the process that made it
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif isinstance(x, tuple) and x and isinstance(x[0], np.ndarray):
            if not all(np.array_equal(p, r) for p, r in zip(x, y, strict=True)):
                return False
        elif x != y:
            return False
    return True


def test_codec_round_trips_a_snapshot_bit_for_bit(snapshot: DynamicsSnapshot) -> None:
    codec = SnapshotCodec(snapshot)
    decoded = codec.decode(codec.encode(snapshot))
    assert _same(decoded, snapshot)
    assert not decoded.j_phi.flags.writeable and not decoded.lambdas[0].flags.writeable


def test_channel_hands_out_each_snapshot_once(snapshot: DynamicsSnapshot) -> None:
    codec = SnapshotCodec(snapshot)
    buffer = SeqlockBuffer.create(codec.size)
    try:
        channel = SnapshotChannel(buffer, codec)
        assert channel.poll() is None  # never written
        channel.publish(snapshot)
        got = channel.poll()
        assert got is not None and _same(got, snapshot)
        assert channel.poll() is None  # nothing newer
    finally:
        buffer.close()
        buffer.unlink()
