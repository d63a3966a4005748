"""The recorder process: appends everything on the fleet's key space to the run directory.

It listens with faults off (it is an observer, not a member the chaos controller
targets), stores payloads undecoded, records membership joins and leaves, and flushes
at least twice a second, so a recorder killed with SIGKILL leaves a record that reads
cleanly up to its last flush (see :mod:`alliance_net.record`).
"""

from __future__ import annotations

import logging
import os
import time

from alliance_net.bus.base import Bus
from alliance_net.codec import encode
from alliance_net.record import RecordWriter
from alliance_net.stopflag import StopFlag
from alliance_net.watch import WorldPresence

log = logging.getLogger(__name__)


class Recorder:
    def __init__(
        self,
        bus: Bus,
        directory: str | os.PathLike[str],
        flush_every: float = 0.5,
        exit_without_world: float = 0.0,
    ) -> None:
        self.bus = bus
        self.writer = RecordWriter(directory, flush_every)
        self.stop_event = StopFlag()
        keys = bus.keys
        bus.subscribe_raw(keys.everything, self._on_message)
        bus.watch_members(self._on_join, self._on_leave)
        self.world_presence = WorldPresence(bus, bus.clock, exit_without_world)
        """Recording stops once the world has been off the bus ``exit_without_world`` wall
        seconds (0: never)."""
        bus.declare_alive()

    def _on_message(self, key: str, payload: bytes, sender: str) -> None:
        self.writer.append("msg", key, sender, payload)

    def _on_join(self, role: str, member: str) -> None:
        self.writer.append("join", self.bus.keys.alive(role, member), member, b"")

    def _on_leave(self, role: str, member: str) -> None:
        self.writer.append("leave", self.bus.keys.alive(role, member), member, b"")

    def run(self) -> None:
        try:
            while not self.stop_event.is_set():
                self.bus.dispatch(0.1)
                self.writer.maybe_flush()
                if self.world_presence.gone_for_good():
                    log.warning(
                        "the world left the bus %.0f s ago; stopping",
                        self.world_presence.gone_for(),
                    )
                    break
        finally:
            # what has arrived is recorded before it goes (up to a second of it)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and self.bus.dispatch(0.05):
                pass
            # its own counters go straight into the record: its bus is closing
            member = self.bus.member
            stats = encode(self.bus.stats(final=True))
            self.writer.append("msg", self.bus.keys.stats(member.role, member.id), member.id, stats)
            self.writer.close()
            log.info("recorded %d entries to %s", self.writer.count, self.writer.path)

    def install_signal_handlers(self) -> None:
        self.stop_event.catch_signals()
