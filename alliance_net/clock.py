"""Wall time, injected: the edges (the agent's silence timeout, the fault layer's delays and
expiries, the world's pacing) read time only through a :class:`Clock`, so that their tests
can run on :class:`~alliance_net.testing.fake_clock.FakeClock` and real fleets on
:class:`WallClock`.

ALLIANCE's own durations (τ, φ, ψ, λ, δ) are not read from any clock: they are in the
sim seconds of the sensor frames, which the decision core is handed tick by tick.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds since some fixed point; never decreases."""
        ...

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass (a fake clock just moves on)."""
        ...


class WallClock:
    """The machine's monotonic clock."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


WALL = WallClock()
"""The one wall clock a process needs."""
