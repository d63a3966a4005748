"""A MURDOCH-style auction (Gerkey and Matarić, "Sold!", 2002): a baseline to compare
ALLIANCE against, fully distributed, pure (no I/O).

Per robot and tick:

- A robot with no task that sees a task needed (a set's sensory feedback, as ALLIANCE
  uses it) and held by nobody announces an auction for it (``announce``), and bids on
  its own auction. Of two auctions for one task the earlier (then the one whose
  announcer's id comes first) goes on; the other announcer closes its own and bids.
- A robot with no task and no auction of its own bids (``bid``) on an auction it hears
  for a task it could do now: its **fitness**, the negative of its expected time for the
  task (L-ALLIANCE's learned time for the set, or for its task, where known; else the
  set's λ, the time the mission allows it).
- The announcer closes its auction ``window`` sim seconds after announcing it and awards
  the task to the best bid (``award``; ties to the robot id first in order).
- The winner runs the task and says so by a contract ``heartbeat`` every τ. A task whose
  holder has been silent for ``renewal_timeout`` is free again, and any robot may auction
  it. A robot that hears a holder of its own task with an older contract gives it up
  (after a partition heals, say).
- A robot runs one task at a time, and gives it up (``release``) when its behavior
  reports failure (what stands in for ALLIANCE's ψ) or its feedback goes; a task it
  failed it does not auction or bid on for ``retry_after`` (30 sim s), so a teammate gets
  it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Annotated, Literal

import msgspec

from alliance_net.core.allocation import TaskAllocator
from alliance_net.core.params import RobotParams
from alliance_net.core.trace import EndReason, TickTrace
from alliance_net.messages import Allocation, Broadcast


class AuctionParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """The auction's parameters (a mission file's ``[allocation.auction]``)."""

    window: Annotated[float, msgspec.Meta(gt=0.0)] = 1.0
    """Sim seconds from an announcement to the award."""
    renewal_timeout: Annotated[float, msgspec.Meta(gt=0.0)] | None = None
    fitness: Literal["learned", "configured"] = "learned"
    """A bid's fitness: the negative of the expected time, from L-ALLIANCE's knowledge where
    it has the set's or the task's trials, else the set's λ (``learned``); or always the
    set's λ (``configured``)."""
    """Sim seconds of a holder's silence after which its task is free (default 3 τ)."""


@dataclass
class _Auction:
    task: str
    opened: float
    close_at: float
    bids: dict[str, float] = field(default_factory=dict)


@dataclass
class _Contract:
    robot: str
    since: float
    """When its holder took it (the older contract wins a conflict)."""
    heard: float


class AuctionAllocator(TaskAllocator):
    name = "auction"

    def __init__(
        self,
        params: RobotParams,
        next_seq: Callable[[], int],
        spec: AuctionParams | None = None,
        expected_time: Callable[[str], float | None] = lambda _name: None,
    ) -> None:
        super().__init__(params, next_seq)
        spec = spec or AuctionParams()
        self.window = spec.window
        self.renewal = spec.renewal_timeout or 3.0 * params.tau
        self.heartbeat_every = params.tau
        self._expected = expected_time if spec.fitness == "learned" else lambda _n: None
        self._auctions = 0
        self.mine: dict[str, _Auction] = {}
        """My open auctions, by id."""
        self.others: dict[str, tuple[str, float, tuple[float, str]]] = {}
        """Task → (auction id, when it is over, (opened, announcer)) of the auction for
        it heard from a teammate (the earliest)."""
        self.holders: dict[str, _Contract] = {}
        """Task → its holder's contract, as heard (this robot's own included)."""
        self.won: list[tuple[str, str]] = []
        """(task, auction) awarded to this robot and not yet taken up."""
        self._feedback: Mapping[str, bool] = {}
        self._now = 0.0
        self._next_beat = -math.inf
        self._yield = False

    # -- what it hears ---------------------------------------------------------------

    def fitness(self, name: str) -> float:
        """The negative of the expected time of set ``name``: learned, else its λ."""
        t = self._expected(name)
        return -(t if t is not None else self.sets[name].lambda_)

    def _capable(self, task: str) -> str | None:
        """The set of this robot for ``task`` it could take now (None: none)."""
        for name, t in self.task_of.items():
            if t == task and self.offers(name, self._feedback, self._now):
                return name
        return None

    def on_message(self, m: Allocation, at: float) -> None:
        match m.kind:
            case "announce":
                order = (m.sim_time, m.robot)
                clash = [a for a, mine in self.mine.items() if mine.task == m.task]
                if clash:
                    if (self.mine[clash[0]].opened, self.robot) < order:
                        return  # mine is the earlier auction: the other one gives way
                    del self.mine[clash[0]]  # theirs is: mine gives way, and I bid on theirs
                known = self.others.get(m.task)
                if known is not None and known[2] < order:
                    return  # an earlier auction for the task is on: this one gives way
                self.others[m.task] = (m.auction, at + self.window + self.heartbeat_every, order)
                name = self._capable(m.task)
                if name is not None and self._active is None and not self.mine:
                    fit = self.fitness(name)
                    self.message("bid", at, task=m.task, auction=m.auction, to=m.robot, fitness=fit)
            case "bid":
                auction = self.mine.get(m.auction)
                if auction is not None and m.to == self.robot:
                    auction.bids[m.robot] = m.fitness
            case "award":
                self.others.pop(m.task, None)
                if m.to == self.robot:
                    self.won.append((m.task, m.auction))
                else:
                    self.holders[m.task] = _Contract(m.to, at, at)
            case "heartbeat":
                mine = self.holders.get(m.task)
                since = m.since
                if mine is not None and mine.robot == self.robot and self.active_task == m.task:
                    if (since, m.robot) < (mine.since, self.robot):
                        self._yield = True  # an older contract for my task: give it up
                        self.holders[m.task] = _Contract(m.robot, since, at)
                    return
                self.holders[m.task] = _Contract(m.robot, since, at)
            case "release":
                held = self.holders.get(m.task)
                if held is not None and held.robot == m.robot:
                    del self.holders[m.task]

    # -- deciding ------------------------------------------------------------------------

    def choose(
        self, now: float, feedback: Mapping[str, bool]
    ) -> tuple[str | None, EndReason | None]:
        self._feedback = feedback
        self._now = now
        for task, c in list(self.holders.items()):
            if c.robot != self.robot and now - c.heard > self.renewal:
                del self.holders[task]  # silent too long: free again
        for task, (_id, closes, _order) in list(self.others.items()):
            if now > closes:
                del self.others[task]
        if self._yield:
            self._yield = False
            return None, EndReason.REASSIGNED
        self._close(now)
        if self._active is not None:
            return self._active, None
        while self.won:
            task, _auction = self.won.pop(0)
            name = self._capable(task)
            held = self.holders.get(task)
            if name is not None and (held is None or held.robot == self.robot):
                self.holders[task] = _Contract(self.robot, now, now)
                self.won.clear()
                return name, None
        if not self.mine:
            self._announce(now, feedback)
        return None, None

    def _close(self, now: float) -> None:
        for aid, a in list(self.mine.items()):
            if now + 1e-9 < a.close_at:
                continue
            del self.mine[aid]
            if not a.bids:
                continue
            winner = min(a.bids, key=lambda r: (-a.bids[r], r))
            self.message("award", now, task=a.task, auction=aid, to=winner)
            if winner == self.robot:
                self.won.append((a.task, aid))
            else:
                self.holders[a.task] = _Contract(winner, now, now)

    def _announce(self, now: float, feedback: Mapping[str, bool]) -> None:
        for s in self.params.behavior_sets:
            task = s.task
            if (
                not self.offers(s.name, feedback, now)
                or task in self.holders
                or task in self.others
            ):
                continue
            self._auctions += 1
            aid = f"{self.robot}/{self._auctions}"
            bids = {self.robot: self.fitness(s.name)}
            self.mine[aid] = _Auction(task, now, now + self.window, bids)
            self.message("announce", now, task=task, auction=aid)
            return

    def started(self, name: str, now: float) -> None:
        self._next_beat = -math.inf

    def released(self, name: str, now: float, reason: EndReason) -> None:
        task = self.task_of[name]
        held = self.holders.get(task)
        if held is not None and held.robot == self.robot:
            del self.holders[task]
        if reason is not EndReason.REASSIGNED:
            self.message("release", now, task=task)

    def outbox(self, now: float, trace: TickTrace) -> list[Broadcast]:
        task = self.active_task
        if task is not None and now >= self._next_beat:
            held = self.holders.get(task)
            since = held.since if held is not None else now
            self.message("heartbeat", now, task=task, since=since)
            self._next_beat = now + self.heartbeat_every
        return super().outbox(now, trace)
