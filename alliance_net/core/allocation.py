"""Who decides which behavior set a robot runs: the allocator, one seam of the agent's tick.

ALLIANCE (:class:`AllianceAllocator`: the motivation core and its activity broadcasts at
rate ρ) is the allocator, and the default. Two baselines exist only to compare against:
a MURDOCH-style auction (:mod:`alliance_net.core.auction`) and a central dispatcher's
orders (:mod:`alliance_net.core.central`). The behavior sets, the world, the missions,
the chaos controller and the checks are the same under each.

An allocator is pure (no I/O, time from its arguments), and per tick the agent:

1. gives it every teammate's broadcast of the tick (:meth:`Allocator.hear`: ALLIANCE
   listens to activity broadcasts, the baselines to :class:`~alliance_net.messages.Allocation`
   messages);
2. asks it to decide on the sets' sensory feedback (:meth:`Allocator.tick`: a
   :class:`~alliance_net.core.trace.TickTrace`, what activated and ended and why);
3. tells it when the active set ended itself (:meth:`Allocator.finish`: done, failed);
4. sends what it has to broadcast (:meth:`Allocator.outbox`), through the radio, faulted
   and counted like every other broadcast.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

import msgspec

from alliance_net.core.broadcast import BroadcastSchedule
from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import RobotParams
from alliance_net.core.trace import EndReason, RateKind, SetTrace, TickTrace
from alliance_net.messages import Activity, Allocation, Broadcast

ALLOCATORS = ("alliance", "auction", "central")
"""The allocators a fleet may run (``alliance``: the default, and the subject)."""


class Allocator(Protocol):
    name: str

    @property
    def active(self) -> str | None:
        """The behavior set active after the last tick."""
        ...

    @property
    def active_since(self) -> float | None: ...

    def hear(self, m: Broadcast, at: float) -> None:
        """A teammate's broadcast, applied at sim time ``at``."""
        ...

    def depart(self, teammate: str, at: float) -> None:
        """The transport (or, in lockstep, the world) says a teammate is gone."""
        ...

    def tick(self, now: float, feedback: Mapping[str, bool]) -> TickTrace: ...

    def finish(self, reason: EndReason) -> TickTrace:
        """The active set ended itself in the tick just computed (done or failed)."""
        ...

    def outbox(self, now: float, trace: TickTrace) -> list[Broadcast]:
        """What this robot broadcasts for allocation at this tick (after its step)."""
        ...


class AllianceAllocator:
    """ALLIANCE: the motivation core decides, and the robot broadcasts the task it works
    on at rate ρ while a set is active (docs/model.md sections 3 and 4)."""

    name = "alliance"

    def __init__(self, core: MotivationCore, next_seq: Callable[[], int]) -> None:
        self.core = core
        self.schedule = BroadcastSchedule(core.params.rho)
        self._next_seq = next_seq

    @property
    def active(self) -> str | None:
        return self.core.active

    @property
    def active_since(self) -> float | None:
        return self.core.active_since

    def hear(self, m: Broadcast, at: float) -> None:
        if isinstance(m, Activity):
            self.core.hear(m.robot, m.task, at, m.since, m.behavior_set)

    def depart(self, teammate: str, at: float) -> None:
        self.core.depart(teammate, at)

    def tick(self, now: float, feedback: Mapping[str, bool]) -> TickTrace:
        return self.core.tick(now, feedback)

    def finish(self, reason: EndReason) -> TickTrace:
        return self.core.finish(reason)

    def outbox(self, now: float, trace: TickTrace) -> list[Broadcast]:
        task = trace.active_task
        if task is None or trace.active is None or not self.schedule.due(now, task):
            return []
        return [
            Activity(
                robot=self.core.robot,
                task=task,
                behavior_set=trace.active,
                seq=self._next_seq(),
                sim_time=now,
                since=self.core.active_since or now,
            )
        ]


class TaskAllocator:
    """What the baselines share: one active set at a time, chosen by the allocator's own
    protocol (:meth:`choose`), ended when its feedback goes (the task is done or no longer
    applicable), and a trace of each tick in the motivation core's form (motivation is
    not a quantity here: an active set shows θ, the others 0)."""

    name = "baseline"

    retry_after = 30.0
    """Sim seconds a robot does not offer again a task it failed (so that a teammate gets
    it): the baselines' stand-in for ALLIANCE's motivation starting again from zero."""

    def __init__(self, params: RobotParams, next_seq: Callable[[], int]) -> None:
        self.params = params
        self.robot = params.robot
        self.failed: dict[str, float] = {}
        """Task → the sim time this robot last failed it."""
        self._next_seq = next_seq
        self.sets = {s.name: s for s in params.behavior_sets}
        self.task_of = {s.name: s.task for s in params.behavior_sets}
        self._active: str | None = None
        self._since: float | None = None
        self._last: TickTrace | None = None
        self._last_now: float | None = None
        self._out: list[Allocation] = []

    @property
    def active(self) -> str | None:
        return self._active

    @property
    def active_since(self) -> float | None:
        return self._since

    @property
    def active_task(self) -> str | None:
        return None if self._active is None else self.task_of[self._active]

    def message(self, kind: str, now: float, **fields: object) -> None:
        """Queue one of this robot's allocation messages for the outbox."""
        self._out.append(
            Allocation(
                robot=self.robot,
                kind=kind,  # type: ignore[arg-type]
                seq=self._next_seq(),
                sim_time=now,
                **fields,  # type: ignore[arg-type]
            )
        )

    def depart(self, teammate: str, at: float) -> None:
        """A teammate gone: the baselines learn it from its silence."""

    def hear(self, m: Broadcast, at: float) -> None:
        if isinstance(m, Allocation) and m.robot != self.robot:
            self.on_message(m, at)

    def on_message(self, m: Allocation, at: float) -> None:
        raise NotImplementedError

    def choose(
        self, now: float, feedback: Mapping[str, bool]
    ) -> tuple[str | None, EndReason | None]:
        """The set to run after this tick (None: none), and why the active one ends if
        it does (the active set whose feedback went is ended before this is asked)."""
        raise NotImplementedError

    def released(self, name: str, now: float, reason: EndReason) -> None:
        """The active set ``name`` ended (for the protocol to say so)."""

    def started(self, name: str, now: float) -> None:
        """``name`` became active."""

    def tick(self, now: float, feedback: Mapping[str, bool]) -> TickTrace:
        dt = 0.0 if self._last_now is None else now - self._last_now
        self._last_now = now
        previous = self._active
        ended: EndReason | None = None
        if previous is not None and not feedback.get(previous, False):
            ended = EndReason.FEEDBACK
            self._end(now, ended)
        choice, why = self.choose(now, feedback)
        if self._active is not None and choice != self._active:
            ended = why or EndReason.REASSIGNED
            self._end(now, ended)
        activated = None
        if choice is not None and self._active is None and feedback.get(choice, False):
            self._active, self._since = choice, now
            activated = choice
            self.started(choice, now)
        self._last = self._trace(now, dt, feedback, previous if ended else None, ended, activated)
        return self._last

    def offers(self, name: str, feedback: Mapping[str, bool], now: float) -> bool:
        """Whether this robot could take set ``name`` now: its feedback is on, and it has
        not failed the set's task in the last ``retry_after``."""
        failed = self.failed.get(self.task_of[name])
        recent = failed is not None and now - failed < self.retry_after
        return bool(feedback.get(name, False)) and not recent

    def _end(self, now: float, reason: EndReason) -> None:
        name = self._active
        if name is None:
            return
        if reason is EndReason.FAILED:
            self.failed[self.task_of[name]] = now
        self._active = self._since = None
        self.released(name, now, reason)

    def finish(self, reason: EndReason) -> TickTrace:
        last, name = self._last, self._active
        if name is None or last is None:
            raise ValueError("finish() needs an active behavior set and a tick before it")
        self._end(last.now, reason)
        sets = tuple(
            msgspec.structs.replace(t, motivation=0.0, active=False, active_for=0.0)
            if t.name == name
            else t
            for t in last.sets
        )
        self._last = msgspec.structs.replace(
            last, active=None, active_task=None, deactivated=name, end_reason=reason, sets=sets
        )
        return self._last

    def outbox(self, now: float, trace: TickTrace) -> list[Broadcast]:
        out: list[Broadcast] = list(self._out)
        self._out = []
        return out

    def _trace(
        self,
        now: float,
        dt: float,
        feedback: Mapping[str, bool],
        deactivated: str | None,
        ended: EndReason | None,
        activated: str | None,
    ) -> TickTrace:
        theta = self.params.theta
        sets = tuple(
            SetTrace(
                name=s.name,
                task=s.task,
                motivation=theta if s.name == self._active else 0.0,
                feedback=bool(feedback.get(s.name, False)),
                suppressed=self._active is not None and s.name != self._active,
                rate=0.0,
                rate_kind=RateKind.NONE,
                rate_from=None,
                qualifying=(),
                reset_by=(),
                acquiescence=None,
                active=s.name == self._active,
                active_for=now - self._since
                if s.name == self._active and self._since is not None
                else 0.0,
                need_cycle=0,
                category=2,
            )
            for s in self.params.behavior_sets
        )
        return TickTrace(
            robot=self.robot,
            now=now,
            dt=dt,
            theta=theta,
            active=self._active,
            active_task=self.active_task,
            activated=activated,
            deactivated=deactivated,
            end_reason=ended,
            sets=sets,
        )
