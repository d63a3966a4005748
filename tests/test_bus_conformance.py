"""What every bus must do, run on the in-memory bus and on Zenoh peers in separate processes."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from typing import Any

import pytest

from alliance_net.codec import encode
from alliance_net.messages import FaultDirective, HealDirective, Scope
from alliance_net.waiting import wait_until
from tests.bus_fabric import Fabric, MemoryFabric, Peer, ZenohFabric

DEADLINE = 20.0  # generous: only a hang should hit it on a loaded machine


@pytest.fixture(params=["memory", "zenoh"])
def fabric(request: pytest.FixtureRequest) -> Iterator[Fabric]:
    f: Fabric = MemoryFabric() if request.param == "memory" else ZenohFabric()
    try:
        yield f
    finally:
        f.close()


def activity(robot: str, seq: int = 0) -> dict[str, Any]:
    return {"robot": robot, "task": "t", "behavior_set": "t", "seq": seq, "sim_time": 1.0}


def received(f: Fabric, p: Peer) -> list[dict[str, Any]]:
    f.pump()
    out = p.call(op="received")
    assert isinstance(out, list)
    return out


def connected(f: Fabric, sender: Peer, receiver: Peer, key: str) -> None:
    """Send until the receiver hears one: peers take a moment to discover each other."""

    def heard() -> bool:
        sender.call(op="publish", key=key, type="Activity", msg=activity(sender.member.id))
        return bool(received(f, receiver))

    assert wait_until(heard, DEADLINE, interval=0.05), "peers never connected"
    receiver.call(op="received", clear=True)


def test_delivery_with_sender_and_type(fabric: Fabric) -> None:
    a, b = fabric.peer("r1"), fabric.peer("r2")
    key = fabric.keys.activity("r1")
    b.call(op="subscribe", expr=fabric.keys.key("robot/*/activity"), type="Activity")
    connected(fabric, a, b, key)
    a.call(op="publish_seq", key=key, type="Activity", msg=activity("r1"), count=200)
    assert wait_until(lambda: len(received(fabric, b)) >= 200, DEADLINE)
    got = received(fabric, b)
    assert [m["msg"]["seq"] for m in got] == list(range(200))  # reliable and in order
    assert {m["sender"] for m in got} == {"r1"}
    assert {m["key"] for m in got} == {key}


def test_a_malformed_flood_does_not_stop_valid_messages(fabric: Fabric) -> None:
    a, b = fabric.peer("r1"), fabric.peer("r2")
    key = fabric.keys.activity("r1")
    b.call(op="subscribe", expr=key, type="Activity")
    connected(fabric, a, b, key)
    a.call(op="publish_raw", key=key, hex="c1ff00deadbeef", count=2000)
    a.call(op="publish_raw", key=key, hex=encode(HealDirective()).hex(), count=500)
    a.call(op="publish_seq", key=key, type="Activity", msg=activity("r1"), count=50)
    assert wait_until(lambda: len(received(fabric, b)) >= 50, DEADLINE)
    counters = b.call(op="counters")
    assert isinstance(counters, dict)
    assert counters["bus"]["dropped_malformed"] == 2500
    assert counters["decode_errors"][key] == 2500


def test_membership_join_and_leave_on_close(fabric: Fabric) -> None:
    watcher = fabric.peer("w", role="chaos")
    watcher.call(op="watch")
    a = fabric.peer("r1")
    a.call(op="alive")
    assert wait_until(lambda: ["agent", "r1"] in watcher.call(op="members"), DEADLINE)  # type: ignore[operator]
    a.close()
    assert wait_until(lambda: ["agent", "r1"] not in watcher.call(op="members"), DEADLINE)  # type: ignore[operator]
    kinds = [e[0] for e in watcher.call(op="events")]  # type: ignore[union-attr]
    assert kinds == ["join", "leave"]


def test_members_already_alive_are_reported(fabric: Fabric) -> None:
    a = fabric.peer("r1")
    a.call(op="alive")
    watcher = fabric.peer("w", role="chaos")
    watcher.call(op="watch")
    assert wait_until(lambda: ["agent", "r1"] in watcher.call(op="members"), DEADLINE)  # type: ignore[operator]


def test_drop_directive_loses_about_its_fraction(fabric: Fabric) -> None:
    a, b, chaos = fabric.peer("r1"), fabric.peer("r2"), fabric.peer("chaos", role="chaos")
    key = fabric.keys.activity("r1")
    b.call(op="subscribe", expr=key, type="Activity")
    connected(fabric, a, b, key)
    d = FaultDirective(id="loss", kind="drop", probability=0.3, seed=3, lifetime=60.0)
    apply_fault(fabric, chaos, b, d)
    n = 4000
    a.call(op="publish_seq", key=key, type="Activity", msg=activity("r1"), count=n)

    def settled() -> bool:
        c = b.call(op="counters")
        assert isinstance(c, dict)
        return c["faults"].get("dropped", 0) + len(received(fabric, b)) >= n

    assert wait_until(settled, DEADLINE)
    lost = 1 - len(received(fabric, b)) / n
    assert abs(lost - 0.3) < 4 * (0.3 * 0.7 / n) ** 0.5  # within 4 σ


def apply_fault(f: Fabric, chaos: Peer, target: Peer, directive: FaultDirective) -> None:
    """Publish a directive until the target reports it in force."""

    def in_force() -> bool:
        chaos.call(op="publish", key=f.keys.chaos, type="FaultDirective", msg=to_dict(directive))
        f.pump()
        c = target.call(op="counters")
        assert isinstance(c, dict)
        return directive.id in c["active"]

    assert wait_until(in_force, DEADLINE, interval=0.1)


def to_dict(m: object) -> dict[str, Any]:
    import msgspec

    out = msgspec.to_builtins(m)
    assert isinstance(out, dict)
    out.pop("type", None)
    return out


def test_partition_blocks_exactly_its_links_and_heal_restores(fabric: Fabric) -> None:
    peers = {n: fabric.peer(n) for n in ("r1", "r2", "r3")}
    chaos = fabric.peer("chaos", role="chaos")
    expr = fabric.keys.key("robot/*/activity")
    for p in peers.values():
        p.call(op="subscribe", expr=expr, type="Activity")
    for s in peers.values():
        for r in peers.values():
            if s is not r:
                connected(fabric, s, r, fabric.keys.activity(s.member.id))
    for p in peers.values():
        p.call(op="received", clear=True)
    cut = FaultDirective(id="cut", kind="partition", groups=(("r1", "r2"), ("r3",)), lifetime=60.0)
    for p in peers.values():
        apply_fault(fabric, chaos, p, cut)

    def heard_matrix(rounds: int = 20) -> set[tuple[str, str]]:
        for p in peers.values():
            p.call(op="received", clear=True)
        for n, p in peers.items():
            p.call(
                op="publish",
                key=fabric.keys.activity(n),
                type="Activity",
                msg=activity(n),
                count=rounds,
            )
        links: set[tuple[str, str]] = set()

        def all_in() -> bool:
            for n, p in peers.items():
                for m in received(fabric, p):
                    if m["sender"] != n:  # a member also hears itself; not a link
                        links.add((m["sender"], n))
            return len(links) >= expected_links

        wait_until(all_in, 3.0)
        return links

    everyone = {(s, r) for s in peers for r in peers if s != r}
    expected_links = len(everyone) - 4
    assert heard_matrix() == everyone - {("r1", "r3"), ("r2", "r3"), ("r3", "r1"), ("r3", "r2")}
    chaos.call(op="publish", key=fabric.keys.chaos, type="HealDirective", msg={"ids": ["cut"]})
    expected_links = len(everyone)

    def healed() -> bool:
        return all("cut" not in p.call(op="counters")["active"] for p in peers.values())  # type: ignore[index]

    assert wait_until(lambda: (fabric.pump(), healed())[1], DEADLINE)
    assert heard_matrix() == everyone


def test_a_directive_whose_lifetime_ends_heals_itself(fabric: Fabric) -> None:
    a, b, chaos = fabric.peer("r1"), fabric.peer("r2"), fabric.peer("chaos", role="chaos")
    key = fabric.keys.activity("r1")
    b.call(op="subscribe", expr=key, type="Activity")
    connected(fabric, a, b, key)
    d = FaultDirective(
        id="short", kind="drop", probability=1.0, lifetime=1.0, scope=Scope(keys="robot/**")
    )
    apply_fault(fabric, chaos, b, d)
    chaos.close()  # the controller goes away without healing

    def flows() -> bool:
        a.call(op="publish", key=key, type="Activity", msg=activity("r1"))
        return bool(received(fabric, b))

    assert wait_until(flows, DEADLINE, interval=0.1)
    counters = b.call(op="counters")
    assert counters["faults"]["expired"] == 1  # type: ignore[index]


# -- membership under process faults: Zenoh processes only ------------------------------


@pytest.fixture
def zfabric() -> Iterator[ZenohFabric]:
    f = ZenohFabric(lease_ms=1000)
    try:
        yield f
    finally:
        f.close()


def leave_time(watcher: Peer, member: str) -> float | None:
    for kind, _role, mid, at in watcher.call(op="events"):  # type: ignore[union-attr]
        if kind == "leave" and mid == member:
            return float(at)
    return None


def test_a_killed_peer_is_seen_leaving_within_a_second(zfabric: ZenohFabric) -> None:
    watcher = zfabric.peer("w", role="chaos")
    watcher.call(op="watch")
    victim = zfabric.peer("r1")
    victim.call(op="alive")
    assert wait_until(lambda: ["agent", "r1"] in watcher.call(op="members"), DEADLINE)  # type: ignore[operator]
    killed_at = watcher.call(op="now")
    victim.kill()
    assert wait_until(lambda: leave_time(watcher, "r1") is not None, DEADLINE)
    seen = leave_time(watcher, "r1")
    assert seen is not None
    print(f"SIGKILL seen as leave after {1000 * (seen - float(killed_at)):.1f} ms")  # type: ignore[arg-type]
    assert seen - float(killed_at) < 1.0  # type: ignore[arg-type]


def test_a_frozen_peer_leaves_after_its_lease_and_rejoins_when_thawed(zfabric: ZenohFabric) -> None:
    watcher = zfabric.peer("w", role="chaos")
    watcher.call(op="watch")
    victim = zfabric.peer("r1")
    victim.call(op="alive")
    assert wait_until(lambda: ["agent", "r1"] in watcher.call(op="members"), DEADLINE)  # type: ignore[operator]
    frozen_at = float(watcher.call(op="now"))  # type: ignore[arg-type]
    victim.signal(signal.SIGSTOP)  # type: ignore[attr-defined]
    try:
        assert wait_until(lambda: leave_time(watcher, "r1") is not None, DEADLINE)
        seen = leave_time(watcher, "r1")
        assert seen is not None
        after = seen - frozen_at
        print(f"SIGSTOP seen as leave after {after:.2f} s (lease 1.0 s)")
        assert 0.5 <= after <= 5.0  # about the lease; generous for a loaded machine
    finally:
        victim.signal(signal.SIGCONT)  # type: ignore[attr-defined]
    joins = lambda: [e for e in watcher.call(op="events") if e[0] == "join" and e[2] == "r1"]  # type: ignore[union-attr]  # noqa: E731
    assert wait_until(lambda: len(joins()) >= 2, DEADLINE)


def test_delay_and_duplication_through_the_bus(fabric: Fabric) -> None:
    a, b, chaos = fabric.peer("r1"), fabric.peer("r2"), fabric.peer("chaos", role="chaos")
    key = fabric.keys.activity("r1")
    b.call(op="subscribe", expr=key, type="Activity")
    connected(fabric, a, b, key)
    apply_fault(fabric, chaos, b, FaultDirective(id="slow", kind="delay", delay=0.3, lifetime=60.0))
    apply_fault(
        fabric,
        chaos,
        b,
        FaultDirective(id="twice", kind="duplicate", probability=1.0, lifetime=60.0),
    )
    b.call(op="received", clear=True)
    sent_at = float(a.call(op="now"))  # type: ignore[arg-type]
    a.call(op="publish_seq", key=key, type="Activity", msg=activity("r1"), count=10)
    assert wait_until(lambda: len(received(fabric, b)) >= 20, DEADLINE)
    got = received(fabric, b)
    assert sorted(m["msg"]["seq"] for m in got) == sorted(list(range(10)) * 2)
    assert min(m["at"] for m in got) - sent_at >= 0.29


def test_directives_and_normal_traffic_are_never_counted_malformed(fabric: Fabric) -> None:
    """One decoder a key: a fault and its heal on chaos/transport, with activity flowing,
    leave every member's malformed count at zero (a second decoder on the same key would
    count each directive as malformed)."""
    a, b, chaos = fabric.peer("r1"), fabric.peer("r2"), fabric.peer("chaos", role="chaos")
    key = fabric.keys.activity("r1")
    b.call(op="subscribe", expr=fabric.keys.key("robot/*/activity"), type="Activity")
    connected(fabric, a, b, key)
    d = FaultDirective(id="loss", kind="drop", probability=0.5, scope=Scope(keys="robot/**"))
    apply_fault(fabric, chaos, b, d)
    a.call(op="publish_seq", key=key, type="Activity", msg=activity("r1"), count=100)
    heal = to_dict(HealDirective(ids=("loss",)))

    def healed() -> bool:
        chaos.call(op="publish", key=fabric.keys.chaos, type="HealDirective", msg=heal)
        fabric.pump()
        c = b.call(op="counters")
        assert isinstance(c, dict)
        return not c["active"]

    assert wait_until(healed, DEADLINE, interval=0.1)

    def decoded() -> bool:
        # r1 decodes the directives too: the heal (sent again: it changes nothing) until it
        # has decoded two, for it may hear a directive later than r2 does
        chaos.call(op="publish", key=fabric.keys.chaos, type="HealDirective", msg=heal)
        fabric.pump()
        counts = [p.call(op="counters") for p in (a, b)]
        return all(isinstance(c, dict) and c["bus"]["received"] >= 2 for c in counts)

    assert wait_until(decoded, DEADLINE, interval=0.1)
    for peer in (a, b):
        c = peer.call(op="counters")
        assert isinstance(c, dict)
        assert c["bus"].get("dropped_malformed", 0) == 0
        assert sum(c["decode_errors"].values()) == 0
