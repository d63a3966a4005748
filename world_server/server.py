"""The world server process: steps the world and moves its data over the bus.

Each physics step it takes the robots' latest commands, steps, publishes the sensor
frames that are due (each robot only on its own key), and at lower rates the clock,
a world-state snapshot and the ground truth. World faults arrive on the fleet's
``chaos/world`` key; each one applied, healed or rejected is published as a
:class:`~alliance_net.messages.WorldEvent`.

Time: with ``time_scale`` k > 0 the world runs at k times real time. With k = 0 it runs
in lockstep, as fast as the robots keep up, and a run is a function of its inputs (see
docs/lockstep.md):

- **The barrier.** After sending a step's frames the world waits until every live robot
  has answered its latest frame, and until every peer message (activity, events) that any
  live robot had sent when it answered has reached every other live robot or been lost
  to a fault there. Each answer says how many peer messages its robot has sent
  (``ActuatorCommand.sent``) and received per teammate (``heard``); a robot that receives
  more after its answer says so in a :class:`~alliance_net.messages.Heard` report. A
  world that acts on the robots' mission events (report objectives, dispensers) waits
  to have heard them too, and judges the events of a step at the next, in the order
  they were sent (:meth:`WorldServer._apply_events`). A live
  robot is one whose agent is alive on the bus, has answered once, and was not declared
  gone (``WorldControl.gone``: stopped on purpose by the chaos controller). The barrier
  has no short timeout: waiting out a slow robot is what makes a loaded machine replay
  the same run. ``barrier_timeout`` (10 wall s) guards against a message lost outside the
  fault layer (an agent stopped by SIGSTOP misses what a teammate started meanwhile sends
  it): the world then counts from there on, and the timeout is counted in its bus stats
  (``barrier_timeouts``): a run with one may not replay.
- **Joining.** Time waits (up to ``start_timeout``) for the first answer of each robot:
  at the start, when a body joins the world while it runs, and for a robot declared back
  (``WorldControl.back``). The frame sent while it waits is sent again unchanged, so
  waiting draws nothing from the world's noise.
- **Holds.** ``WorldControl.hold_at`` stops the world at the first step at or past that
  sim time; it publishes a held :class:`~alliance_net.messages.Clock` (with each robot's
  active task) and a fresh ground truth, and waits for a later hold. The chaos controller
  injects every fault at a hold, so faults happen at their sim time, never late, and time
  advances only as the scenario says even when every robot is dead or frozen.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable

import msgspec

from alliance_net.bus.base import Bus
from alliance_net.clock import WALL
from alliance_net.clock import Clock as TimeSource
from alliance_net.keys import key_owner
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    BusStats,
    Clock,
    Heard,
    MissionEvent,
    SensorFrame,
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
        barrier_timeout: float = 10.0,
        peer_barrier: bool = True,
        hold_at: float | None = None,
        clock: TimeSource = WALL,
    ) -> None:
        self.clock = clock
        """Wall time: real-time pacing and the lockstep and start waits."""
        if time_scale < 0:
            raise ValueError("time_scale must be >= 0 (0: as fast as the robots keep up)")
        self.world = World(spec, seed)
        self.bus = bus
        self.time_scale = time_scale
        self.lockstep = time_scale == 0
        self.lockstep_timeout = lockstep_timeout
        """Without the peer barrier: wall seconds a step waits for a robot's answer."""
        self.start_timeout = start_timeout
        self.barrier_timeout = barrier_timeout
        self.peer_barrier = peer_barrier
        """Off: lockstep waits for the robots' answers only (the earlier behavior, kept to
        measure what the barrier costs)."""
        self.hold_at = hold_at
        self.stop_event = StopFlag()
        self.events: list[WorldEvent] = []
        self._last_frame: dict[str, int] = {}
        self._answered: dict[str, int] = {}  # robot → seq of its latest answer
        self._commanders: dict[str, float] = {}  # robot → wall time of its last command
        self._joining: dict[str, tuple[float, float]] = {}  # robot → (joined, deadline), wall
        self._pending: dict[str, SensorFrame] = {}  # the frame a joining robot is sent
        # peer-message accounting, per start of each robot's agent (see barrier_open)
        self._boot: dict[str, int] = {}
        self._sent: dict[str, int] = {}  # by this start of the agent
        self._offset: dict[str, int] = {}  # sent by the earlier starts of the agent
        self._heard: dict[str, dict[str, int]] = {}  # by this start of the agent
        self._base: dict[str, dict[str, int]] = {}  # what teammates had sent when it started
        self._task: dict[str, str] = {}
        self._gone: set[str] = set()
        self._joins: dict[str, dict[str, int]] = {}
        """Per robot: how often it has seen each teammate's agent come onto the bus."""
        self._stopped_boot: dict[str, int] = {}
        """Per robot declared gone: the boot its agent had then (its later word is stale)."""
        self._saw: dict[str, dict[str, tuple[int | None, int]]] = {}
        """Per robot stopped: for each teammate, (its boot, its tokens the robot had seen)."""
        self._thawed: set[str] = set()
        """Robots declared back (the same process after a stop), until their join ends."""
        self._reach: dict[str, dict[str, tuple[int | None, int]]] = {}
        """Per robot started again: for each teammate, (its boot, the joins it had seen of
        this robot) when this robot went; it is reachable once that count grows."""
        self._recorded: dict[str, int] = {}
        """How often the recorder has seen each robot's agent come onto the bus (its
        ``BusStats.tokens``)."""
        self._recorder_received = 0
        self._recorded_then: dict[str, int] = {}
        """Per robot that went: that count when it went; it is recorded again once the
        count grows (see :meth:`_recorder_sees`)."""
        keys = bus.keys
        bus.lockstep = self.lockstep
        bus.subscribe(keys.key("robot/*/cmd"), ActuatorCommand, self._on_cmd)
        bus.subscribe(keys.key("robot/*/heard"), Heard, self._on_heard)
        bus.subscribe(keys.chaos_world, WorldDirective, self._on_directive)
        bus.subscribe(keys.world_control, WorldControl, self._on_control)
        bus.subscribe(keys.key("stats/recorder/*"), BusStats, self._on_recorder, faults=False)
        self.hears_events = bool(self.world.reports or self.world.dispensers)
        """The world takes part in the barrier as a listener (see :meth:`barrier_open`)."""
        self._world_heard: dict[str, int] = {}
        """Peer messages the world has received from each robot (every start of its agent):
        its activity and its mission events."""
        self._world_base: dict[str, int] = {}
        """Per robot: what the world will never receive of it (counted after a barrier
        timeout)."""
        self._events_due: list[tuple[float, str, int, MissionEvent]] = []
        """Mission events heard and not applied yet, with their stamps (sent sim time, robot,
        number): applied at the next step, in that order."""
        if self.hears_events:
            # the referee of a report objective and the people at a dispenser hear every
            # robot's mission events, whatever the faults do to the robots' radio; the
            # activity is only counted, so that the barrier can tell when the world has
            # heard everything a robot sent (its answers count both)
            bus.subscribe(keys.key("robot/*/event"), MissionEvent, self._on_event, faults=False)
            bus.subscribe(keys.key("robot/*/activity"), Activity, self._on_activity, faults=False)
        bus.watch_members()
        self.paused = False
        bus.declare_alive()
        self.completed_at: float | None = None

    # -- inputs ---------------------------------------------------------------------------

    def _on_cmd(self, key: str, cmd: ActuatorCommand, sender: str) -> None:
        if key != self.bus.keys.cmd(cmd.robot):
            self.bus.counters["cmd_key_mismatch"] += 1
            return
        if cmd.seq < 0 and self.lockstep:
            # an agent's stop on its own (it heard no frame for a wall second: the world was
            # holding, paused for another agent's start, or the agent was stopped): in
            # lockstep only answers to frames move the wheels, or the physics would depend
            # on when the operating system let that stop through
            self.bus.counters["lockstep_stops_ignored"] += 1
            return
        current = self._current(cmd.robot, cmd.boot)
        if current:
            self._answered[cmd.robot] = max(self._answered.get(cmd.robot, -1), cmd.seq)
            self._sent[cmd.robot] = max(self._sent.get(cmd.robot, 0), cmd.sent)
            self._merge_heard(cmd.robot, cmd.heard)
            self._task[cmd.robot] = cmd.task
        elif self.lockstep:
            # from before the agent's stop (its answer to a frame of before the freeze,
            # flushed at the thaw) or from an earlier start: in lockstep it neither moves
            # the wheels nor counts as the answer its join waits for
            self.bus.counters["lockstep_stale_answers_ignored"] += 1
            return
        if self.world.command(cmd):
            self._commanders[cmd.robot] = self.clock.now()

    def _count_peer(self, key: str, sender: str) -> None:
        """Count a peer message the world received from ``sender``, on its own key."""
        try:
            owner = key_owner(self.bus.keys.relative(key))
        except ValueError:
            return
        if owner == sender:
            self._world_heard[sender] = self._world_heard.get(sender, 0) + 1

    def _world_lacks(self, robot: str) -> int:
        """How many of ``robot``'s peer messages the world has still to hear (its answers
        say what it sent; what a barrier timeout gave up on is not waited for)."""
        need = self._total_sent(robot) - self._world_base.get(robot, 0)
        return need - self._world_heard.get(robot, 0)

    def _on_activity(self, key: str, _m: Activity, sender: str) -> None:
        self._count_peer(key, sender)

    def _on_event(self, key: str, ev: MissionEvent, sender: str) -> None:
        self._count_peer(key, sender)
        if key != self.bus.keys.event(ev.robot):
            return  # an event in another robot's name is not that robot's report
        o = self.bus.origin  # the stamp: a copy of an event is stamped when it is sent
        sent, n = (o.sim_time, o.seq) if o is not None and o.seq >= 0 else (ev.sim_time, ev.seq)
        self._events_due.append((sent, ev.robot, n, ev))

    def _apply_events(self) -> None:
        """The mission events heard since the last step, in the order they were sent. In
        lockstep the barrier has made sure that the world heard every event sent before
        this step, so which events a step applies, and where each robot stands then, is the
        same in every run (before, an event heard a step late was judged where the robot
        stood a step later)."""
        if not self._events_due:
            return
        due, self._events_due = sorted(self._events_due, key=lambda e: e[:3]), []
        for _t, _robot, _n, ev in due:
            met = self.world.hear_event(ev.robot, ev.kind, ev.sim_time)
            if met is not None:
                log.info("%s: %s at sim time %.2f", ev.robot, met, ev.sim_time)

    def _on_heard(self, key: str, h: Heard, sender: str) -> None:
        if key == self.bus.keys.heard(h.robot) and self._current(h.robot, h.boot):
            self._merge_heard(h.robot, h.heard)
            seen = self._joins.setdefault(h.robot, {})
            for mate, n in h.joins.items():
                seen[mate] = max(seen.get(mate, 0), n)

    def _on_recorder(self, _key: str, stats: BusStats, sender: str) -> None:
        received = stats.counters.get("received", 0)
        if received < self._recorder_received:
            # a recorder started again (--restart-recorder) counts from zero: what it has
            # seen since it started is what counts
            self._recorded, self._recorded_then = {}, {}
        self._recorder_received = received
        for rid, n in stats.tokens.items():
            self._recorded[rid] = max(self._recorded.get(rid, 0), n)

    def _current(self, robot: str, boot: int) -> bool:
        """Whether a report comes from the robot's agent as it runs now. A new start of the
        agent counts its messages from zero: what it sent before goes into its offset, and
        what its teammates had sent by then is its baseline (it cannot hear those)."""
        known = self._boot.get(robot)
        if known == boot:
            # (not the word of the agent as it was before the world's "gone")
            return self._stopped_boot.get(robot) != boot
        if known is not None and boot < known:
            return False  # a late word of an earlier start
        self._boot[robot] = boot
        self._stopped_boot.pop(robot, None)
        self._offset[robot] = self._offset.get(robot, 0) + self._sent.pop(robot, 0)
        self._heard[robot] = {}
        self._joins[robot] = {}
        if robot not in self._base:  # not joined through _join: from now on
            self._base[robot] = self._totals(robot)
        return True

    def _totals(self, but: str) -> dict[str, int]:
        return {s: self._total_sent(s) for s in set(self._boot) | set(self._sent) if s != but}

    def _total_sent(self, robot: str) -> int:
        return self._offset.get(robot, 0) + self._sent.get(robot, 0)

    def _merge_heard(self, robot: str, heard: dict[str, int]) -> None:
        mine = self._heard.setdefault(robot, {})
        for mate, n in heard.items():
            if n > mine.get(mate, 0):
                mine[mate] = n

    def _on_directive(self, _key: str, directive: WorldFault | WorldHeal, _sender: str) -> None:
        before = set(self.world.robots)
        self._pending.clear()  # a joining robot's next frame shows the world as it is now
        match directive:
            case WorldFault():
                self._publish_event(self.world.apply_fault(directive))
            case WorldHeal():
                for ev in self.world.heal(directive.ids):
                    self._publish_event(ev)
        self._join(set(self.world.robots) - before, started=True)

    def _join(self, robots: Iterable[str], started: bool) -> None:
        """Robots that came into the world (added, put back by a heal, started again): in
        lockstep, time waits for their agents' first answer as it does at the start."""
        now = self.clock.now()
        for rid in robots:
            self._gone.discard(rid)
            self._joining[rid] = (now, now + self.start_timeout)
            if started:  # a new start of its agent hears nothing sent before now
                self._base[rid] = self._totals(rid)

    def _on_control(self, _key: str, ctl: WorldControl, sender: str) -> None:
        if ctl.paused is not None and ctl.paused != self.paused:
            log.info("world %s by %s", "paused" if ctl.paused else "resumed", sender)
            self.paused = ctl.paused
        if ctl.hold_at is not None:
            self.hold_at = ctl.hold_at
        if ctl.gone:
            for rid in ctl.gone:
                if rid not in self._gone:  # what its teammates had seen of it, then
                    self._reach[rid] = {
                        t: (self._boot.get(t), seen.get(rid, 0))
                        for t, seen in self._joins.items()
                        if t != rid
                    }
                    # and what it had seen of them (for a thaw: see _sees_again)
                    mine = self._joins.get(rid, {})
                    self._saw[rid] = {
                        t: (b, mine.get(t, 0)) for t, b in self._boot.items() if t != rid
                    }
            for rid in ctl.gone:
                if rid not in self._gone:
                    self._recorded_then[rid] = self._recorded.get(rid, 0)
            for rid in ctl.gone:
                if rid not in self._gone and rid in self._boot:
                    # what its agent says from now on, until it starts afresh (a new boot:
                    # a restart, or a thaw), is from before the stop; see _current
                    self._stopped_boot[rid] = self._boot[rid]
            self._gone.update(ctl.gone)
            for rid in ctl.gone:
                self._joining.pop(rid, None)
        if ctl.back:
            # A thawed agent may have missed what was sent while it was stopped: it is
            # counted as a new start (it drops what came in meanwhile and counts from zero,
            # under a new boot number: see the agent). Only for one the world counts as
            # stopped: a "back" for a running agent changes nothing.
            back = [r for r in ctl.back if r in self.world.robots and r in self._gone]
            for r in back:
                # A stopped process takes no part in Zenoh's handshake: a teammate started
                # again meanwhile may not reach it, nor it the teammate, until they connect.
                # The thawed agent declares its token again on its first frame (see the
                # agent); the join ends once every live teammate has seen that, counted
                # from what each had seen of it now.
                self._reach[r] = {
                    t: (self._boot.get(t), seen.get(r, 0))
                    for t, seen in self._joins.items()
                    if t != r
                }
                self._thawed.add(r)
            self._join(back, started=True)
        if ctl.started:
            self._join((r for r in ctl.started if r in self.world.robots), started=True)

    def _publish_event(self, ev: WorldEvent) -> None:
        self.events.append(ev)
        log.info("world fault %s %s %s %s", ev.event, ev.fault, ev.kind, ev.detail)
        self.bus.publish(self.bus.keys.world_events, ev)

    # -- who takes part in the barrier -------------------------------------------------------

    def _agents_alive(self) -> set[str]:
        return {m for role, m in self.bus.members() if role == "agent"}

    def live(self) -> list[str]:
        """The robots the lockstep barrier waits for: in the world, their agent alive and
        answering, not declared gone, not still joining."""
        alive = self._agents_alive()
        return sorted(
            r
            for r in self.world.robots
            if r in alive and r in self._answered and r not in self._gone and r not in self._joining
        )

    def _frame(self, rid: str) -> SensorFrame:
        return self._lockstep_frame(self.world.frame(rid))

    def _lockstep_frame(self, frame: SensorFrame) -> SensorFrame:
        """In lockstep a frame says so, and which robots the world counts as live: those in
        the world, not declared gone, that have answered or are joining (by the steps of the
        scenario, not by when the operating system reports a process gone)."""
        if not self.lockstep:
            return frame
        counted = tuple(
            r
            for r in sorted(self.world.robots)
            if r not in self._gone and (r in self._answered or r in self._joining)
        )
        return msgspec.structs.replace(frame, lockstep=True, alive=counted)

    # -- the loop -----------------------------------------------------------------------------

    def wait_for_agents(self, timeout: float) -> list[str]:
        """Before time starts: send the first frames again and again until every robot in
        the world has answered one (its agent's subscription has reached this process),
        or ``timeout`` wall seconds pass. Returns the robots that never answered."""
        now = self.clock.now()
        for rid in self.world.robots:
            self._joining[rid] = (now - 1e-9, now + timeout)
            self._base[rid] = {}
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
            for due in w.frames_due():
                if self.lockstep and due.robot in self._gone:
                    # stopped on purpose (frozen, killed): in lockstep it gets no frames to
                    # work through when it runs again, only the current one (see _join)
                    continue
                frame = self._lockstep_frame(due)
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
                if self.peer_barrier:
                    self._barrier()
                else:
                    self._wait_for_robots()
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

    def _wait_for_joining(self) -> list[str]:
        """Lockstep: hold time until each robot that joined the world has answered a frame
        sent after it joined (or ``start_timeout`` wall seconds pass). Its agent may be up
        (alive on the bus) before its subscription has reached this process; without the
        wait, time ran on meanwhile, by several sim seconds on a loaded machine. The frame
        it is sent meanwhile is made once and sent again unchanged. A robot started again
        also waits until every live teammate has seen its new agent on the bus
        (:meth:`_reachable`): before, a teammate's first message to it could be lost, and
        the barrier then gave up after ``barrier_timeout``."""
        w = self.world
        silent: list[str] = []
        while self._joining and not self.stop_event.is_set():
            now = self.clock.now()
            for rid, (joined, deadline) in list(self._joining.items()):
                answered = self._commanders.get(rid, -math.inf) > joined
                if rid not in w.robots or (
                    answered
                    and self._reachable(rid)
                    and self._sees_again(rid)
                    and self._recorder_sees(rid)
                ):
                    del self._joining[rid]
                    self._reach.pop(rid, None)
                    self._saw.pop(rid, None)
                    self._thawed.discard(rid)
                    self._pending.pop(rid, None)
                elif now >= deadline:
                    log.warning(
                        "%s: join wait ended (answered %s, reachable %s, sees again %s, "
                        "recorded %s; teammates had seen it %s, tokens seen %s, boots %s, "
                        "the recorder's count of it %s, then %s)",
                        rid,
                        answered,
                        self._reachable(rid),
                        self._sees_again(rid),
                        self._recorder_sees(rid),
                        self._reach.get(rid),
                        self._joins,
                        self._boot,
                        self._recorded.get(rid),
                        self._recorded_then.get(rid),
                    )
                    silent.append(rid)
                    del self._joining[rid]
                    self._pending.pop(rid, None)
            if not self._joining:
                return silent
            for rid in self._joining:
                frame = self._pending.get(rid)
                if frame is None or frame.sim_time != w.sim_time:
                    join_frame = msgspec.structs.replace(self._frame(rid), joining=True)
                    frame = self._pending[rid] = join_frame
                self.bus.publish(self.bus.keys.sense(rid), frame)
                self._last_frame[rid] = frame.seq
            self.bus.dispatch(0.1)
        return silent

    def _reachable(self, rid: str) -> bool:
        """Whether every live teammate has seen the agent of ``rid`` come onto the bus
        since ``rid`` went (for a robot started again): only then do their messages reach
        it, and the barrier can count on them."""
        before = self._reach.get(rid)
        if not before:
            return True
        for t in self.live():
            if t == rid or t in self._joining:
                continue
            boot, n = before.get(t, (None, 0))
            seen = self._joins.get(t, {}).get(rid, 0)
            if seen < (n + 1 if boot == self._boot.get(t) else 1):
                return False
        return True

    def _recorder_sees(self, rid: str) -> bool:
        """Whether the recorder (when the fleet has one) has seen the agent of ``rid`` come
        onto the bus since ``rid`` went: only then does what it sends reach the record. A
        thawed agent is not linked to the recorder when its stop outlasted the lease, and a
        new start links to it in its own time; without this wait, the traces of its first
        steps could be missing from the record, in some runs and not in others (see
        docs/lockstep.md, "When a robot joins")."""
        if not any(role == "recorder" for role, _m in self.bus.members()):
            return True
        return self._recorded.get(rid, 0) > self._recorded_then.get(rid, 0)

    def _sees_again(self, rid: str) -> bool:
        """For a robot thawed (the same process, stopped meanwhile): it has seen the token
        of every live teammate started again while it was stopped. With the teammates
        seeing its own token declared again (:meth:`_reachable`), the two processes are
        connected both ways, and what each sends reaches the other."""
        if rid not in self._thawed:
            return True
        saw = self._saw.get(rid, {})
        mine = self._joins.get(rid, {})
        for t in self.live():
            if t == rid or t in self._joining:
                continue
            boot_then, n = saw.get(t, (None, 0))
            if self._boot.get(t) != boot_then and mine.get(t, 0) < n + 1:
                return False
        return True

    def barrier_open(self) -> bool:
        """Every live robot has answered its latest frame, and every peer message any of
        them had sent by then has reached every other live robot (or been lost there)."""
        live = self.live()
        for r in live:
            if self._answered.get(r, -1) < self._last_frame.get(r, -1):
                return False
        for r in live:
            heard, base = self._heard.get(r, {}), self._base.get(r, {})
            for s in live:
                if s != r and heard.get(s, 0) < self._total_sent(s) - base.get(s, 0):
                    return False
        # a world that hears events listens like a teammate that has been there from the start
        return not (self.hears_events and any(self._world_lacks(s) > 0 for s in live))

    def _resync(self) -> None:
        """After a timeout: what each live robot has heard so far counts as all there was
        (a message lost outside the fault layer, say to an agent that was stopped when a
        teammate started again, is never coming)."""
        live = self.live()
        for r in live:
            heard, base = self._heard.get(r, {}), self._base.setdefault(r, {})
            for s in live:
                if s != r:
                    base[s] = max(base.get(s, 0), self._total_sent(s) - heard.get(s, 0))
        if self.hears_events:
            for s in live:
                self._world_base[s] = self._world_base.get(s, 0) + max(0, self._world_lacks(s))

    def barrier_waits(self) -> list[str]:
        """What the barrier waits for, in words (for the log)."""
        live = self.live()
        out = [
            f"{r} to answer frame {self._last_frame.get(r)}"
            for r in live
            if self._answered.get(r, -1) < self._last_frame.get(r, -1)
        ]
        for r in live:
            heard, base = self._heard.get(r, {}), self._base.get(r, {})
            for s in live:
                need = self._total_sent(s) - base.get(s, 0)
                if s != r and heard.get(s, 0) < need:
                    out.append(f"{r} to hear {need} from {s} (heard {heard.get(s, 0)})")
        if self.hears_events:
            for s in live:
                got = self._world_heard.get(s, 0)
                if self._world_lacks(s) > 0:
                    out.append(
                        f"the world to hear {got + self._world_lacks(s)} from {s} (heard {got})"
                    )
        return out

    def _barrier(self) -> None:
        deadline = self.clock.now() + self.barrier_timeout
        while not self.stop_event.is_set():
            if self.barrier_open():
                return
            if self.clock.now() >= deadline:
                self.bus.counters["barrier_timeouts"] += 1
                log.warning(
                    "lockstep barrier: gave up waiting at sim %.2f (%s); counting from here",
                    self.world.sim_time,
                    "; ".join(self.barrier_waits()),
                )
                self._resync()
                return
            self.bus.dispatch(0.01)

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
