"""The world as the radio of a lockstep run (pure logic, no I/O).

In lockstep robots do not hear each other over the bus: each answer to a frame carries
what the robot broadcast while answering it (``ActuatorCommand.outbox``), the world hands
every broadcast to its :class:`Radio`, and the radio decides for each receiver, with the
transport fault layer's own pure functions (:class:`~alliance_net.faults.FaultInjector`,
keyed by seed, directive, receiver, sender and the sender's message number), whether it
arrives, how many copies, and at what sim time. The receiver's next frame at or after
that time brings it (``SensorFrame.inbox``), in one order: sent sim time, sender, activity
before event, number. This is how robot simulators model communication (Webots' Emitter
and Receiver, ARGoS' range-and-bearing): the simulator carries it, so its work per step
grows with the team, not with the square of it, and a run is a function of its inputs.

A broadcast waits in the radio for a receiver that is not taking frames (frozen) and
reaches it at its first frame after the thaw; a new start of a robot's agent hears only
what is sent from then on (:meth:`Radio.forget`). With ``range`` set, a broadcast beyond
that many metres from the sender (where both stand when it is sent) is lost.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import Counter
from collections.abc import Iterable, Mapping

from alliance_net.faults import FaultInjector, Origin
from alliance_net.messages import Broadcast, FaultDirective, channel, rank

MAX_WAITING = 20_000
"""Broadcasts kept for one receiver at the most (a robot frozen for a long time); more are
lost and counted (``overflow``)."""

_Entry = tuple[float, float, str, int, int, int, Broadcast]
"""(due sim time, sent sim time, sender, rank (activity, event, allocation), sender's
number, arrival, message)."""


class Radio:
    """What every robot broadcast, on its way to each teammate."""

    def __init__(self, range_m: float | None = None, max_waiting: int = MAX_WAITING) -> None:
        self.range = range_m
        self.max_waiting = max_waiting
        self.counters: Counter[str] = Counter()
        self._faults: dict[str, tuple[FaultDirective, float]] = {}
        self._injectors: dict[str, FaultInjector] = {}
        self._numbers: dict[tuple[str, str], int] = {}
        self._waiting: dict[str, list[_Entry]] = {}
        self._arrival = itertools.count()

    # -- the transport faults in force ----------------------------------------------------

    def apply(self, directive: FaultDirective, now: float) -> None:
        """Put a transport fault in force (or renew it) for every receiver; ``now`` is the
        wall time its lifetime counts from."""
        self._faults[directive.id] = (directive, now)
        for injector in self._injectors.values():
            injector.apply(directive, now)

    def heal(self, ids: Iterable[str] = ()) -> None:
        names = tuple(ids)
        for name in names or tuple(self._faults):
            self._faults.pop(name, None)
        for injector in self._injectors.values():
            injector.heal(names)

    def _injector(self, receiver: str) -> FaultInjector:
        injector = self._injectors.get(receiver)
        if injector is None:
            injector = self._injectors[receiver] = FaultInjector(receiver)
            for directive, applied in self._faults.values():
                injector.apply(directive, applied)
        return injector

    # -- sending and delivering -----------------------------------------------------------

    def send(
        self,
        sender: str,
        message: Broadcast,
        sent: float,
        receivers: Iterable[str],
        now: float,
        where: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        """``sender`` broadcast ``message`` while answering its frame at sim time ``sent``;
        ``receivers`` are the robots that could hear it, ``now`` the wall time (for the
        faults' lifetimes), ``where`` the robots' positions (for the range)."""
        event = rank(message)
        key = f"robot/{sender}/{channel(message)}"
        n = self._numbers[(sender, key)] = self._numbers.get((sender, key), 0) + 1
        origin = Origin(sender, n, sent)
        home = where.get(sender) if where is not None and self.range is not None else None
        for receiver in receivers:
            if receiver == sender:
                continue
            if home is not None and where is not None and self.range is not None:
                there = where.get(receiver)
                if there is not None and math.dist(home, there) > self.range:
                    self.counters["out_of_range"] += 1
                    continue
            injector = self._injector(receiver)
            if not injector.in_force:
                self._queue(receiver, (sent, sent, sender, event, n, next(self._arrival), message))
                continue
            copies = injector.plan(key, sender, now, origin, lockstep=True)
            if not copies:
                self.counters["lost_to_faults"] += 1
                continue
            for c in copies:
                # a delay in wall seconds means sim seconds here: lockstep has no wall time
                due = c.due_sim if c.due_sim is not None else sent + c.delay
                self._queue(receiver, (due, sent, sender, event, n, next(self._arrival), message))

    def _queue(self, receiver: str, entry: _Entry) -> None:
        waiting = self._waiting.setdefault(receiver, [])
        if len(waiting) >= self.max_waiting:
            self.counters["overflow"] += 1
            return
        heapq.heappush(waiting, entry)

    def deliver(self, receiver: str, sim_time: float) -> tuple[Broadcast, ...]:
        """What reaches ``receiver`` in its frame at ``sim_time``: every copy due by then,
        in the order it applies them."""
        waiting = self._waiting.get(receiver)
        if not waiting:
            return ()
        due: list[_Entry] = []
        while waiting and waiting[0][0] <= sim_time + 1e-9:
            due.append(heapq.heappop(waiting))
        if not due:
            return ()
        due.sort(key=lambda e: e[1:6])
        self.counters["delivered"] += len(due)
        return tuple(e[6] for e in due)

    def waiting(self, receiver: str) -> int:
        """Copies on their way to ``receiver``."""
        return len(self._waiting.get(receiver, ()))

    def forget(self, receiver: str) -> None:
        """``receiver`` starts afresh (a new start of its agent, or its body left the
        world): nothing sent before reaches it."""
        self._waiting.pop(receiver, None)
