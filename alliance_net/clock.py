"""Time for ALLIANCE: one interface, simulated or wall-clock.

Code above this module takes a :class:`Clock` and never reads the system time for
ALLIANCE timing, so every τ, φ, ψ, λ and δ is in the clock's seconds: sim seconds in
simulation (from the world's clock messages or the sensor frames), real seconds on a
real robot.
"""

from __future__ import annotations

import time
from typing import Protocol

from alliance_net.bus.base import Bus
from alliance_net.messages import Clock as ClockMessage


class Clock(Protocol):
    def now(self) -> float:
        """Seconds since this clock's epoch; never decreases."""
        ...


class WallClock:
    """Real time for real deployments: monotonic seconds since the clock was made."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0


class SimClock:
    """Simulated time as last reported by the world (clock messages or sensor frames).

    Reports that go backwards (reordered or duplicated messages) are ignored, so the
    clock never decreases.
    """

    def __init__(self) -> None:
        self._now = 0.0
        self.steps_seen = 0
        self.stale = 0

    def now(self) -> float:
        return self._now

    def observe(self, sim_time: float) -> None:
        if sim_time >= self._now:
            self._now = sim_time
            self.steps_seen += 1
        else:
            self.stale += 1

    def attach(self, bus: Bus) -> None:
        """Follow the fleet's clock messages on ``bus`` (delivered by its dispatch)."""
        bus.subscribe(bus.keys.clock, ClockMessage, lambda _k, m, _s: self.observe(m.sim_time))
