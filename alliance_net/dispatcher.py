"""The central dispatcher process: a baseline allocator to compare ALLIANCE against.

One process for the fleet (``alliance dispatcher``), started by the launcher when a run
picks the ``central`` allocator. It hears every robot's ``state`` and membership and
sends each robot its ``order`` (:class:`alliance_net.core.central.Dispatcher` decides).

- In lockstep the world is its radio, as it is the robots': each step's frame brings the
  robots' allocation messages, and its answer carries the orders; the world's barrier
  waits for it as for a robot, so a run is a function of its seed.
- In real time it hears the robots' messages on their ``robot/*/alloc`` keys, follows the
  world's clock, and sends its orders on ``robot/dispatcher/alloc``.

It is a process like any other: the chaos controller may kill, freeze or cut it off, and
what the robots do then is part of the comparison.
"""

from __future__ import annotations

import logging

from alliance_net.bus.base import Bus
from alliance_net.clock import WALL
from alliance_net.core.central import DISPATCHER, CentralParams, Dispatcher
from alliance_net.messages import ActuatorCommand, Allocation, Clock, SensorFrame
from alliance_net.settle import settle
from alliance_net.stopflag import StopFlag
from alliance_net.watch import WorldPresence

log = logging.getLogger(__name__)


class DispatcherProcess:
    def __init__(self, bus: Bus, spec: CentralParams, exit_without_world: float = 0.0) -> None:
        self.bus = bus
        self.dispatcher = Dispatcher(spec)
        self.stop_event = StopFlag()
        self.lockstep = False
        self.now = 0.0
        self._last_seq = -1
        self._answer: ActuatorCommand | None = None
        keys = bus.keys
        bus.subscribe(keys.sense(DISPATCHER), SensorFrame, self._on_frame)
        bus.subscribe(keys.key("robot/*/alloc"), Allocation, self._on_alloc)
        bus.subscribe(keys.clock, Clock, self._on_clock)
        bus.watch_members(on_leave=self._on_leave)
        self.world_presence = WorldPresence(bus, WALL, exit_without_world)
        bus.declare_alive()

    def _on_frame(self, _key: str, frame: SensorFrame, _sender: str) -> None:
        """Lockstep: the robots' messages of this step, and the answer with the orders."""
        if frame.robot != DISPATCHER:
            return
        if frame.seq == self._last_seq and self._answer is not None:
            self.bus.publish(self.bus.keys.cmd(DISPATCHER), self._answer)  # sent again
            return
        if frame.seq <= self._last_seq:
            return
        if not self.lockstep:
            self.lockstep = True
            settle()
        self._last_seq = frame.seq
        self.now = frame.sim_time
        d = self.dispatcher
        for m in frame.inbox:
            if isinstance(m, Allocation):
                d.hear(m, frame.sim_time)
        if frame.alive is not None:
            for robot in [r for r in d.states if r not in frame.alive]:
                d.depart(robot)
        orders = d.tick(frame.sim_time)
        for o in orders:  # on its own key too, for the record and the viewers
            self.bus.publish(self.bus.keys.alloc(DISPATCHER), o)
        self._answer = ActuatorCommand(
            robot=DISPATCHER, seq=frame.seq, sim_time=frame.sim_time, outbox=tuple(orders)
        )
        self.bus.publish(self.bus.keys.cmd(DISPATCHER), self._answer)

    def _on_alloc(self, key: str, m: Allocation, _sender: str) -> None:
        if self.lockstep or m.robot == DISPATCHER:
            return  # (in lockstep the frames bring them)
        if key != self.bus.keys.alloc(m.robot):
            self.bus.counters["refused_spoofed"] += 1
            return
        self.dispatcher.hear(m, self.now)

    def _on_clock(self, _key: str, c: Clock, _sender: str) -> None:
        self.now = max(self.now, c.sim_time)

    def _on_leave(self, role: str, member: str) -> None:
        if role == "agent" and not self.lockstep:  # (in lockstep, frames say who is live)
            self.dispatcher.depart(member)

    def run(self) -> None:
        while not self.stop_event.is_set():
            self.bus.dispatch(0.05)
            if not self.lockstep:
                for o in self.dispatcher.tick(self.now):
                    self.bus.publish(self.bus.keys.alloc(DISPATCHER), o)
            if self.world_presence.gone_for_good():
                log.warning("the world left the bus; stopping")
                break

    def install_signal_handlers(self) -> None:
        self.stop_event.catch_signals()
