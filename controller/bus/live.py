"""What commands changed and the state record reports: the controller's live settings (RT thread only).

Commands (``commands.py``) run on the RT thread at tick boundaries and are the only writers; the state
encoder (``state_record.py``) reads the same object on the same thread, so nothing here is shared between
threads. Outcomes go to the bus thread through a queue (:attr:`LiveSettings.outcomes`).
"""

from __future__ import annotations

import queue
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Outcome:
    """What happened to a validated command on the RT thread (published as an event by the bus thread).

    Attributes:
        kind: The command kind.
        id: The command's id ("" if none).
        accepted: True if applied.
        message: What was done, or why it was refused.
        allowed: What would be accepted (refusals).
    """

    kind: str
    id: str
    accepted: bool
    message: str
    allowed: str = ""


class LiveSettings:
    """Weights, method and command bookkeeping as changed at run time (the RT thread's view)."""

    def __init__(
        self, task_weights: Sequence[float], contact_weight: float, methods: Sequence[str], method: str
    ) -> None:
        """Args:
        task_weights: h_i per task in priority order (H_i = h_i I).
        contact_weight: h_{m+1}.
        methods: Controller methods, in the order of the config reply (the record carries an index).
        method: The method running now.
        """
        self.task_weights = [float(w) for w in task_weights]
        self.contact_weight = float(contact_weight)
        self.methods = tuple(methods)
        self.method = method
        self.commands_applied = 0  # commands applied so far
        self.refused = 0  # validated commands the RT side could not apply
        self.last_id = b""  # UTF-8 id of the last applied command
        #: q (nq,) of the latest tick, set by the RT thread (a fresh array each tick, replaced, never written
        #: into): where the bus thread's reach check of a target starts (``commands.TargetGate``).
        self.configuration: np.ndarray | None = None
        #: Outcomes of applied or refused commands, for the bus thread to publish as events.
        self.outcomes: queue.SimpleQueue[Outcome] = queue.SimpleQueue()

    @property
    def method_index(self) -> int:
        """Index of the running method in :attr:`methods` (−1 if it is not listed)."""
        return self.methods.index(self.method) if self.method in self.methods else -1

    def applied(self, kind: str, command_id: str, message: str) -> None:
        """Count an applied command and queue its event."""
        self.commands_applied += 1
        self.last_id = command_id.encode()
        self.outcomes.put(Outcome(kind, command_id, True, message))

    def refused_command(self, kind: str, command_id: str, message: str, allowed: str = "") -> None:
        """Count a command the RT side refused (state unchanged) and queue its event."""
        self.refused += 1
        self.outcomes.put(Outcome(kind, command_id, False, message, allowed))
