"""The world server process: steps the world and moves its data over the bus.

Each physics step it takes the robots' latest commands, steps, publishes the sensor
frames that are due (each robot only on its own key), and at lower rates the clock,
a world-state snapshot and the ground truth. World faults arrive on the fleet's
``chaos/world`` key; each one applied, healed or rejected is published as a
:class:`~alliance_net.messages.WorldEvent`.

Time: with ``time_scale`` k > 0 the world runs at k times real time; with k = 0 it runs
as fast as the robots keep up (lockstep: after sending frames it waits, up to
``lockstep_timeout`` wall seconds, until every robot that has commanded it has answered
its latest frame, so a dead or frozen robot slows the world only by that timeout). In
lockstep, time also waits (up to ``start_timeout``) for the first answer of each robot:
at the start, and when a body joins the world while it runs (added, or put back).
"""

from __future__ import annotations

import logging
import math

from alliance_net.bus.base import Bus
from alliance_net.clock import WALL
from alliance_net.clock import Clock as TimeSource
from alliance_net.messages import (
    ActuatorCommand,
    Clock,
    WorldControl,
    WorldEvent,
    WorldFault,
    WorldHeal,
)
from alliance_net.schema import WorldDirective
from alliance_net.stopflag import StopFlag
from alliance_net.worlds.spec import WorldSpec
from world_server.world import World

log = logging.getLogger(__name__)


class WorldServer:
    def __init__(
        self,
        spec: WorldSpec,
        bus: Bus,
        *,
        time_scale: float = 1.0,
        seed: int | None = None,
        lockstep_timeout: float = 1.0,
        start_timeout: float = 10.0,
        clock: TimeSource = WALL,
    ) -> None:
        self.clock = clock
        """Wall time: real-time pacing and the lockstep and start waits."""
        if time_scale < 0:
            raise ValueError("time_scale must be >= 0 (0: as fast as the robots keep up)")
        self.world = World(spec, seed)
        self.bus = bus
        self.time_scale = time_scale
        self.lockstep_timeout = lockstep_timeout
        self.start_timeout = start_timeout
        self.stop_event = StopFlag()
        self.events: list[WorldEvent] = []
        self._last_frame: dict[str, int] = {}
        self._commanders: dict[str, float] = {}  # robot → wall time of its last command
        self._joining: dict[str, tuple[float, float]] = {}  # robot → (joined, deadline), wall
        keys = bus.keys
        bus.subscribe(keys.key("robot/*/cmd"), ActuatorCommand, self._on_cmd)
        bus.subscribe(keys.chaos_world, WorldDirective, self._on_directive)
        bus.subscribe(keys.world_control, WorldControl, self._on_control)
        self.paused = False
        bus.declare_alive()
        self.completed_at: float | None = None

    # -- inputs ---------------------------------------------------------------------------

    def _on_cmd(self, key: str, cmd: ActuatorCommand, sender: str) -> None:
        if key != self.bus.keys.cmd(cmd.robot):
            self.bus.counters["cmd_key_mismatch"] += 1
            return
        if self.world.command(cmd):
            self._commanders[cmd.robot] = self.clock.now()

    def _on_directive(self, _key: str, directive: WorldFault | WorldHeal, _sender: str) -> None:
        before = set(self.world.robots)
        match directive:
            case WorldFault():
                self._publish_event(self.world.apply_fault(directive))
            case WorldHeal():
                for ev in self.world.heal(directive.ids):
                    self._publish_event(ev)
        self._note_joined(before)

    def _note_joined(self, before: set[str]) -> None:
        """Bodies that came into the world (added, or put back by a heal): in lockstep, time
        waits for their agents' first answer as it does at the start."""
        now = self.clock.now()
        for rid in set(self.world.robots) - before:
            self._joining[rid] = (now, now + self.start_timeout)

    def _on_control(self, _key: str, ctl: WorldControl, sender: str) -> None:
        if ctl.paused != self.paused:
            log.info("world %s by %s", "paused" if ctl.paused else "resumed", sender)
        self.paused = ctl.paused

    def _publish_event(self, ev: WorldEvent) -> None:
        self.events.append(ev)
        log.info("world fault %s %s %s %s", ev.event, ev.fault, ev.kind, ev.detail)
        self.bus.publish(self.bus.keys.world_events, ev)

    # -- the loop -----------------------------------------------------------------------------

    def wait_for_agents(self, timeout: float) -> list[str]:
        """Before time starts: send the first frames again and again until every robot in
        the world has answered one (its agent's subscription has reached this process),
        or ``timeout`` wall seconds pass. Returns the robots that never answered."""
        now = self.clock.now()
        for rid in self.world.robots:
            self._joining[rid] = (now - 1e-9, now + timeout)
        return self._wait_for_joining()

    def run(self, duration: float | None = None, stop_when_complete: bool = False) -> None:
        w = self.world
        keys = self.bus.keys
        p = w.spec.physics
        silent = self.wait_for_agents(self.start_timeout)
        if silent:
            log.warning("starting without an answer from %s", ", ".join(silent))
        next_clock = next_state = next_truth = 0.0
        wall0 = self.clock.now()
        sim0 = w.sim_time
        while not self.stop_event.is_set():
            if duration is not None and w.sim_time >= duration - 1e-9:
                break
            self.bus.dispatch(0.0)
            if self.paused:
                self.bus.dispatch(0.05)
                wall0 = self.clock.now()  # real-time pacing restarts after a pause
                sim0 = w.sim_time
                continue
            w.step()
            for frame in w.frames_due():
                self.bus.publish(keys.sense(frame.robot), frame)
                self._last_frame[frame.robot] = frame.seq
            if w.sim_time + 1e-9 >= next_clock:
                self.bus.publish(
                    keys.clock, Clock(sim_time=w.sim_time, step=w.steps, time_scale=self.time_scale)
                )
                next_clock = w.sim_time + 1.0 / p.clock_rate
            if w.sim_time + 1e-9 >= next_state:
                self.bus.publish(keys.world_state, w.state())
                next_state = w.sim_time + 1.0 / p.state_rate
            if w.sim_time + 1e-9 >= next_truth:
                truth = w.truth()
                self.bus.publish(keys.world_truth, truth)
                next_truth = w.sim_time + 1.0 / p.truth_rate
                if truth.complete and self.completed_at is None:
                    self.completed_at = w.sim_time
                    log.info("mission complete at sim time %.2f", w.sim_time)
                    if stop_when_complete:
                        break
            if self.time_scale > 0:
                target = wall0 + (w.sim_time - sim0) / self.time_scale
                while not self.stop_event.is_set():
                    left = target - self.clock.now()
                    if left <= 0:
                        break
                    self.bus.dispatch(0.0)
                    self.clock.sleep(min(left, 0.05))
            else:
                for rid in self._wait_for_joining():
                    log.warning("%s joined the world but its agent never answered", rid)
                self._wait_for_robots()
        if self.stop_event.reason:
            log.info("world server stopping on %s", self.stop_event.reason)

    def _wait_for_joining(self) -> list[str]:
        """Lockstep: hold time until each robot that joined the world has answered a frame
        sent after it joined (or ``start_timeout`` wall seconds pass). Its agent may be up
        (alive on the bus) before its subscription has reached this process; without the
        wait, time ran on meanwhile, by several sim seconds on a loaded machine."""
        w = self.world
        silent: list[str] = []
        while self._joining and not self.stop_event.is_set():
            now = self.clock.now()
            for rid, (joined, deadline) in list(self._joining.items()):
                if rid not in w.robots or self._commanders.get(rid, -math.inf) > joined:
                    del self._joining[rid]
                elif now >= deadline:
                    silent.append(rid)
                    del self._joining[rid]
            if not self._joining:
                return silent
            for rid in self._joining:
                frame = w.frame(rid)
                self.bus.publish(self.bus.keys.sense(rid), frame)
                self._last_frame[rid] = frame.seq
            self.bus.dispatch(0.1)
        return silent

    def _wait_for_robots(self) -> None:
        deadline = self.clock.now() + self.lockstep_timeout
        while not self.stop_event.is_set():
            now = self.clock.now()
            waiting = [
                r
                for r, seq in self._last_frame.items()
                if r in self.world.robots
                and now - self._commanders.get(r, -1e9) < 2.0  # a robot that is commanding it
                and self.world.robots[r].last_cmd_seq < seq
            ]
            if not waiting or now >= deadline:
                return
            self.bus.dispatch(min(0.01, deadline - now))

    def install_signal_handlers(self) -> None:
        self.stop_event.catch_signals()
