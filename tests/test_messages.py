"""Wire messages: round trips, versioning, and a fuzzed decoder that never raises."""

from __future__ import annotations

import random
import zlib

import msgspec
import pytest

from alliance_net.codec import MAX_PAYLOAD, Decoder, encode
from alliance_net.core.trace import EndReason, RateKind, SetTrace, TickTrace
from alliance_net.messages import (
    ALL_TYPES,
    Activity,
    ActuatorCommand,
    AgentCrash,
    Allocation,
    BodyState,
    BusStats,
    Clock,
    FaultDirective,
    HealDirective,
    HostProcess,
    HostReport,
    Message,
    MissionEvent,
    MotivationTrace,
    Pose,
    ProcessControl,
    Scope,
    SensorFrame,
    TransportSpec,
    WorldControl,
    WorldEvent,
    WorldFault,
    WorldFaultSpec,
    WorldHeal,
    WorldState,
    WorldTruth,
)
from alliance_net.schema import SCHEMA

TRACE = TickTrace(
    robot="r1",
    now=3.0,
    dt=0.1,
    theta=10.0,
    active="push-left",
    active_task="push-left",
    activated=None,
    deactivated="push-right",
    end_reason=EndReason.ACQUIESCE_PSI,
    sets=(
        SetTrace(
            name="push-left",
            task="push-left",
            motivation=10.5,
            feedback=True,
            suppressed=False,
            rate=1.5,
            rate_kind=RateKind.SLOW,
            rate_from="r2",
            qualifying=("r2",),
            reset_by=(),
            acquiescence=None,
            active=True,
            active_for=1.2,
            need_cycle=4,
            category=2,
        ),
    ),
)

SAMPLES: list[Message] = [
    Activity(
        robot="r1", task="push-left", behavior_set="push-left", seq=7, sim_time=12.5, since=11.0
    ),
    MissionEvent(robot="r1", kind="pushed", seq=2, sim_time=3.0, data={"end": "left", "n": 3}),
    Allocation(robot="r1", kind="state", seq=4, sim_time=3.0, task="t", costs={"t": 12.5}),
    AgentCrash(robot="r1", sim_time=9.0, code=70, cause="exception", traceback=("KeyError: 'x'",)),
    SensorFrame(
        robot="r1",
        seq=9,
        sim_time=4.0,
        pose=Pose(1.0, 2.0, 0.5),
        ir=(0.3, float("inf")),
        bump=(False, True),
        beam=True,
        gripper="closed",
        zones=("goal",),
    ),
    ActuatorCommand(robot="r1", seq=1, sim_time=4.0, left=0.2, right=-0.1, gripper="close"),
    MotivationTrace(robot="r1", seq=3, trace=TRACE),
    Clock(sim_time=5.0, step=50, time_scale=2.0),
    WorldState(sim_time=1.0, bodies=(BodyState("box", "box", 0.0, 1.0, 0.1),)),
    WorldTruth(sim_time=1.0, progress={"box_x": 0.4}, complete=False),
    FaultDirective(id="loss", kind="drop", scope=Scope(keys="robot/*/activity"), probability=0.3),
    HealDirective(ids=("loss",)),
    ProcessControl(request="signal", role="agent", id="r1", signal="SIGSTOP"),
    HostReport(
        host="hostB",
        pid=40,
        processes=(HostProcess("agent", "r1", 41, 1.0e9, None),),
        reply_to=("launcher-launcher-9", 3),
        result=41,
    ),
    WorldFault(id="blue-ir", kind="sensor_off", robot="BLUE", sensor="ir:side"),
    WorldHeal(ids=("blue-ir",)),
    WorldControl(paused=True),
    WorldEvent(sim_time=3.0, event="applied", fault="blue-ir", kind="sensor_off", robot="BLUE"),
    BusStats(role="agent", id="r1", counters={"received": 4}, malformed={"x/**": 1}),
]


def _members(type_: object) -> set[type]:
    return set(getattr(type_, "__args__", None) or (type_,))  # type: ignore[arg-type]


def test_every_message_type_has_exactly_one_key_pattern() -> None:
    placed = [t for _pattern, carried in SCHEMA for t in _members(carried)]
    assert sorted(t.__name__ for t in placed) == sorted(t.__name__ for t in ALL_TYPES)


def test_every_message_type_has_a_sample() -> None:
    assert {type(m) for m in SAMPLES} == set(ALL_TYPES)


@pytest.mark.parametrize("message", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(message: Message) -> None:
    decoder = Decoder(type(message))
    assert decoder.decode(encode(message)) == message
    assert decoder.dropped_total == 0


def test_a_message_of_another_kind_is_rejected_and_counted() -> None:
    decoder = Decoder(Activity)
    assert decoder.decode(encode(Clock(sim_time=1.0))) is None
    assert decoder.dropped["invalid"] == 1


def test_another_schema_version_is_rejected() -> None:
    raw = msgspec.msgpack.decode(encode(SAMPLES[0]))
    raw["v"] = 2
    decoder = Decoder(Activity)
    assert decoder.decode(msgspec.msgpack.encode(raw)) is None
    assert decoder.dropped["invalid"] == 1


def test_new_fields_from_a_newer_sender_are_ignored() -> None:
    raw = msgspec.msgpack.decode(encode(SAMPLES[0]))
    raw["battery"] = 0.7
    assert Decoder(Activity).decode(msgspec.msgpack.encode(raw)) == SAMPLES[0]


def test_oversize_payloads_are_dropped_unread() -> None:
    decoder = Decoder(Activity, max_size=64)
    assert decoder.decode(b"\x00" * 65) is None
    assert decoder.dropped["oversize"] == 1
    assert Decoder(Activity).max_size == MAX_PAYLOAD


def mutations(rng: random.Random, good: bytes) -> bytes:
    choice = rng.randrange(6)
    data = bytearray(good)
    if choice == 0:  # random bytes
        return rng.randbytes(rng.randrange(0, 200))
    if choice == 1:  # truncated
        return bytes(data[: rng.randrange(0, len(data))])
    if choice == 2:  # flipped bytes
        for _ in range(rng.randrange(1, 6)):
            i = rng.randrange(len(data))
            data[i] = rng.randrange(256)
        return bytes(data)
    if choice == 3:  # inserted bytes
        i = rng.randrange(len(data) + 1)
        return bytes(data[:i]) + rng.randbytes(rng.randrange(1, 9)) + bytes(data[i:])
    if choice == 4:  # a valid msgpack value of the wrong shape
        value = rng.choice([None, 1, -5, 3.5, "x", [1, 2], {"type": "activity"}, {"v": "1"}])
        return msgspec.msgpack.encode(value)
    # right keys, wrong value types
    raw = msgspec.msgpack.decode(good)
    key = rng.choice(sorted(raw))
    raw[key] = rng.choice(
        [None, "text", -1, [1], {"a": 1}, 2**64 - 1 if rng.random() < 0.5 else 1e308]
    )
    return msgspec.msgpack.encode(raw)


@pytest.mark.parametrize(("pattern", "carried"), SCHEMA, ids=[p for p, _c in SCHEMA])
def test_fuzzed_payloads_never_raise(pattern: str, carried: object) -> None:
    """The decoder of each key (the schema's), fed 10,000 mutations of its messages."""
    rng = random.Random(zlib.crc32(pattern.encode()))
    decoder: Decoder[Message] = Decoder(carried)
    kinds = tuple(_members(carried))
    goods = [encode(m) for m in SAMPLES if isinstance(m, kinds)]
    assert goods
    for good in goods:
        assert isinstance(decoder.decode(good), kinds)
    accepted = 0
    n = 10_000
    for i in range(n):
        out = decoder.decode(mutations(rng, goods[i % len(goods)]))
        if out is not None:
            assert isinstance(out, kinds)
            accepted += 1
    assert decoder.dropped_total + accepted == n
    assert decoder.dropped_total > n // 2  # most mutations are caught, none raised


@pytest.mark.parametrize(
    ("spec", "wire"), [(TransportSpec, FaultDirective), (WorldFaultSpec, WorldFault)]
)
def test_a_scenarios_fault_and_its_wire_message_share_one_set_of_limits(
    spec: type[msgspec.Struct], wire: type[msgspec.Struct]
) -> None:
    """Every field a scenario writes has the very type (with its limits) of the wire
    message built from it, so what a scenario validates, every receiver accepts."""
    wire_fields = {f.name: f for f in msgspec.structs.fields(wire)}
    for f in msgspec.structs.fields(spec):
        assert f.name in wire_fields, f.name
        assert f.type == wire_fields[f.name].type, f.name
        assert f.default == wire_fields[f.name].default, f.name


def test_a_directive_built_from_a_spec_carries_it_whole() -> None:
    spec = TransportSpec(kind="delay", delay=0.1, jitter=0.05, scope=Scope(keys="robot/**"))
    d = FaultDirective.of("slow", spec, seed=3, issued=1.0, lifetime=5.0)
    assert d.spec() == spec and (d.id, d.seed, d.lifetime) == ("slow", 3, 5.0)
    assert Decoder(FaultDirective).decode(encode(d)) == d


def test_a_fault_directive_cannot_live_longer_than_a_minute() -> None:
    from alliance_net.messages import MAX_DIRECTIVE_LIFETIME, FaultDirective

    ok = FaultDirective(id="d", kind="drop", probability=1.0, lifetime=MAX_DIRECTIVE_LIFETIME)
    decoder = Decoder(FaultDirective)
    assert decoder.decode(encode(ok)) == ok
    # forged for a day: malformed, dropped (and counted by the bus that receives it)
    forged = msgspec.msgpack.encode(
        {**msgspec.structs.asdict(ok), "type": "fault", "lifetime": 86400.0}
    )
    assert decoder.decode(forged) is None
    assert decoder.dropped["invalid"] == 1


@pytest.mark.parametrize(
    ("text", "ok"),
    [
        ("tcp/127.0.0.1:7447", True),
        ("tcp/0.0.0.0:0", True),
        ("tcp/[::1]:7447", True),
        ("udp/10.0.0.2:9000", True),
        ("tcp/robot-a.local:7447", True),
        ("bogus/x", False),
        ("tcp", False),
        ("tcp/", False),
        ("tcp/127.0.0.1", False),
        ("tcp/127.0.0.1:70000", False),
    ],
)
def test_endpoints_are_checked(text: str, ok: bool) -> None:
    from alliance_net.bus.config import check_endpoint

    if ok:
        assert check_endpoint(text, "--listen") == text
    else:
        with pytest.raises(ValueError, match=r"--listen"):
            check_endpoint(text, "--listen")


def test_the_default_listen_endpoint_is_loopback_alone_and_the_route_to_another_host(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import socket

    from alliance_net.bus import config

    assert config.default_listen([]) == "tcp/127.0.0.1:0"
    assert config.default_listen(["tcp/127.0.0.1:7447", "tcp/localhost:1"]) == "tcp/127.0.0.1:0"

    class Route:
        def __init__(self, *_a: object) -> None: ...
        def __enter__(self) -> Route:
            return self

        def __exit__(self, *_a: object) -> None: ...
        def connect(self, addr: tuple[str, int]) -> None:
            assert addr == ("10.1.2.3", 7447)

        def getsockname(self) -> tuple[str, int]:
            return ("10.1.2.99", 40000)  # this machine's address toward 10.1.2.3

    monkeypatch.setattr(config.socket, "socket", Route)
    assert config.default_listen(["tcp/10.1.2.3:7447"]) == "tcp/10.1.2.99:0"
    monkeypatch.setattr(
        config.socket, "getaddrinfo", lambda *_a, **_k: (_ for _ in ()).throw(socket.gaierror())
    )
    assert config.default_listen(["tcp/no-such-host:7447"]) == "tcp/0.0.0.0:0"
