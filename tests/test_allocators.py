"""The baseline allocators' protocols, tick by tick, in process: the auction's rounds,
its contracts' renewal timeout and release, and the central dispatcher's assignments and
reassignments. A tiny radio delivers each tick's messages to every other member at the
next tick (``drop`` loses those of the named senders)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from alliance_net.core.allocation import TaskAllocator
from alliance_net.core.auction import AuctionAllocator, AuctionParams
from alliance_net.core.central import (
    DISPATCHER,
    CentralParams,
    DispatchedAllocator,
    Dispatcher,
    assign,
)
from alliance_net.core.trace import EndReason
from alliance_net.messages import Allocation, Broadcast
from tests.helpers import behavior_set, robot

DT = 0.1
TAU = 1.0


def params(name: str, lam: float = 100.0, tasks: tuple[str, ...] = ("T",)) -> Any:
    sets = [behavior_set(f"do-{t}", t, lambda_=lam) for t in tasks]
    mates = tuple(r for r in ("r1", "r2", "r3") if r != name)
    return robot(*sets, name=name, tau=TAU, teammates=mates)


def counter() -> Callable[[], int]:
    n = iter(range(1, 10**6))
    return lambda: next(n)


class Net:
    """Members ticked together; what one sends reaches the others at the next tick."""

    def __init__(self, members: dict[str, TaskAllocator]) -> None:
        self.members = members
        self.now = 0.0
        self.wire: list[Broadcast] = []
        self.sent: list[Allocation] = []
        self.drop: set[str] = set()
        self.feedback: dict[str, dict[str, bool]] = {r: {} for r in members}
        self.ended: list[tuple[float, str, EndReason]] = []

    def tick(self, dispatcher: Dispatcher | None = None) -> None:
        self.now = round(self.now + DT, 9)
        arriving, self.wire = self.wire, []
        out: list[Broadcast] = []
        if dispatcher is not None and DISPATCHER not in self.drop:
            for m in arriving:
                if isinstance(m, Allocation):
                    dispatcher.hear(m, self.now)
            out += dispatcher.tick(self.now)
        for name, a in self.members.items():
            for m in arriving:
                if m.robot != name:
                    a.hear(m, self.now)
            trace = a.tick(self.now, self.feedback[name])
            if trace.deactivated and trace.end_reason:
                self.ended.append((self.now, name, trace.end_reason))
            out += [m for m in a.outbox(self.now, trace) if name not in self.drop]
        self.sent += [m for m in out if isinstance(m, Allocation)]
        self.wire = [m for m in out if m.robot not in self.drop]

    def run(self, seconds: float, dispatcher: Dispatcher | None = None) -> None:
        for _ in range(round(seconds / DT)):
            self.tick(dispatcher)

    def active(self) -> dict[str, str | None]:
        return {r: a.active for r, a in self.members.items()}


def auction_team(times: dict[str, float | None] | None = None) -> Net:
    t = times or {}
    members: dict[str, TaskAllocator] = {
        r: AuctionAllocator(
            params(r), counter(), AuctionParams(window=0.5), lambda _n, r=r: t.get(r)
        )
        for r in ("r1", "r2", "r3")
    }
    return Net(members)


def test_an_auction_awards_the_task_to_the_fittest_bidder_once() -> None:
    net = auction_team({"r1": 30.0, "r2": 10.0, "r3": 20.0})  # r2 expects to be quickest
    for r in net.members:
        net.feedback[r] = {"do-T": True}
    net.run(2.0)
    assert net.active() == {"r1": None, "r2": "do-T", "r3": None}
    kinds = [m.kind for m in net.sent]
    # all three see the task at once and announce; the earliest announcer's id wins
    assert kinds.count("award") == 1 and kinds.count("bid") >= 2
    [award] = [m for m in net.sent if m.kind == "award"]
    assert award.robot == "r1" and award.to == "r2"
    beats = [m for m in net.sent if m.kind == "heartbeat"]
    assert beats and all(b.robot == "r2" and b.task == "T" for b in beats)


def test_a_silent_holders_task_is_auctioned_again_after_the_renewal_timeout() -> None:
    net = auction_team({"r1": 30.0, "r2": 10.0, "r3": 20.0})
    for r in net.members:
        net.feedback[r] = {"do-T": True}
    net.run(2.0)
    assert net.active()["r2"] == "do-T"
    net.drop.add("r2")  # r2 goes on working, but nothing it says is heard
    died = net.now
    net.run(2.0)
    assert net.active() == {"r1": None, "r2": "do-T", "r3": None}  # not yet: 3 τ
    net.run(3.0)
    # freed after 3 τ of silence and auctioned again: r3 (20 s) beats r1 (30 s)
    assert net.active()["r3"] == "do-T"
    again = [m for m in net.sent if m.kind == "award" and m.sim_time > died]
    assert [a.to for a in again] == ["r3"] and again[0].sim_time >= died + 3 * TAU


def test_a_failed_task_is_released_and_taken_up_by_a_teammate() -> None:
    net = auction_team({"r1": 30.0, "r2": 10.0, "r3": 20.0})
    for r in net.members:
        net.feedback[r] = {"do-T": True}
    net.run(2.0)
    holder = net.members["r2"]
    holder.finish(EndReason.FAILED)  # (its feedback stays on: it could try again)
    net.run(2.0)
    assert any(m.kind == "release" and m.robot == "r2" for m in net.sent)
    assert net.active()["r3"] == "do-T"


def test_of_two_contracts_for_one_task_the_older_holds_it() -> None:
    """After a partition heals, two robots may each hold the task: the younger contract
    gives way as soon as its holder hears the older one's heartbeat."""
    net = auction_team({"r1": 30.0, "r2": 10.0, "r3": 20.0})
    for r in net.members:
        net.feedback[r] = {"do-T": True}
    net.run(2.0)
    net.drop.add("r2")
    net.run(4.0)
    assert net.active()["r2"] == "do-T" and net.active()["r3"] == "do-T"
    net.drop.clear()
    net.run(2.0)
    assert net.active() == {"r1": None, "r2": "do-T", "r3": None}
    assert (net.now - 2.0 < net.ended[-1][0], net.ended[-1][1:]) == (
        True,
        ("r3", EndReason.REASSIGNED),
    )


def test_the_assignment_is_optimal_and_each_task_goes_to_one_robot() -> None:
    costs = {"r1": {"a": 4.0, "b": 1.0}, "r2": {"a": 2.0, "b": 6.0}, "r3": {"a": 3.0}}
    assert assign(costs, {}) == {"r1": "b", "r2": "a"}
    # a robot that cannot do any listed task gets none
    assert assign({"r1": {}, "r2": {"a": 1.0}}, {}) == {"r2": "a"}
    # a robot's current task is let off a share of its cost: no flapping between equals
    assert assign({"r1": {"a": 2.0}, "r2": {"a": 2.0}}, {"r2": "a"}, keep=0.2) == {"r2": "a"}


def central_team(spec: CentralParams | None = None) -> tuple[Net, Dispatcher]:
    times = {"r1": 30.0, "r2": 10.0, "r3": 20.0}
    members: dict[str, TaskAllocator] = {
        r: DispatchedAllocator(
            params(r, tasks=("T", "U")),
            counter(),
            spec,
            lambda n, r=r: times[r] if n == "do-T" else 50.0,
        )
        for r in ("r1", "r2", "r3")
    }
    return Net(members), Dispatcher(spec)


def test_robots_run_what_the_dispatcher_orders() -> None:
    net, d = central_team()
    for r in net.members:
        net.feedback[r] = {"do-T": True, "do-U": True}
    net.run(3.0, d)
    # T to the quickest (r2), U to one of the others; nobody runs a task twice
    assert net.active()["r2"] == "do-T"
    assert sorted(a for a in net.active().values() if a) == ["do-T", "do-U"]
    assert all(m.robot == DISPATCHER for m in net.sent if m.kind == "order")


def test_the_dispatcher_reassigns_when_a_robot_leaves() -> None:
    net, d = central_team()
    for r in net.members:
        net.feedback[r] = {"do-T": True, "do-U": False}
    net.run(3.0, d)
    assert net.active() == {"r1": None, "r2": "do-T", "r3": None}
    d.depart("r2")  # its agent left the bus
    del net.members["r2"]
    net.run(2.0, d)
    assert net.active() == {"r1": None, "r3": "do-T"}
    assert d.counters["assignments"] >= 4


def test_the_dispatcher_gives_a_failed_task_to_another_robot() -> None:
    net, d = central_team()
    for r in net.members:
        net.feedback[r] = {"do-T": True, "do-U": False}
    net.run(3.0, d)
    assert net.active()["r2"] == "do-T"
    net.members["r2"].finish(EndReason.FAILED)
    net.run(3.0, d)
    assert net.active() == {"r1": None, "r2": None, "r3": "do-T"}  # the next quickest
    assert d.counters["reassigned"] >= 1


def test_a_robot_without_a_dispatcher_keeps_its_task_or_stops_as_the_mission_says() -> None:
    for rule, expect in (("keep", "do-T"), ("stop", None)):
        spec = CentralParams(without_dispatcher=rule, order_timeout=2.0)
        net, d = central_team(spec)
        for r in net.members:
            net.feedback[r] = {"do-T": True, "do-U": False}
        net.run(3.0, d)
        assert net.active()["r2"] == "do-T"
        net.drop.add(DISPATCHER)  # killed: no more orders
        net.run(3.0, d)
        assert net.active()["r2"] == expect, rule
