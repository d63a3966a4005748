"""When to broadcast the current activity: at rate ρ while a behavior set is active."""

from __future__ import annotations


class BroadcastSchedule:
    """Says, tick by tick, whether "r_i works on <task>" is due.

    The first broadcast of an activity goes out at once; then one every 1/ρ seconds
    for as long as the same task stays active. Nothing is sent while idle.
    """

    __slots__ = ("_next", "_period", "_task")

    def __init__(self, rho: float) -> None:
        if not rho > 0.0:
            raise ValueError(f"rho must be positive, got {rho}")
        self._period = 1.0 / rho
        self._next = 0.0
        self._task: str | None = None

    def due(self, now: float, task: str | None) -> bool:
        if task is None:
            self._task = None
            return False
        if task != self._task or now >= self._next:
            self._task = task
            self._next = now + self._period
            return True
        return False
