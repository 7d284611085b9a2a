"""Fall detection: when the simulated robot is down, and why, in words.

A fall is the first of (checked after every simulation step, on the state the tick controlled):

- the centre of mass dropped more than :data:`COM_DROP_M` below its standing height (the height when the
  detector was last reset: the start, or a reset to the standing posture);
- a contact the scenario says holds — every one of its ``[[contacts]]`` — measured not pressing (the robot
  pushes on the environment with less than :data:`NOT_PRESSING_N` along the contact's normal) for more than
  :data:`LOST_AFTER_S`; the contact forces are looked at every :data:`CHECK_EVERY_S` of simulated time
  (~20 µs each time), and a contact counts as not pressing from the first look that finds it so until a look
  finds it pressing again (a press between two looks is not seen). Scenario #2's palm, measured, lifts off
  the wall for ~13 ticks and lands again: a moment, not a fall;
- MuJoCo found the state diverged (NaN, infinite or huge positions, velocities or accelerations, which it then
  resets to the model's qpos0: ``Sim.diverged_at``), or the CoM is not finite.

The detector latches the first fall until :meth:`FallDetector.reset`; ``cause`` says what happened in
words ("left foot lost contact") and ``code`` indexes :attr:`FallDetector.causes`, the list the config
reply carries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controller.robot.sim import Sim

Array = NDArray[np.float64]

#: A fall: the CoM dropped by more than this below its standing height [m].
COM_DROP_M = 0.15
#: A contact presses with less than this along its normal: it does not press [N].
NOT_PRESSING_N = 1.0
#: ... for longer than this: it is lost [s] of simulated time.
LOST_AFTER_S = 0.1
#: The contact forces are looked at this often [s] of simulated time.
CHECK_EVERY_S = 0.01
#: Words for the sides and parts in a contact's name ("lfoot" → "left foot").
_SIDES = {"l": "left", "r": "right"}
_PARTS = ("foot", "sole", "hand", "palm", "knee", "elbow", "shoulder", "hip")


def contact_words(name: str) -> str:
    """A contact's name in words: ``lfoot`` → "left foot", ``r_palm`` → "right palm", else the name."""
    side, rest = name[:1].lower(), name[1:].lstrip("_-").lower()
    if side in _SIDES and rest in _PARTS:
        return f"{_SIDES[side]} {rest}"
    return name


def fall_causes(contacts: Sequence[str], drop_m: float = COM_DROP_M) -> tuple[str, ...]:
    """The causes of a fall in words, in the order of their codes: the CoM's drop, each contact (by name)
    lost, a diverged simulation (the config reply's ``runtime.fall_causes``)."""
    return (
        f"the centre of mass dropped more than {100 * drop_m:.0f} cm",
        *(f"{contact_words(name)} lost contact" for name in contacts),
        "the simulation diverged",
    )


@dataclass(frozen=True)
class Fall:
    """A detected fall.

    Attributes:
        t: Simulated time of the state at which it was detected [s].
        cause: What happened, in words ("left foot lost contact").
        code: Index of the cause in :attr:`FallDetector.causes`.
    """

    t: float
    cause: str
    code: int

    def sentence(self) -> str:
        """ "The robot fell at t = 8.80 s (left foot lost contact)"."""
        return f"The robot fell at t = {self.t:.2f} s ({self.cause})"


class FallDetector:
    """Watches one simulation for a fall (see the module docstring); RT thread or lock-step loop only."""

    def __init__(
        self,
        sim: Sim,
        contacts: Sequence[tuple[str, str]],
        drop_m: float = COM_DROP_M,
        lost_after_s: float = LOST_AFTER_S,
    ) -> None:
        """Args:
        sim: The simulation (its measured contact forces and its divergence record).
        contacts: (name, site frame) of every contact that should hold.
        drop_m: CoM drop below the standing height that is a fall [m].
        lost_after_s: Time a contact may stop pressing before it is a fall [s].
        """
        self.sim = sim
        self.names = tuple(name for name, _ in contacts)
        self.frames = [frame for _, frame in contacts]
        self.drop_m = drop_m
        self.lost_after_s = lost_after_s
        self.causes = fall_causes(self.names, drop_m)
        self._diverged = len(self.causes) - 1
        self.standing_z = math.nan  # [m] CoM height the drop is measured from
        self.fallen: Fall | None = None
        self._since = [math.inf] * len(self.frames)  # [s] since when each contact does not press
        self._next_check = -math.inf  # [s] sim time of the next look at the contact forces

    def reset(self, com_z: float, keep_fall: bool = False) -> None:
        """Standing again with the CoM at height ``com_z`` [m]; ``keep_fall`` keeps a detected fall shown
        (the loop's own reset after a divergence: the user still has to hear of it)."""
        self.standing_z = float(com_z)
        if not keep_fall:
            self.fallen = None
        self._since = [math.inf] * len(self.frames)
        self._next_check = -math.inf

    def check(self, t: float, com: Array) -> Fall | None:
        """Look at the state of simulated time ``t`` [s] with CoM ``com`` (3,) [m] after its step; the new
        fall if one happened now (None otherwise, and always None once a fall is latched)."""
        if self.fallen is not None:
            return None
        code = -1
        if self.sim.diverged_at or not math.isfinite(float(com.sum())):
            code = self._diverged
        elif com[2] < self.standing_z - self.drop_m:
            code = 0
        elif self.frames and t >= self._next_check:
            self._next_check = t + CHECK_EVERY_S - 1e-9
            fz = self.sim.normal_forces(self.frames)  # [N] pressing < 0
            for i, f in enumerate(fz.tolist()):
                if f > -NOT_PRESSING_N:
                    self._since[i] = min(self._since[i], t)
                    if t - self._since[i] > self.lost_after_s:
                        code = 1 + i
                        break
                else:
                    self._since[i] = math.inf
        if code < 0:
            return None
        self.fallen = Fall(float(t), self.causes[code], code)
        return self.fallen
