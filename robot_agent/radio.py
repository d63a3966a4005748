"""Where a robot's inbox comes from and where its outbox goes: the agent's one seam
between a lockstep world and a real-time fleet.

- :class:`PeerRadio` (real time, and real robots): teammates' broadcasts arrive over the
  bus, on their own keys, through the bus's fault layer; what the robot broadcasts goes
  out on its own keys.
- :class:`WorldRadio` (lockstep): the world is the radio. Each frame brings what the world
  delivers to this robot at that step (``SensorFrame.inbox``), and the robot's answer to
  the frame carries what it broadcast while answering (``ActuatorCommand.outbox``); it
  still publishes each broadcast on its own keys, for the record and the viewers.

Either way a tick sees its teammates' messages in one order: sent sim time, sender,
activity before event, number.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from alliance_net.bus.base import Bus
from alliance_net.messages import (
    Activity,
    Allocation,
    Broadcast,
    MissionEvent,
    SensorFrame,
    rank,
)


class Radio(Protocol):
    def inbox(self, frame: SensorFrame) -> list[tuple[float, Broadcast]]:
        """The teammates' broadcasts due at this frame, with the sim time each was sent
        at, in the order the robot applies them."""
        ...

    def send(self, message: Broadcast) -> None:
        """Broadcast one of this robot's messages."""
        ...

    def outbox(self) -> tuple[Broadcast, ...]:
        """What the robot broadcast since the last answer, for the answer to carry."""
        ...


def _key(bus: Bus, m: Broadcast) -> str:
    keys = bus.keys
    if isinstance(m, Activity):
        return keys.activity(m.robot)
    return keys.event(m.robot) if isinstance(m, MissionEvent) else keys.alloc(m.robot)


class PeerRadio:
    """Teammates heard over the bus, peer to peer (or through a router)."""

    def __init__(
        self, bus: Bus, robot: str, refuse: Callable[[str], None], allocations: bool = False
    ) -> None:
        self.bus = bus
        self.robot = robot
        self._refuse = refuse
        self._queue: list[tuple[float, str, int, int, Broadcast]] = []
        keys = bus.keys
        bus.subscribe(keys.key("robot/*/activity"), Activity, self._on_broadcast)
        bus.subscribe(keys.key("robot/*/event"), MissionEvent, self._on_broadcast)
        if allocations:  # (a baseline allocator's; ALLIANCE sends none)
            bus.subscribe(keys.key("robot/*/alloc"), Allocation, self._on_broadcast)

    def _on_broadcast(self, key: str, m: Broadcast, _sender: str) -> None:
        if m.robot == self.robot:
            return
        if key != _key(self.bus, m):
            self._refuse("spoofed")
            return
        origin = self.bus.origin
        stamped = origin is not None and origin.seq >= 0
        sent = origin.sim_time if stamped and origin is not None else m.sim_time
        seq = origin.seq if stamped and origin is not None else 0
        self._queue.append((sent, m.robot, rank(m), seq, m))

    def inbox(self, frame: SensorFrame) -> list[tuple[float, Broadcast]]:
        self.bus.advance_sim(frame.sim_time)  # copies a fault held until now come in first
        if not self._queue:
            return []
        due, self._queue = sorted(self._queue, key=lambda e: e[:4]), []
        return [(e[0], e[4]) for e in due]

    def send(self, message: Broadcast) -> None:
        self.bus.publish(_key(self.bus, message), message)

    def outbox(self) -> tuple[Broadcast, ...]:
        return ()


class WorldRadio:
    """Lockstep: the world carries every broadcast (see :mod:`alliance_net.radio`)."""

    def __init__(self, bus: Bus, robot: str) -> None:
        self.bus = bus
        self.robot = robot
        self._out: list[Broadcast] = []

    def inbox(self, frame: SensorFrame) -> list[tuple[float, Broadcast]]:
        return [(m.sim_time, m) for m in frame.inbox if m.robot != self.robot]

    def send(self, message: Broadcast) -> None:
        self.bus.publish(_key(self.bus, message), message)
        self._out.append(message)

    def outbox(self) -> tuple[Broadcast, ...]:
        out, self._out = tuple(self._out), []
        return out
