"""Child-process halves of the seqlock hammer tests (a light module: spawned children import only numpy)."""

from __future__ import annotations

import time

import numpy as np

from controller.runtime.exchange import SeqlockBuffer

PAYLOAD = 200_000  # [float64 values] 1.6 MB: a write takes ~0.1 ms, long enough to be overlapped
#: Pause between writes [s] (~0.15 ms with the sleep's overshoot): a reader copying the payload as fast as
#: the writer writes it would otherwise almost never find a quiet window (seqlock readers retry, not block).
WRITE_GAP_S = 1e-4


def write_loop(name: str, seconds: float) -> None:
    """Write ever-increasing uniform payloads into segment ``name`` for ``seconds`` [s]."""
    buffer = SeqlockBuffer.attach(name, PAYLOAD)
    end = time.monotonic() + seconds
    value = 0.0
    while time.monotonic() < end:
        value += 1.0
        buffer.write_with(lambda payload, v=value: payload.fill(v))
        time.sleep(WRITE_GAP_S)
    buffer.close()


def read_loop(name: str, seconds: float, result_name: str) -> None:
    """Read segment ``name`` for ``seconds`` [s]; write (accepted, torn, last value) into ``result_name``."""
    buffer = SeqlockBuffer.attach(name, PAYLOAD)
    result = SeqlockBuffer.attach(result_name, 3)
    out = np.empty(PAYLOAD)
    accepted = torn = 0
    last = -1.0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if buffer.read(out) is not None:
            accepted += 1
            if out[0] != out[-1] or not np.all(out == out[0]) or out[0] < last:
                torn += 1
            last = out[0]
    result.write(np.array([accepted, torn, last]))
    result.close()
    buffer.close()
