"""The world server process: steps the world and moves its data over the bus.

Each physics step it takes the robots' latest commands, steps, publishes the sensor
frames that are due (each robot only on its own key), and at lower rates the clock,
a world-state snapshot and the ground truth. World faults arrive on the fleet's
``chaos/world`` key; each one applied, healed or rejected is published as a
:class:`~alliance_net.messages.WorldEvent`.

Time: with ``time_scale`` k > 0 the world runs at k times real time, and the robots
broadcast to each other over the bus. With k = 0 it runs in lockstep, as fast as the
robots keep up, and a run is a function of its inputs (see docs/lockstep.md):

- **The radio.** Each answer to a frame carries what its robot broadcast while answering
  (``ActuatorCommand.outbox``); the world's :class:`~alliance_net.radio.Radio` applies the
  transport faults per receiver and delivers each broadcast in the receiver's next frame
  (``SensorFrame.inbox``). A world with parts that act on the robots' mission
  events (a report objective, a mission's feature) judges them from the answers too, at
  the next step, in the order sent.
- **The barrier.** After sending a step's frames the world waits until every live robot
  has answered its latest frame (a live robot: in the world, its agent on the bus, not
  declared gone by the chaos controller, answered once). A frame not answered within
  ``resend_after`` wall seconds is sent again unchanged (the agent answers a frame it has
  seen with the answer it gave). ``barrier_timeout`` guards against an agent that hangs:
  the world then goes on and counts it (``barrier_timeouts``): a run with one may not
  replay.
- **Joining.** Time waits (up to ``start_timeout``) for the first answer of each robot:
  at the start, when a body joins the world while it runs, and for a robot declared back
  or started again (``WorldControl``). The join frame is made once and sent again
  unchanged, so waiting draws nothing from the world's noise.
- **Members without a body.** A central dispatcher (a baseline allocator's, never
  ALLIANCE's) takes part in lockstep as a robot with no body does: a frame at each step
  that sends robots frames, with what the radio brings it (the robots' allocation
  messages), and an answer that carries its orders; the barrier waits for it too.
- **Holds.** ``WorldControl.hold_at`` stops the world at the first step at or past that
  sim time; it publishes a held :class:`~alliance_net.messages.Clock` (with each robot's
  active task) and a fresh ground truth, and waits for a later hold. The chaos controller
  injects every fault at a hold, so faults happen at their sim time, never late, and time
  advances only as the scenario says even when every robot is dead or frozen.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterable

import msgspec

from alliance_net.bus.base import Bus
from alliance_net.clock import WALL
from alliance_net.clock import Clock as TimeSource
from alliance_net.core.central import DISPATCHER
from alliance_net.messages import (
    ActuatorCommand,
    Allocation,
    Broadcast,
    Clock,
    FaultDirective,
    HealDirective,
    MissionEvent,
    SensorFrame,
    WorldControl,
    WorldEvent,
    WorldFault,
    WorldHeal,
)
from alliance_net.radio import Radio
from alliance_net.schema import TransportDirective, WorldDirective
from alliance_net.settle import settle
from alliance_net.stopflag import StopFlag
from alliance_net.worlds.spec import WorldSpec
from world_server.world import World

log = logging.getLogger(__name__)

LEAVE_GRACE = 3.0
"""Wall seconds the lockstep barrier still waits for an agent that left the bus unasked (a
crash): its launcher says within about a second that it crashed (``WorldControl.gone``),
so the step it drops out at is the scenario's, not the operating system's."""


class WorldServer:
    def __init__(
        self,
        spec: WorldSpec,
        bus: Bus,
        *,
        time_scale: float = 1.0,
        seed: int | None = None,
        start_timeout: float = 10.0,
        barrier_timeout: float = 10.0,
        resend_after: float = 0.5,
        hold_at: float | None = None,
        clock: TimeSource = WALL,
        dispatcher: bool = False,
    ) -> None:
        self.clock = clock
        """Wall time: real-time pacing and the lockstep and start waits."""
        if time_scale < 0:
            raise ValueError("time_scale must be >= 0 (0: as fast as the robots keep up)")
        self.world = World(spec, seed)
        self.bus = bus
        self.time_scale = time_scale
        self.lockstep = time_scale == 0
        self.start_timeout = start_timeout
        self.barrier_timeout = barrier_timeout
        self.resend_after = resend_after
        self.hold_at = hold_at
        self.stop_event = StopFlag()
        self.events: list[WorldEvent] = []
        self.radio = Radio(spec.radio.range)
        self.listeners: tuple[str, ...] = (DISPATCHER,) if dispatcher and self.lockstep else ()
        """Members without a body that take part in lockstep (a central dispatcher)."""
        self._listener_seq: dict[str, int] = {}
        self._left: dict[str, float] = {}
        """Members that left the bus with nobody saying why, and since when (wall s)."""
        self._sent: dict[str, tuple[SensorFrame, float]] = {}
        """robot → the latest frame sent to it, and the wall time it was last sent."""
        self._answered: dict[str, int] = {}  # robot → seq of its latest answer
        self._joining: dict[str, float] = {}  # robot → wall deadline of its first answer
        self._pending: dict[str, SensorFrame] = {}  # the frame a joining robot is sent
        self._carry: dict[str, tuple[Broadcast, ...]] = {}
        """What a join frame made again (after a world fault) brings over from the first."""
        self._task: dict[str, str] = {}
        self._gone: set[str] = set()
        self.hears_events = self.world.hears_events
        """Some part of the world acts on the robots' mission events."""
        self._events_due: list[tuple[float, str, int, MissionEvent]] = []
        """Mission events heard and not applied yet, with their stamps (sent sim time, robot,
        number): applied at the next step, in that order."""
        self._heard = itertools.count()
        self._counted_now: tuple[str, ...] | None = None
        keys = bus.keys
        bus.lockstep = self.lockstep
        bus.subscribe(keys.key("robot/*/cmd"), ActuatorCommand, self._on_cmd)
        bus.subscribe(keys.chaos_world, WorldDirective, self._on_directive)
        bus.subscribe(keys.world_control, WorldControl, self._on_control)
        if self.lockstep:
            bus.subscribe(keys.chaos, TransportDirective, self._on_transport, faults=False)
        elif self.hears_events:
            # the world's referees (a report objective) and people (a mission's feature)
            # hear every robot's mission events, whatever the faults do to the radio
            bus.subscribe(keys.key("robot/*/event"), MissionEvent, self._on_event, faults=False)
        bus.watch_members()
        self.paused = False
        bus.declare_alive()
        self.completed_at: float | None = None

    # -- inputs ---------------------------------------------------------------------------

    def _on_cmd(self, key: str, cmd: ActuatorCommand, sender: str) -> None:
        robot = cmd.robot
        if key != self.bus.keys.cmd(robot):
            self.bus.counters["cmd_key_mismatch"] += 1
            return
        if self.lockstep:
            sent = self._sent.get(robot)
            if cmd.seq < 0:
                # an agent's stop on its own (it heard no frame for a wall second: the world
                # was holding, or paused for another agent's start): in lockstep only
                # answers to frames move the wheels, or the physics would depend on when
                # the operating system let that stop through
                self.bus.counters["lockstep_stops_ignored"] += 1
                return
            if (
                sent is None
                or cmd.seq != sent[0].seq
                or cmd.seq <= self._answered.get(robot, -1)
                or robot in self._gone
            ):
                # an answer given twice, or from before the agent's stop (flushed at a
                # thaw): it neither moves the wheels nor counts as the answer time waits for
                self.bus.counters["lockstep_stale_answers_ignored"] += 1
                return
            if robot not in self._answered:
                self._recount()
            self._answered[robot] = cmd.seq
            self._task[robot] = cmd.task
            self._broadcast(robot, sent[0].sim_time, cmd)
        else:
            self._answered[robot] = max(self._answered.get(robot, -1), cmd.seq)
            self._task[robot] = cmd.task
        self.world.command(cmd)

    def _broadcast(self, robot: str, sent: float, cmd: ActuatorCommand) -> None:
        """Lockstep: hand what ``robot`` broadcast at its frame of sim time ``sent`` to the
        radio, and its mission events to the world's own ears."""
        if not cmd.outbox:
            return
        w = self.world
        robots = [r for r in w.robots if r != robot]
        listening = [r for r in self.listeners if r != robot]
        where = None
        if self.radio.range is not None:
            where = {r: (b.body.position.x, b.body.position.y) for r, b in w.robots.items()}
        now = self.clock.now()
        for m in cmd.outbox:
            if m.robot != robot:  # in another robot's name: not this robot's to send
                self.bus.counters["radio_spoofed"] += 1
                continue
            # a listener (the dispatcher) hears the robots' allocation messages only
            receivers = robots + listening if isinstance(m, Allocation) else robots
            self.radio.send(robot, m, sent, receivers, now, where)
            if self.hears_events and isinstance(m, MissionEvent):
                self._events_due.append((sent, robot, next(self._heard), m))

    def _on_transport(
        self, _key: str, directive: FaultDirective | HealDirective, _sender: str
    ) -> None:
        match directive:
            case FaultDirective():
                self.radio.apply(directive, self.clock.now())
            case HealDirective():
                self.radio.heal(directive.ids)

    def _on_event(self, key: str, ev: MissionEvent, sender: str) -> None:
        if key != self.bus.keys.event(ev.robot):
            return  # an event in another robot's name is not that robot's report
        o = self.bus.origin  # the stamp: a copy of an event is stamped when it is sent
        sent, n = (o.sim_time, o.seq) if o is not None and o.seq >= 0 else (ev.sim_time, ev.seq)
        self._events_due.append((sent, ev.robot, n, ev))

    def _apply_events(self) -> None:
        """The mission events heard since the last step, in the order they were sent. In
        lockstep they came with the answers the barrier waited for, so which events a step
        applies, and where each robot stands then, is the same in every run."""
        if not self._events_due:
            return
        due, self._events_due = sorted(self._events_due, key=lambda e: e[:3]), []
        for _t, _robot, _n, ev in due:
            met = self.world.hear_event(ev.robot, ev.kind, ev.sim_time)
            if met is not None:
                log.info("%s: %s at sim time %.2f", ev.robot, met, ev.sim_time)

    def _on_directive(self, _key: str, directive: WorldFault | WorldHeal, _sender: str) -> None:
        before = set(self.world.robots)
        match directive:
            case WorldFault():
                self._publish_event(self.world.apply_fault(directive))
            case WorldHeal():
                for ev in self.world.heal(directive.ids):
                    self._publish_event(ev)
        after = set(self.world.robots)
        self._recount()
        for rid in before - after:  # a body that left hears nothing more
            self.radio.forget(rid)
            self._carry.pop(rid, None)
        for rid in list(self._pending):  # a joining robot's frame shows the world as it is now
            self._carry[rid] = self._pending.pop(rid).inbox  # (and keeps what it brought)
        self._join(after - before, fresh=True)

    def _join(self, robots: Iterable[str], fresh: bool) -> None:
        """Robots that came into the world (added, put back by a heal, started again,
        thawed): in lockstep, time waits for their agents' first answer as it does at the
        start. ``fresh``: a new start of its agent, which hears nothing sent before now."""
        deadline = self.clock.now() + self.start_timeout
        self._recount()
        for rid in robots:
            self._gone.discard(rid)
            self._joining[rid] = deadline
            if fresh:
                self.radio.forget(rid)
                self._carry.pop(rid, None)

    def _on_control(self, _key: str, ctl: WorldControl, sender: str) -> None:
        if ctl.paused is not None and ctl.paused != self.paused:
            log.info("world %s by %s", "paused" if ctl.paused else "resumed", sender)
            self.paused = ctl.paused
        if ctl.hold_at is not None:
            self.hold_at = ctl.hold_at
        if ctl.gone:
            self._recount()
        for rid in ctl.gone:
            self._gone.add(rid)
            self._joining.pop(rid, None)
            frame = self._pending.pop(rid, None)
            if frame is not None:  # what its join frame brought waits for the next one
                self._carry[rid] = frame.inbox
        # a thaw of an agent the world does not count as stopped changes nothing; what its
        # teammates broadcast meanwhile waits in the radio for its next frame
        here = (*self.world.robots, *self.listeners)
        self._join([r for r in ctl.back if r in here and r in self._gone], False)
        self._join([r for r in ctl.started if r in here], fresh=True)

    def _publish_event(self, ev: WorldEvent) -> None:
        self.events.append(ev)
        log.info("world fault %s %s %s %s", ev.event, ev.fault, ev.kind, ev.detail)
        self.bus.publish(self.bus.keys.world_events, ev)

    # -- who takes part in the barrier -------------------------------------------------------

    def live(self) -> list[str]:
        """The robots the lockstep barrier waits for: in the world, their agent answering
        (on the bus, or off it for less than ``LEAVE_GRACE``), not declared gone, not still
        joining."""
        members = self.bus.members()
        alive = {m for role, m in members if role in ("agent", "dispatcher")}
        now = self.clock.now()
        out = []
        for r in (*self.world.robots, *self.listeners):
            if r not in self._answered or r in self._gone or r in self._joining:
                continue
            if r in alive:
                self._left.pop(r, None)
            elif now - self._left.setdefault(r, now) > LEAVE_GRACE:
                continue  # gone from the bus a while, and nobody said why: go on without it
            out.append(r)
        return sorted(out)

    def _listener_frame(self, rid: str) -> SensorFrame:
        """A bodiless member's frame: the step's time, who is live, and its radio."""
        seq = self._listener_seq[rid] = self._listener_seq.get(rid, 0) + 1
        t = self.world.sim_time
        return SensorFrame(
            robot=rid,
            seq=seq,
            sim_time=t,
            lockstep=True,
            alive=self._counted(),
            inbox=self.radio.deliver(rid, t),
        )

    def _lockstep_frame(self, frame: SensorFrame) -> SensorFrame:
        """In lockstep a frame says so, which robots the world counts as live (those in the
        world, not declared gone, that have answered or are joining: by the steps of the
        scenario, not by when the operating system reports a process gone), and brings the
        teammates' broadcasts due by its time."""
        if not self.lockstep:
            return frame
        inbox = self.radio.deliver(frame.robot, frame.sim_time)
        return msgspec.structs.replace(frame, lockstep=True, alive=self._counted(), inbox=inbox)

    def _counted(self) -> tuple[str, ...]:
        """The robots counted as live, worked out again only after a change of the bodies,
        of who is gone or joining, or a first answer (:meth:`_recount`)."""
        if self._counted_now is None:
            self._counted_now = tuple(
                r
                for r in sorted(self.world.robots)
                if r not in self._gone and (r in self._answered or r in self._joining)
            )
        return self._counted_now

    def _recount(self) -> None:
        self._counted_now = None

    def _send(self, frame: SensorFrame) -> None:
        self.bus.publish(self.bus.keys.sense(frame.robot), frame)
        self._sent[frame.robot] = (frame, self.clock.now())

    # -- the loop -----------------------------------------------------------------------------

    def wait_for_agents(self, timeout: float) -> list[str]:
        """Before time starts: send the first frames again and again until every robot in
        the world has answered one (its agent's subscription has reached this process),
        or ``timeout`` wall seconds pass. Returns the robots that never answered."""
        deadline = self.clock.now() + timeout
        for rid in (*self.world.robots, *self.listeners):
            self._joining[rid] = deadline
        return self._wait_for_joining()

    def run(self, duration: float | None = None, stop_when_complete: bool = False) -> None:
        w = self.world
        keys = self.bus.keys
        p = w.spec.physics
        silent = self.wait_for_agents(self.start_timeout)
        if silent:
            log.warning("starting without an answer from %s", ", ".join(silent))
        settle()
        next_clock = next_state = next_truth = 0.0
        wall0 = self.clock.now()
        sim0 = w.sim_time
        while not self.stop_event.is_set():
            if duration is not None and w.sim_time >= duration - 1e-9:
                break
            self.bus.dispatch(0.0)
            if self.lockstep and self.hold_at is not None and w.sim_time + 1e-9 >= self.hold_at:
                self._hold()
                continue
            if self.paused:
                self.bus.dispatch(0.05)
                wall0 = self.clock.now()  # real-time pacing restarts after a pause
                sim0 = w.sim_time
                continue
            self._apply_events()
            w.step()
            frames = w.frames_due()
            for due in frames:
                if self.lockstep and due.robot in self._gone:
                    # stopped on purpose (frozen, killed): in lockstep it gets no frames to
                    # work through when it runs again, only the current one (see _join)
                    continue
                self._send(self._lockstep_frame(due))
            if frames and self.lockstep:
                for rid in self.listeners:
                    if rid not in self._gone and rid not in self._joining:
                        self._send(self._listener_frame(rid))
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
                self._barrier()
        if self.stop_event.reason:
            log.info("world server stopping on %s", self.stop_event.reason)

    def _hold(self) -> None:
        """Stopped at the hold time: say so once, then wait for a later hold."""
        w, keys = self.world, self.bus.keys
        held_at = self.hold_at
        self.bus.counters["holds"] += 1
        self.bus.publish(keys.world_truth, w.truth())
        self.bus.publish(
            keys.clock,
            Clock(
                sim_time=w.sim_time,
                step=w.steps,
                time_scale=self.time_scale,
                held=True,
                active={r: t for r, t in sorted(self._task.items()) if r in self.world.robots},
            ),
        )
        while not self.stop_event.is_set() and self.hold_at == held_at:
            self.bus.dispatch(0.05)
        # a robot declared back (or added) while held is waited for before time goes on
        for rid in self._wait_for_joining():
            log.warning("%s joined the world but its agent never answered", rid)

    def _unanswered(self, robots: Iterable[str]) -> list[str]:
        return [r for r in robots if self._answered.get(r, -1) < self._sent[r][0].seq]

    def _send_again(self, robots: Iterable[str]) -> None:
        """Send a frame not answered within ``resend_after`` again, unchanged (the
        transport may have dropped it, or the agent's subscription came late)."""
        now = self.clock.now()
        for rid in robots:
            frame, at = self._sent[rid]
            if now - at >= self.resend_after:
                self.bus.counters["frames_resent"] += 1
                self._send(frame)

    def _wait_for_joining(self) -> list[str]:
        """Hold time until each robot that joined the world has answered its join frame
        (or ``start_timeout`` wall seconds pass): its agent may be up (alive on the bus)
        before its subscription has reached this process. The join frame is made once and
        sent again unchanged; it brings what the radio holds for the robot. Returns the
        robots that never answered."""
        w = self.world
        silent: list[str] = []
        while self._joining and not self.stop_event.is_set():
            now = self.clock.now()
            for rid, deadline in list(self._joining.items()):
                frame = self._pending.get(rid)
                if (rid not in w.robots and rid not in self.listeners) or (
                    frame is not None and self._answered.get(rid, -1) >= frame.seq
                ):
                    self._recount()
                    del self._joining[rid]
                    self._pending.pop(rid, None)
                elif now >= deadline:
                    self._recount()
                    log.warning(
                        "%s: no answer to its join frame in %.0f s", rid, self.start_timeout
                    )
                    silent.append(rid)
                    del self._joining[rid]
                    self._pending.pop(rid, None)
            fresh = []
            for rid in self._joining:
                if rid not in self._pending:
                    made = (
                        self._listener_frame(rid)
                        if rid in self.listeners
                        else self._lockstep_frame(w.frame(rid))
                    )
                    carried = self._carry.pop(rid, ())
                    if carried:
                        made = msgspec.structs.replace(made, inbox=carried + made.inbox)
                    self._pending[rid] = made
                    self._send(made)
                    fresh.append(rid)
            self._send_again(r for r in self._joining if r not in fresh)
            if self._joining:
                self.bus.dispatch(0.05)
        return silent

    def _barrier(self) -> None:
        """Lockstep: wait until every live robot has answered its latest frame."""
        deadline = self.clock.now() + self.barrier_timeout
        while not self.stop_event.is_set():
            waiting = self._unanswered(self.live())
            if not waiting:
                break
            if self.clock.now() >= deadline:
                self.bus.counters["barrier_timeouts"] += 1
                log.warning(
                    "lockstep barrier: gave up waiting at sim %.2f for %s to answer",
                    self.world.sim_time,
                    ", ".join(waiting),
                )
                break
            self._send_again(waiting)
            self.bus.dispatch(0.01)
        for k, n in self.radio.counters.items():
            self.bus.counters[f"radio_{k}"] = n

    def install_signal_handlers(self) -> None:
        self.stop_event.catch_signals()
