"""What a fleet's observer follows: sim time, ground truth, who works on what, who is on the
bus, bodies, world events. The launcher, an attached chaos controller and viewers keep one
each."""

from __future__ import annotations

from collections.abc import Collection, Sequence

from alliance_net.bus.base import Bus
from alliance_net.clock import Clock as WallClock
from alliance_net.messages import (
    Activity,
    AgentCrash,
    BusStats,
    Clock,
    WorldControl,
    WorldEvent,
    WorldState,
    WorldTruth,
)

FUTURE_TOLERANCE = 5.0
"""Sim seconds a robot's broadcast may be stamped ahead of the clock this observer has
seen; one stamped later (forged, or a broken clock) shows as unknown, not as working."""
STALE = 2.5
"""Sim seconds after a robot's last activity broadcast that the status line shows it idle
(a robot broadcasts about once a second: one late or lost broadcast is not idleness)."""
FLEET_ROLES = ("agent", "world", "recorder", "dispatcher")
"""The members whose leaving (and coming back) an observer reports: not the observers."""


class FleetWatch:
    def __init__(
        self, status_keys: Sequence[str] = (), robots: Collection[str] | None = None
    ) -> None:
        self.status_keys = tuple(status_keys)
        """Ground-truth keys the status line shows (empty: every key)."""
        self.robots = None if robots is None else frozenset(robots)
        """The robots to follow (None: whoever broadcasts)."""
        self.sim_time = 0.0
        self.truth: WorldTruth | None = None
        self.active: dict[str, tuple[str, float]] = {}
        """robot → (task, sim time of its last broadcast about it)."""
        self.sets: dict[str, str] = {}
        """robot → the behavior set its last broadcast named."""
        self.left: dict[tuple[str, str], float] = {}
        """(role, id) → the sim time its liveliness token went, while it is gone."""
        self.stopped: set[str] = set()
        """Robots whose agents the launcher stopped on purpose (a kill, a seize, a freeze:
        ``WorldControl.gone``), until started or thawed again."""
        self._news: list[str] = []
        self.events: list[WorldEvent] = []
        self.bodies: dict[str, tuple[float, float, float]] = {}
        self.held_at: float | None = None
        """Lockstep: the sim time the world last said it holds at (None: not held)."""
        self.held_active: dict[str, str] = {}
        """At that hold: each robot's active task, from its answer to that step."""
        self.member_faults: dict[tuple[str, str], set[str]] = {}
        """The transport faults each member last said it has in force."""
        self.crashes: list[AgentCrash] = []
        """Agents that ended with no fault to end them, as the launcher said."""

    @property
    def complete(self) -> bool:
        return self.truth is not None and self.truth.complete

    def follow(self, bus: Bus) -> None:
        """Keep this up to date from the fleet's clock, truth, activity, world state and
        events (delivered by the bus's dispatch)."""
        keys = bus.keys
        bus.subscribe(keys.world_truth, WorldTruth, lambda _k, t, _s: self.on_truth(t))
        bus.subscribe(keys.clock, Clock, lambda _k, c, _s: self.on_clock(c))
        bus.subscribe(keys.key("robot/*/activity"), Activity, lambda _k, a, _s: self.on_activity(a))
        bus.subscribe(keys.world_events, WorldEvent, lambda _k, e, _s: self.events.append(e))
        bus.subscribe(keys.world_state, WorldState, lambda _k, w, _s: self.on_state(w))
        bus.subscribe(keys.key("stats/*/*"), BusStats, lambda _k, s, _s: self.on_stats(s))
        bus.subscribe(keys.crashes, AgentCrash, lambda _k, c, _s: self.on_crash(c))
        bus.subscribe(keys.world_control, WorldControl, lambda _k, c, _s: self.on_control(c))
        bus.watch_members(self.on_join, self.on_leave)

    def on_control(self, c: WorldControl) -> None:
        self.stopped.update(c.gone)
        self.stopped.difference_update(c.started + c.back)

    def on_join(self, role: str, member: str) -> None:
        if role not in FLEET_ROLES:
            return
        if (role, member) in self.left:
            del self.left[(role, member)]
            self._news.append(f"{self.at()} {self._name(role, member)} is back on the bus")

    def on_leave(self, role: str, member: str) -> None:
        if role not in FLEET_ROLES or (role, member) in self.left:
            return
        self.left[(role, member)] = self.sim_time
        why = (
            " (stopped by a fault)"
            if member in self.stopped
            else ": cut off, or its process ended (its liveliness token is gone)"
        )
        self._news.append(f"{self.at()} {self._name(role, member)} left the bus{why}")

    @staticmethod
    def _name(role: str, member: str) -> str:
        return member if role == "agent" or role == member else f"{role} {member}"

    def news(self) -> list[str]:
        """The lines to print about members that left or came back since the last call."""
        out, self._news = self._news, []
        return out

    def doing(self, robot: str) -> str:
        """What the status line says of a robot: its behavior set (and the set's task when
        that has another name), ``idle``, ``gone`` (stopped by a fault, and its token
        gone), ``cut off`` (its token gone, nothing said of an end), ``stopped`` (by a
        fault, its token still there), ``CRASHED``, or ``?`` (a broadcast from the
        future)."""
        if any(c.robot == robot and not c.restarted for c in self.crashes):
            return "CRASHED"
        if any(m == robot for role, m in self.left if role in ("agent", "dispatcher")):
            return "gone" if robot in self.stopped else "cut off"
        if robot in self.stopped:
            return "stopped"
        if robot not in self.active:
            return "idle"
        task, at = self.active[robot]
        age = self.sim_time - at
        if age < -FUTURE_TOLERANCE:
            return "?"
        if age >= STALE:
            return "idle"
        behavior_set = self.sets.get(robot, task)
        return behavior_set if behavior_set == task else f"{behavior_set} ({task})"

    def on_crash(self, c: AgentCrash) -> None:
        if c not in self.crashes:  # the launcher's own, also delivered to it by the bus
            self.crashes.append(c)

    def on_stats(self, s: BusStats) -> None:
        self.member_faults[(s.role, s.id)] = set(s.faults)

    def on_truth(self, t: WorldTruth) -> None:
        self.truth = t
        self.sim_time = max(self.sim_time, t.sim_time)

    def on_clock(self, c: Clock) -> None:
        self.sim_time = max(self.sim_time, c.sim_time)
        if c.held:
            self.held_at = c.sim_time
            self.held_active = dict(c.active)
        elif self.held_at is not None and c.sim_time > self.held_at:
            self.held_at = None

    def on_state(self, w: WorldState) -> None:
        self.bodies = {b.id: (b.x, b.y, b.heading) for b in w.bodies}

    def on_activity(self, a: Activity) -> None:
        if self.robots is not None and a.robot not in self.robots:
            return  # a robot of no one's: it would show as working for ever
        self.active[a.robot] = (a.task, a.sim_time)
        self.sets[a.robot] = a.behavior_set

    def at(self) -> str:
        """``[sim  12.30 s]``: the prefix of what an observer prints."""
        return f"[sim {self.sim_time:7.2f} s]"

    def status(self) -> str:
        """One line: sim time, what each robot does (:meth:`doing`), the mission's progress."""
        crashed = {c.robot for c in self.crashes if not c.restarted}
        left = {m for role, m in self.left if role in ("agent", "dispatcher")}
        known = set(self.active) | crashed | left | self.stopped
        if self.robots is not None:
            known &= self.robots
        robots = [f"{r}: {self.doing(r)}" for r in sorted(known)]
        progress = ""
        if self.truth is not None:
            shown = self.status_keys or tuple(sorted(self.truth.progress))
            items = [f"{k} {self.truth.progress[k]:.2f}" for k in shown if k in self.truth.progress]
            progress = ", ".join(items)
        return (
            f"{self.at()} "
            + " | ".join(robots or ["(no activity yet)"])
            + (f" | {progress}" if progress else "")
        )


class WorldPresence:
    """Whether the fleet's world is on the bus, and how long it has been gone: a process
    started by hand (across machines, without a launcher) stops when the world has left
    for good, instead of waiting for ever in a split fleet."""

    def __init__(self, bus: Bus, clock: WallClock, limit: float = 0.0) -> None:
        self.clock = clock
        self.limit = limit
        """Wall seconds after the world left at which :meth:`gone_for_good` says so (0:
        never)."""
        self.seen = False
        self.gone_since: float | None = None
        bus.watch_members(self._on_join, self._on_leave)

    def _on_join(self, role: str, _member: str) -> None:
        if role == "world":
            self.seen = True
            self.gone_since = None

    def _on_leave(self, role: str, _member: str) -> None:
        if role == "world" and self.gone_since is None:
            self.gone_since = self.clock.now()

    def gone_for(self) -> float:
        """Wall seconds since the world left (0 while it is there, or before it came)."""
        return 0.0 if self.gone_since is None else self.clock.now() - self.gone_since

    def gone_for_good(self) -> bool:
        """Whether the world has been gone for longer than :attr:`limit`."""
        return self.limit > 0 and self.gone_for() > self.limit
