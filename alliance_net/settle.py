"""Garbage collection for a process that has finished starting and now runs a loop.

A control loop allocates many short-lived objects every tick (messages, frames, traces),
almost none of them in reference cycles. With Python's default thresholds the cyclic
collector ran every few hundred allocations and, in its older generations, scanned every
object the process made at start-up (modules, the mission, the world) again and again: 22 %
of an agent's active time at 30 robots. :func:`settle` moves what start-up made into the
permanent generation (never scanned) and collects less often.
"""

from __future__ import annotations

import gc

THRESHOLDS = (20_000, 50, 100)
"""Allocations before a young collection, and young collections before the older ones."""


def settle() -> None:
    """Call once, when start-up is over (idempotent enough to call again)."""
    gc.collect()
    gc.freeze()
    gc.set_threshold(*THRESHOLDS)
