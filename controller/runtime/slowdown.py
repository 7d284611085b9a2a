"""Why the loop runs slower than real time, in words: the cause of a status window's slowdown.

The wall time a window of n ticks lost against real time (wall − n·Δt) goes to one of three places, each
summed over the window's ticks from the tick ring (``timing.py``):

- **waiting for the dynamics snapshot** — time the RT thread blocked for a young enough snapshot (the soft
  deadline, ``LoopOptions.deadline``): the non-RT side is slower than the ticks need;
- **long ticks** — the part of each tick beyond one period Δt, waits excluded (the controller step, the sim
  step and the hooks take longer than 1 ms; a tick preempted by other programs counts here too);
- **off the CPU between ticks** — the rest: the RT thread started its ticks late although they were short
  (other programs took its CPU; re-syncs).

The largest share names the cause. A window at :data:`SLOW_RTF` of real time or faster is not slowed.
:data:`CAUSES` is the list the config reply carries (the state record's ``slowdown`` indexes it), and
:func:`slowdown_text` the sentence both the controller's status line and the studio show.
"""

from __future__ import annotations

import math

#: A window at this real-time factor or above is not slowed [-].
SLOW_RTF = 0.98
#: Cause codes, in the order of the state record's ``slowdown`` field (0: not slowed).
CAUSES: tuple[str, ...] = ("none", "snapshot", "long_ticks", "off_cpu")
NONE, SNAPSHOT, LONG_TICKS, OFF_CPU = range(len(CAUSES))


def slowdown_cause(rtf: float, lost_s: float, wait_s: float, long_s: float) -> int:
    """The cause code of a window.

    Args:
        rtf: Simulated time over wall time in the window [-].
        lost_s: Wall time the window lost against real time [s].
        wait_s: Time the RT thread blocked for snapshots in the window [s].
        long_s: Sum over the window's ticks of their time beyond one period, waits excluded [s].
    """
    if not rtf < SLOW_RTF:  # NaN (no window) is not slowed either
        return NONE
    rest = lost_s - wait_s - long_s
    if wait_s >= long_s and wait_s >= rest:
        return SNAPSHOT
    if long_s >= rest:
        return LONG_TICKS
    return OFF_CPU


def _percent(share: float) -> str:
    return f"{100.0 * share:.0f} %" if math.isfinite(share) else "an unmeasured share"


def slowdown_text(
    rtf: float,
    cause: int,
    nonrt_p50_ms: float,
    tick_p99_ms: float,
    rt_cpu_share: float,
    period_ms: float = 1.0,
) -> str:
    """ "slowed to 0.42× real time: waiting for the dynamics snapshot (non-RT p50 13 ms)", or "" when the
    window was not slowed (``cause`` 0 or unknown).

    Args:
        rtf: Real-time factor of the window [-].
        cause: Index into :data:`CAUSES`.
        nonrt_p50_ms: Median compute time of the window's snapshots [ms] (wall time in the non-RT side).
        tick_p99_ms: 99th percentile of the window's tick times, waits excluded [ms].
        rt_cpu_share: CPU time of the RT thread over the window's wall time [-].
        period_ms: One tick's period Δt [ms].
    """
    if cause == SNAPSHOT:
        why = f"waiting for the dynamics snapshot (non-RT p50 {nonrt_p50_ms:.1f} ms)"
    elif cause == LONG_TICKS:
        why = (
            f"ticks take longer than {period_ms:g} ms (tick p99 {tick_p99_ms:.2f} ms, RT thread on a CPU "
            f"{_percent(rt_cpu_share)} of the time)"
        )
    elif cause == OFF_CPU:
        why = f"the RT thread is off the CPU between ticks (on it {_percent(rt_cpu_share)} of the time)"
    else:
        return ""
    return f"slowed to {rtf:.2f}× real time: {why}"
