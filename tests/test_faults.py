"""The fault injector, message by message (pure logic, virtual time)."""

from __future__ import annotations

import math

from alliance_net.bus.base import Member
from alliance_net.bus.memory import MemoryBus, MemoryHub
from alliance_net.faults import FaultInjector
from alliance_net.keys import Keys
from alliance_net.messages import FaultDirective, MissionEvent, Scope

ACT = "robot/r2/activity"


def drop(p: float, burst: float = 0.0, **kw: object) -> FaultDirective:
    return FaultDirective(id="loss", kind="drop", probability=p, burst=burst, **kw)  # type: ignore[arg-type]


def loss_rate(inj: FaultInjector, n: int, key: str = ACT, sender: str = "r2") -> float:
    lost = sum(1 for _ in range(n) if not inj.route(key, sender, 0.0))
    return lost / n


def test_no_fault_passes_everything_once() -> None:
    inj = FaultInjector("r1")
    assert inj.route(ACT, "r2", 0.0) == (0.0,)


def test_independent_drop_matches_p_within_statistical_bounds() -> None:
    inj = FaultInjector("r1")
    inj.apply(drop(0.3), now=0.0)
    n = 20_000
    rate = loss_rate(inj, n)
    sigma = math.sqrt(0.3 * 0.7 / n)
    assert abs(rate - 0.3) < 4 * sigma
    assert inj.counters["dropped"] == round(rate * n)


def test_bursty_drop_keeps_the_rate_and_clusters_the_losses() -> None:
    inj = FaultInjector("r1")
    inj.apply(drop(0.3, burst=0.8), now=0.0)
    outcome = [not inj.route(ACT, "r2", 0.0) for _ in range(50_000)]
    rate = sum(outcome) / len(outcome)
    assert abs(rate - 0.3) < 0.03
    runs = [0]
    for lost in outcome:
        if lost:
            runs[-1] += 1
        elif runs[-1]:
            runs.append(0)
    mean_run = sum(r for r in runs if r) / len([r for r in runs if r])
    assert mean_run > 3.5  # independent loss at 0.3 gives runs of about 1.4


def test_scope_limits_a_fault_to_keys_senders_and_receivers() -> None:
    inj = FaultInjector("r1")
    inj.apply(drop(1.0, scope=Scope(keys="robot/*/activity", senders=("r2",))), now=0.0)
    assert inj.route(ACT, "r2", 0.0) == ()
    assert inj.route("robot/r3/activity", "r3", 0.0) == (0.0,)  # other sender
    assert inj.route("robot/r2/event", "r2", 0.0) == (0.0,)  # other key
    other = FaultInjector("r9")
    other.apply(drop(1.0, scope=Scope(receivers=("r1",))), now=0.0)
    assert other.route(ACT, "r2", 0.0) == (0.0,)  # not a receiver it names


def test_chaos_keys_are_never_faulted() -> None:
    inj = FaultInjector("r1")
    inj.apply(drop(1.0), now=0.0)
    assert inj.route("chaos/transport", "chaos", 0.0) == (0.0,)


def test_delay_with_jitter() -> None:
    inj = FaultInjector("r1")
    inj.apply(FaultDirective(id="d", kind="delay", delay=0.2, jitter=0.05), now=0.0)
    delays = [inj.route(ACT, "r2", 0.0)[0] for _ in range(2000)]
    assert min(delays) >= 0.15 and max(delays) <= 0.25
    assert abs(sum(delays) / len(delays) - 0.2) < 0.005


def test_duplication() -> None:
    inj = FaultInjector("r1")
    inj.apply(FaultDirective(id="dup", kind="duplicate", probability=0.5), now=0.0)
    copies = [len(inj.route(ACT, "r2", 0.0)) for _ in range(4000)]
    assert set(copies) == {1, 2}
    assert abs(copies.count(2) / 4000 - 0.5) < 0.05


def test_reordering_holds_some_messages_back() -> None:
    inj = FaultInjector("r1")
    inj.apply(FaultDirective(id="ro", kind="reorder", probability=0.25, delay=0.5), now=0.0)
    held = [inj.route(ACT, "r2", 0.0)[0] for _ in range(4000)]
    late = [d for d in held if d > 0.0]
    assert abs(len(late) / 4000 - 0.25) < 0.04
    assert max(late) <= 0.5


def test_partition_blocks_exactly_the_links_it_names() -> None:
    cut = FaultDirective(id="cut", kind="partition", groups=(("r1", "r2"), ("r3",)))
    seen = {}
    for me in ("r1", "r2", "r3", "r4"):
        inj = FaultInjector(me)
        inj.apply(cut, now=0.0)
        for sender in ("r1", "r2", "r3", "r4"):
            if sender != me:
                seen[(sender, me)] = bool(inj.route(f"robot/{sender}/activity", sender, 0.0))
    blocked = {link for link, ok in seen.items() if not ok}
    assert blocked == {("r1", "r3"), ("r2", "r3"), ("r3", "r1"), ("r3", "r2")}


def test_heal_restores_and_is_idempotent() -> None:
    inj = FaultInjector("r1")
    inj.apply(drop(1.0), now=0.0)
    assert inj.route(ACT, "r2", 0.0) == ()
    assert inj.heal(["loss"]) == ["loss"]
    assert inj.heal(["loss"]) == []
    assert inj.route(ACT, "r2", 0.0) == (0.0,)
    assert inj.counters["healed"] == 1


def test_applying_twice_only_renews_the_lifetime() -> None:
    inj = FaultInjector("r1")
    d = drop(1.0, lifetime=2.0)
    assert inj.apply(d, now=0.0) is True
    assert inj.apply(d, now=1.5) is False
    assert (inj.counters["applied"], inj.counters["renewed"]) == (1, 1)
    assert inj.route(ACT, "r2", 3.0) == ()  # renewed at 1.5: lives to 3.5
    assert inj.route(ACT, "r2", 3.5) == (0.0,)  # expired by itself
    assert inj.counters["expired"] == 1
    assert inj.active == {}


def test_same_seed_same_outcome() -> None:
    def outcomes(seed: int) -> list[bool]:
        inj = FaultInjector("r1")
        inj.apply(drop(0.5, seed=seed), now=0.0)
        return [bool(inj.route(ACT, "r2", 0.0)) for _ in range(500)]

    assert outcomes(7) == outcomes(7)
    assert outcomes(7) != outcomes(8)


def test_faults_compose() -> None:
    inj = FaultInjector("r1")
    inj.apply(FaultDirective(id="dup", kind="duplicate", probability=1.0), now=0.0)
    inj.apply(FaultDirective(id="d", kind="delay", delay=0.1), now=0.0)
    assert inj.route(ACT, "r2", 0.0) == (0.1, 0.1)


def test_a_delay_on_the_bus_follows_the_buss_own_clock() -> None:
    """The fault layer reads time from the clock it is given: a 2 s delay holds a message
    until that clock has moved 2 s, however long the test itself takes."""
    from alliance_net.bus.base import Member
    from alliance_net.bus.memory import MemoryBus, MemoryHub
    from alliance_net.keys import Keys
    from alliance_net.messages import Activity, FaultDirective
    from alliance_net.testing.fake_clock import FakeClock

    hub, keys, clock = MemoryHub(), Keys("fake-delay"), FakeClock()
    a = MemoryBus(hub, keys, Member("agent", "r1"), clock=clock)
    b = MemoryBus(hub, keys, Member("agent", "r2"), clock=clock)
    got: list[int] = []
    b.subscribe(keys.activity("r1"), Activity, lambda _k, m, _s: got.append(m.seq))
    a.publish(keys.chaos, FaultDirective(id="slow", kind="delay", delay=2.0, lifetime=50.0))
    b.dispatch(0.0)
    a.publish(keys.activity("r1"), Activity(robot="r1", task="t", behavior_set="t", seq=7))
    b.dispatch(0.0)
    assert got == []
    clock.advance(1.9)
    b.dispatch(0.0)
    assert got == []
    clock.advance(0.2)
    b.dispatch(0.0)
    assert got == [7]


def test_a_bursty_drop_decides_a_message_by_its_number_whatever_arrived_before() -> None:
    """The burst chain steps over message numbers that never reached the receiver (lost
    by the transport, say while the process was stopped, or sent before it started): the
    fate of message n is the same whether messages 1 .. n-1 all arrived, some, or none."""
    from alliance_net.faults import Origin

    def fates(numbers: list[int]) -> dict[int, bool]:
        inj = FaultInjector("r2")
        inj.apply(drop(0.4, burst=0.7, seed=9), now=0.0)
        out = {}
        for n in numbers:
            copies = inj.plan("robot/r1/event", "r1", 0.0, Origin("r1", n, n * 0.1))
            out[n] = not copies
        return out

    every = fates(list(range(1, 400)))
    some = fates([n for n in range(1, 400) if n % 7 not in (2, 3, 4)])  # 3 of 7 never came
    assert all(every[n] == lost for n, lost in some.items())
    late = fates(list(range(50, 400)))  # a receiver that started late (a restart)
    assert all(every[n] == lost for n, lost in late.items())
    assert 0.3 < sum(every.values()) / len(every) < 0.5  # still a 40 % loss


def test_a_referees_subscription_hears_what_the_faults_drop_for_everyone_else() -> None:
    hub, keys = MemoryHub(), Keys("referee")
    robot = MemoryBus(hub, keys, Member("agent", "r1"))
    world = MemoryBus(hub, keys, Member("world", "world"))
    assert world.injector is not None
    world.injector.apply(
        FaultDirective(id="all", kind="drop", probability=1.0, scope=Scope(keys="robot/*/event")),
        world.clock.now(),
    )
    plain: list[str] = []
    referee: list[str] = []
    expr = keys.key("robot/*/event")
    world.subscribe(expr, MissionEvent, lambda _k, m, _s: plain.append(m.kind))
    world.subscribe(expr, MissionEvent, lambda _k, m, _s: referee.append(m.kind), faults=False)
    for i in range(5):
        robot.publish(keys.event("r1"), MissionEvent(robot="r1", kind="report", seq=i))
    world.dispatch(0.0)
    assert plain == [] and world.counters["lost_to_faults"] == 5
    assert referee == ["report"] * 5
