"""One schema per key: which message type (or tagged union) may appear on each key.

Every part that reads the bus decodes through this table, so a key has exactly one
decoder: the bus's subscriptions, the recorder's reader and the fuzz tests. A key that
carries several kinds (fault and heal directives on ``chaos/transport``) carries a
tagged union, decoded in one pass; the handler tells the kinds apart with ``match``.

Patterns are relative to the fleet prefix (``*`` is one chunk, ``**`` any number).
"""

from __future__ import annotations

from typing import Any

from alliance_net.keys import key_matches
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    AgentCrash,
    Allocation,
    BusStats,
    Clock,
    FaultDirective,
    HealDirective,
    HostReport,
    MissionEvent,
    MotivationTrace,
    ProcessControl,
    SensorFrame,
    WorldControl,
    WorldEvent,
    WorldFault,
    WorldHeal,
    WorldState,
    WorldTruth,
)

TransportDirective = FaultDirective | HealDirective
"""What ``chaos/transport`` carries."""
WorldDirective = WorldFault | WorldHeal
"""What ``chaos/world`` carries."""

SCHEMA: tuple[tuple[str, Any], ...] = (
    ("robot/*/activity", Activity),
    ("robot/*/event", MissionEvent),
    ("robot/*/alloc", Allocation),
    ("robot/*/trace", MotivationTrace),
    ("robot/*/cmd", ActuatorCommand),
    ("world/*/sense", SensorFrame),
    ("clock", Clock),
    ("world/state", WorldState),
    ("world/truth", WorldTruth),
    ("world/events", WorldEvent),
    ("world/control", WorldControl),
    ("chaos/transport", TransportDirective),
    ("chaos/world", WorldDirective),
    ("host/*/ctl", ProcessControl),
    ("host/*/status", HostReport),
    ("stats/*/*", BusStats),
    ("launcher/crash", AgentCrash),
)
"""(key pattern, the type every message on it has)."""

DROP_WHEN_CONGESTED = ("world/*/sense", "world/state", "robot/*/trace", "stats/*/*")
"""What a publisher drops rather than waits on when a peer's queue is full (a frozen or
unreachable subscriber must not hold the publisher): each message is replaced by the next
(the world resends a frame to a robot it waits for)."""

RECORDED_IN_LOCKSTEP = ("world/*/sense", "robot/*/trace")
"""What a congested link waits on rather than drops in lockstep: the record (and the
decision digest) holds every frame and every decision tick. The world sends no frame to
an agent it counts as stopped, so no frozen subscriber holds it; in real time these drop."""

LOCKSTEP_KEYS = ("robot/*/cmd", "world/**", "clock")
"""The lockstep protocol between the world and the robots: no transport fault touches it in
a lockstep world (a sensor or effector fault is a world fault)."""


def carried_on(relative_key: str) -> Any | None:
    """The type of the messages on a key (relative to the fleet prefix), or None for a key
    outside the schema. A subscription's pattern is looked up the same way: it names the
    pattern itself (``robot/*/activity``) or one key under it (``robot/r1/activity``)."""
    for pattern, type_ in SCHEMA:
        if pattern == relative_key or key_matches(pattern, relative_key):
            return type_
    return None


def type_name(type_: Any) -> str:
    args = getattr(type_, "__args__", None)
    if args:
        return " | ".join(a.__name__ for a in args)
    return str(getattr(type_, "__name__", type_))
