"""A ``DynamicsSnapshot`` as one flat float64 vector, for the shared-memory seqlock (``exchange.py``).

The layout is taken from a template snapshot of the same controller (tasks and contacts fix every
shape), field by field from the dataclass, so a field the snapshot gains later is carried without
changes here as long as its type is one of: ``int``, ``bool``, a numpy float array, a tuple of float
arrays, a tuple of bools, or static metadata (``task_slices``, copied from the template).

Decoding copies the payload into a fresh private vector, marks it read-only, and hands out views of it:
the snapshot owns its memory and nothing the writer does later can change it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.runtime.exchange import ExchangeError, SeqlockBuffer
from controller.wbc.dynamics import DynamicsSnapshot

Array = NDArray[np.float64]

#: Fields copied from the template instead of transported (they depend only on the task list).
STATIC_FIELDS: tuple[str, ...] = ("task_slices",)
#: Fields that stay in the process that computed the snapshot (the decoded one has None there).
LOCAL_FIELDS: tuple[str, ...] = ("native",)
_KINDS = ("int", "bool", "array", "arrays", "bools")


@dataclass(frozen=True)
class _Field:
    name: str
    kind: str  # one of _KINDS
    offset: int  # [values] into the payload
    shapes: tuple[tuple[int, ...], ...]  # one shape per array ("array": one; "arrays": several)
    size: int  # [values]

    @property
    def parts(self) -> tuple[tuple[int, int, tuple[int, ...]], ...]:
        """(start, stop, shape) of each array of the field in the payload."""
        out, start = [], self.offset
        for shape in self.shapes:
            out.append((start, start + math.prod(shape), shape))
            start += math.prod(shape)
        return tuple(out)


def _classify(name: str, value: Any) -> tuple[str, tuple[tuple[int, ...], ...], int]:
    if isinstance(value, bool | np.bool_):
        return "bool", (), 1
    if isinstance(value, int | np.integer):
        return "int", (), 1
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return "array", (value.shape,), int(value.size)
    if isinstance(value, tuple) and all(isinstance(v, bool | np.bool_) for v in value):
        return "bools", ((len(value),),), len(value)
    if isinstance(value, tuple) and all(isinstance(v, np.ndarray) and v.dtype.kind == "f" for v in value):
        shapes = tuple(v.shape for v in value)
        return "arrays", shapes, sum(math.prod(s) for s in shapes)
    raise ExchangeError(
        f"snapshot field {name!r} has type {type(value).__name__}, which cannot cross shared memory; "
        f"supported: int, bool, float array, tuple of float arrays, tuple of bools, or static {STATIC_FIELDS}"
    )


class SnapshotCodec:
    """Flattens snapshots of one controller configuration to float64 vectors and back."""

    def __init__(self, template: DynamicsSnapshot) -> None:
        """Args:
        template: Any snapshot of the controller; fixes the shapes and the static fields.
        """
        self._static = {name: getattr(template, name) for name in STATIC_FIELDS}
        fields: list[_Field] = []
        offset = 0
        for f in dataclasses.fields(DynamicsSnapshot):
            if f.name in STATIC_FIELDS or f.name in LOCAL_FIELDS:
                continue
            kind, shapes, size = _classify(f.name, getattr(template, f.name))
            fields.append(_Field(f.name, kind, offset, shapes, size))
            offset += size
        self._fields = tuple(fields)
        # decode plan, precomputed because decoding runs on the RT thread: (name, kind, parts)
        self._plan = tuple((f.name, f.kind, f.offset, f.parts) for f in fields)
        #: Payload length [float64 values].
        self.size = offset

    def encode_into(self, snap: DynamicsSnapshot, out: Array) -> None:
        """Write ``snap`` into ``out`` (size,) in place."""
        for f in self._fields:
            value = getattr(snap, f.name)
            if f.kind in ("int", "bool"):
                out[f.offset] = float(value)
            elif f.kind == "array":
                if value.shape != f.shapes[0]:
                    shape, expected = value.shape, f.shapes[0]
                    raise ExchangeError(f"snapshot field {f.name!r}: shape {shape}, expected {expected}")
                out[f.offset : f.offset + f.size].reshape(f.shapes[0])[...] = value
            elif f.kind == "bools":
                out[f.offset : f.offset + f.size] = np.asarray(value, dtype=float)
            else:
                start = f.offset
                for part, shape in zip(value, f.shapes, strict=True):
                    n = math.prod(shape)
                    out[start : start + n].reshape(shape)[...] = part
                    start += n

    def encode(self, snap: DynamicsSnapshot) -> Array:
        """``snap`` as a new vector (size,)."""
        out = np.empty(self.size)
        self.encode_into(snap, out)
        return out

    def decode(self, flat: Array) -> DynamicsSnapshot:
        """A snapshot viewing ``flat`` (size,), which the caller must not modify afterwards (~15 µs)."""
        flat.flags.writeable = False
        values: dict[str, Any] = dict(self._static)
        for name, kind, offset, parts in self._plan:
            if kind == "array":
                start, stop, shape = parts[0]
                values[name] = flat[start:stop].reshape(shape)
            elif kind == "int":
                values[name] = int(flat[offset])
            elif kind == "arrays":
                values[name] = tuple(flat[a:b].reshape(shape) for a, b, shape in parts)
            elif kind == "bools":
                start, stop, _ = parts[0]
                values[name] = tuple(bool(x) for x in flat[start:stop])
            else:
                values[name] = bool(flat[offset])
        return DynamicsSnapshot(**values)


class SnapshotChannel:
    """Snapshots over a :class:`SeqlockBuffer`: the non-RT process publishes, the RT side polls."""

    def __init__(self, buffer: SeqlockBuffer, codec: SnapshotCodec) -> None:
        """Args:
        buffer: A seqlock buffer of ``codec.size`` values.
        codec: The layout of this controller's snapshots.
        """
        if buffer.size != codec.size:
            raise ExchangeError(f"buffer holds {buffer.size} values, the snapshot layout needs {codec.size}")
        self.buffer = buffer
        self.codec = codec
        self._seen = 0  # version of the last snapshot handed out (0: none yet)
        #: Polls that found a write in progress on every try (the RT side kept its previous snapshot).
        self.busy_polls = 0

    def publish(self, snap: DynamicsSnapshot) -> None:
        """Writer side: publish ``snap`` (never blocks)."""
        self.buffer.write_with(lambda payload: self.codec.encode_into(snap, payload))

    def poll(self) -> DynamicsSnapshot | None:
        """Reader side: a snapshot newer than the last one returned, or None (never blocks)."""
        version = self.buffer.version()
        if version == self._seen or version == 0:
            return None
        flat = np.empty(self.codec.size)
        got = self.buffer.read(flat)
        if got is None:
            self.busy_polls += 1
            return None
        if got == self._seen:
            return None
        self._seen = got
        return self.codec.decode(flat)
