"""Zenoh-specific guarantees: fleet isolation, closing, fork safety, configuration."""

from __future__ import annotations

import json
import multiprocessing
import os
import time

import pytest

from alliance_net.bus.base import BusClosed, Member
from alliance_net.bus.config import BusConfig, free_tcp_endpoint
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.keys import Keys
from alliance_net.messages import Activity
from alliance_net.waiting import wait_until
from tests.bus_fabric import ZenohFabric


def test_two_concurrent_fleets_never_hear_each_other() -> None:
    fleets = [ZenohFabric(), ZenohFabric()]
    try:
        peers = [(f, f.peer("r1"), f.peer("r2")) for f in fleets]
        for _f, _a, b in peers:
            b.call(op="subscribe", expr="alliance/**", type="raw")  # everything it can hear
        msg = {"robot": "r1", "task": "t", "behavior_set": "t", "seq": 0, "sim_time": 0.0}
        for f, a, b in peers:

            def heard(f: ZenohFabric = f, a: object = a, b: object = b) -> bool:
                a.call(op="publish", key=f.keys.activity("r1"), type="Activity", msg=msg)  # type: ignore[attr-defined]
                return bool(b.call(op="received"))  # type: ignore[attr-defined]

            assert wait_until(heard, 20.0, interval=0.05)
        # both fleets flow; now each sends a burst and checks it hears only its own prefix
        for f, a, _b in peers:
            a.call(op="publish", key=f.keys.activity("r1"), type="Activity", msg=msg, count=50)
        for _f, _a, b in peers:
            assert wait_until(lambda b=b: len(b.call(op="received")) >= 50, 20.0)
        for f, _a, b in peers:
            keys = {m["key"] for m in b.call(op="received")}
            assert f.keys.activity("r1") in keys
            assert all(k.startswith(f.keys.prefix + "/") for k in keys), keys
        assert fleets[0].keys.prefix != fleets[1].keys.prefix
        assert fleets[0].seed != fleets[1].seed
    finally:
        for f in fleets:
            f.close()


def test_config_defaults_keep_multicast_off_and_a_short_lease() -> None:
    settings = BusConfig().zenoh_settings()
    assert settings["scouting/multicast/enabled"] == "false"
    assert settings["transport/link/tx/lease"] == "1000"
    assert json.loads(settings["listen/endpoints"]) == ["tcp/127.0.0.1:0"]


def test_close_is_idempotent_and_publishing_after_it_fails_clearly() -> None:
    bus = ZenohBus(Keys("solo"), Member("agent", "r1"), BusConfig(listen=(free_tcp_endpoint(),)))
    bus.declare_alive()
    bus.subscribe(bus.keys.activity("r1"), Activity, lambda *_: None)
    t0 = time.monotonic()
    bus.close()
    bus.close()
    assert time.monotonic() - t0 < 10.0
    with pytest.raises(BusClosed):
        bus.publish(bus.keys.activity("r1"), Activity(robot="r1", task="t", behavior_set="t"))
    with pytest.raises(BusClosed):
        bus.dispatch(0.0)


def _use_inherited_bus(bus: ZenohBus, out: multiprocessing.queues.SimpleQueue[str]) -> None:
    try:
        bus.publish(bus.keys.activity("r1"), Activity(robot="r1", task="t", behavior_set="t"))
        out.put("published")
    except BusClosed as exc:
        out.put(f"refused: {exc}")
    bus.close()  # must not touch the parent's session
    out.put("closed")


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_session_is_not_used_across_a_fork() -> None:
    bus = ZenohBus(Keys("forked"), Member("agent", "r1"), BusConfig(listen=(free_tcp_endpoint(),)))
    try:
        ctx = multiprocessing.get_context("fork")
        out: multiprocessing.queues.SimpleQueue[str] = ctx.SimpleQueue()
        child = ctx.Process(target=_use_inherited_bus, args=(bus, out))
        child.start()
        child.join(30)
        assert child.exitcode == 0
        first, second = out.get(), out.get()
        assert first.startswith("refused: this Zenoh session was opened in another process")
        assert second == "closed"
        # the parent's session still works
        got: list[int] = []
        bus.subscribe(bus.keys.activity("r1"), Activity, lambda _k, m, _s: got.append(m.seq))
        bus.publish(
            bus.keys.activity("r1"), Activity(robot="r1", task="t", behavior_set="t", seq=5)
        )
        assert wait_until(lambda: (bus.dispatch(0.01), got == [5])[1], 10.0)
    finally:
        bus.close()


def test_what_a_congested_link_drops_and_what_it_waits_on() -> None:
    """Per key (BusConfig.congestion): what the next message replaces is dropped towards a
    peer whose queue is full; the ALLIANCE broadcasts, commands and control wait. What it
    costs a publisher is measured by ``alliance bench bus`` (a frozen subscriber)."""
    keys = Keys(f"congestion-{os.getpid()}")
    bus = ZenohBus(keys, Member("world", "world"), BusConfig(listen=(free_tcp_endpoint(),)))
    try:
        drops = {
            k: bus._drops(keys.key(k))
            for k in (
                "world/r1/sense",
                "world/state",
                "robot/r1/trace",
                "stats/agent/r1",
                "robot/r1/activity",
                "robot/r1/event",
                "robot/r1/cmd",
                "robot/r1/heard",
                "clock",
                "world/truth",
                "world/control",
                "chaos/transport",
                "host/h/ctl",
            )
        }
        assert [k for k, d in drops.items() if d] == [
            "world/r1/sense",
            "world/state",
            "robot/r1/trace",
            "stats/agent/r1",
        ]
    finally:
        bus.close()
    every = ZenohBus(
        keys, Member("agent", "r1"), BusConfig(listen=(free_tcp_endpoint(),), congestion="block")
    )
    try:
        assert not every._drops(keys.sense("r1"))
    finally:
        every.close()


def test_a_session_whose_given_port_is_taken_listens_on_a_free_one() -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        config = BusConfig(listen=(f"tcp/127.0.0.1:{port}",))
        with pytest.raises(Exception, match="Address already in use"):
            ZenohBus(Keys("t-taken"), Member("agent", "r1"), config)  # a port asked for
        config = BusConfig(listen=(f"tcp/127.0.0.1:{port}",), listen_or_free=True)
        bus = ZenohBus(Keys("t-taken"), Member("agent", "r1"), config)
        try:
            assert bus.config.listen == ("tcp/127.0.0.1:0",)
            assert bus.config.listen != config.listen
        finally:
            bus.close()
    # a port taken for another reason than being in use is still an error
    with pytest.raises(Exception, match="cannot open the Zenoh session"):
        ZenohBus(
            Keys("t-taken"),
            Member("agent", "r1"),
            BusConfig(listen=("tcp/1.2.3.4:9",), listen_or_free=True),
        )


def test_peers_that_name_each_other_link_again_after_one_restarts() -> None:
    """A fleet of peers where each names every other's endpoint (as ``alliance up`` does):
    every pair links, and a member that comes back on its port is linked again by all."""
    from alliance_app.up import mesh_endpoints

    mesh = mesh_endpoints(["a", "b", "c"])
    assert len(set(mesh.values())) == 3

    def open_member(name: str) -> ZenohBus:
        others = tuple(e for m, e in mesh.items() if m != name)
        config = BusConfig(listen=(mesh[name],), connect=others, gossip=False)
        return ZenohBus(Keys("t-mesh"), Member("agent", name), config)

    buses = {m: open_member(m) for m in mesh}
    try:

        def linked(bus: ZenohBus, n: int) -> bool:
            return len(list(bus.session.info.peers_zid())) == n

        assert wait_until(lambda: all(linked(b, 2) for b in buses.values()), 20.0)
        buses["a"].close()
        assert wait_until(lambda: linked(buses["b"], 1) and linked(buses["c"], 1), 20.0)
        buses["a"] = open_member("a")  # gossip is off: only the named endpoints link it
        assert wait_until(lambda: all(linked(b, 2) for b in buses.values()), 20.0)
    finally:
        for b in buses.values():
            b.close()
