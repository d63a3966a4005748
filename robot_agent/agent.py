"""The robot agent: one process per robot, the decision core attached to a body.

On each sensor frame of its robot the agent runs one tick of the behavior-set contract
(:mod:`robot_agent.behavior`): the mission's blackboard updates its beliefs, every
behavior set gives its sensory feedback, the motivation core ticks, the active set steps
(ending at once when it says done or failed) and the always-on competences adjust its
command. It then publishes the actuator command (answering that frame), its activity
broadcast at rate ρ and the tick's trace. Teammates' activity broadcasts feed the core;
their mission events feed the blackboard. Time is the frames' sim time; only the silence
timeout is in wall seconds, read from the injected clock.

L-ALLIANCE: the agent observes trials (claims heard, its own activations, completions
seen through its feedback), saves the learned knowledge every ``save_every`` sim
seconds and on a clean exit, and loads it at start. The learned parameters are applied
only when the mission says so. Beside the knowledge it keeps the blackboard's memory
(:mod:`robot_agent.memory`), which a restart of the agent in the same run reads back.
"""

from __future__ import annotations

import logging
import math
import random
import time
from pathlib import Path
from typing import Any

from alliance_net.bus.base import Bus
from alliance_net.clock import WALL, Clock
from alliance_net.core.broadcast import BroadcastSchedule
from alliance_net.core.learning import Learner
from alliance_net.core.motivation import MotivationCore
from alliance_net.core.trace import EndReason
from alliance_net.knowledge import load_knowledge, save_knowledge
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    Heard,
    MissionEvent,
    MotivationTrace,
    SensorFrame,
)
from alliance_net.mission import Mission
from alliance_net.stopflag import StopFlag
from alliance_net.watch import FUTURE_TOLERANCE, WorldPresence
from robot_agent.behavior import (
    BEHAVIORS,
    COMPETENCES,
    BehaviorSet,
    Command,
    Context,
    Status,
    blackboard_of,
)
from robot_agent.memory import Memory, load_memory, save_memory

log = logging.getLogger(__name__)

MAX_INBOX = 20_000
"""Teammate messages kept for later steps (lockstep) at the most; the furthest ahead go."""


class Agent:
    def __init__(
        self,
        mission: Mission,
        robot: str,
        bus: Bus,
        knowledge_dir: Path | None = None,
        clock: Clock = WALL,
        seed: int = 0,
        exit_without_world: float = 0.0,
    ) -> None:
        self.mission = mission
        self.seed = seed
        self.robot = robot
        self.bus = bus
        self.clock = clock
        self.params = mission.robot_params(robot)
        self.core = MotivationCore(self.params)
        t = mission.type_of(robot)
        self.sets: dict[str, BehaviorSet] = {}
        for s, bs in zip(mission.sets_of(robot), self.params.behavior_sets, strict=True):
            self.sets[s.name] = BEHAVIORS[s.behavior](s.name, bs.task, mission.set_args(s, robot))
        for name, bs_ in self.sets.items():  # one stream per robot and set, from the run's seed
            bs_.rng = random.Random(f"{seed}/{robot}/{name}")
        self.board = blackboard_of(list(self.sets.values()))()
        self.competences = [COMPETENCES[c]({}) for c in t.competences]
        self.body = mission.world.body_type(mission.bodies[robot])
        self.ir_names = [r.name for r in self.body.sensors.ir]  # the order of SensorFrame.ir
        self.schedule = BroadcastSchedule(self.params.rho)
        self.args = mission.args(robot)
        self.now = 0.0
        self.tick_count = 0
        self.seq = 0
        self.stop_event = StopFlag()
        self.last_frame_wall = clock.now()
        self.boot = time.time_ns() // 1000
        """This start of the agent (later starts have larger numbers)."""
        self.last_seq = -1
        self.waiting = True
        self._events: list[tuple[float, str, str, dict[str, Any]]] = []
        self._inbox: list[tuple[float, str, int, Activity | MissionEvent]] = []
        self._alive: set[str] = set()
        self._heard_reported: dict[str, int] = {}
        self._joins: dict[str, int] = {}
        self._joins_reported: dict[str, int] = {}
        self._boot_reported = self.boot
        self._rejoining = False
        """Lockstep: answering join frames (a start, a restart, a thaw), the world's join of
        it not yet over: no broadcasts, and the traces held (see _send_copies)."""
        self._held_events: list[MissionEvent] = []
        self._held_traces: list[MotivationTrace] = []
        """Traces of ticks answered while joining: published once time goes on (a thawed
        process may not yet be connected to the recorder again, which the world does not
        wait for; the trace of its first tick was then missing from the record)."""
        self._seen_events: dict[tuple[str, int, float], None] = {}  # insertion-ordered
        self._copies: list[tuple[float, MissionEvent]] = []  # (due, event) still to send again
        self._heard: dict[tuple[str, str], float] = {}
        self._feedback: dict[str, bool] = {}
        self.counters: dict[str, int] = {
            "frames": 0,
            "stale_frames": 0,
            "spoofed": 0,
            "strangers": 0,
            "from_the_future": 0,
            "event_copies": 0,
        }
        self._team = set(mission.robots)

        learning = mission.spec.learning
        self.knowledge_path = (
            None if knowledge_dir is None else knowledge_dir / f"{mission.spec.name}-{robot}.json"
        )
        self.memory_path = (
            None
            if knowledge_dir is None
            else knowledge_dir / f"{mission.spec.name}-{robot}.memory.json"
        )
        self._remembered: dict[str, Any] | None = None
        self._next_memory = 0.0
        prior = None
        if self.knowledge_path is not None:
            loaded = load_knowledge(self.knowledge_path, robot)
            prior = loaded.knowledge
        self.learner = Learner(self.params, learning.params, prior)
        if learning.apply:
            self.core.apply_learned(self.learner.rates())
        self._next_save = learning.save_every
        self._activated_at = 0.0

        keys = bus.keys
        bus.subscribe(keys.sense(robot), SensorFrame, self._on_frame)
        bus.subscribe(keys.key("robot/*/activity"), Activity, self._on_activity)
        bus.subscribe(keys.key("robot/*/event"), MissionEvent, self._on_event)
        bus.watch_members(on_leave=self._on_leave)
        self.world_presence = WorldPresence(bus, clock, exit_without_world)
        """The agent stops once the world has been off the bus ``exit_without_world`` wall
        seconds (0: never)."""
        bus.declare_alive()

    # -- teammates ------------------------------------------------------------------------

    # A teammate's message is kept until a tick, and applied there in one order whatever
    # the order of arrival: (the sim time it was sent at, sender, sender's number). In
    # lockstep, a tick applies exactly the messages sent before its sim time: the world
    # sends the tick's frame only once all of those have reached this robot (or been lost
    # to a fault), so the same run decides the same way.

    def _queue(self, m: Activity | MissionEvent) -> None:
        origin = self.bus.origin
        sent = origin.sim_time if origin is not None and origin.seq >= 0 else m.sim_time
        seq = origin.seq if origin is not None else 0
        self._inbox.append((sent, m.robot, seq, m))

    def _refuse(self, why: str) -> None:
        """Count a refused message here and in the bus counters (the record has those)."""
        self.counters[why] += 1
        self.bus.counters[f"refused_{why}"] += 1

    def _stranger(self, robot: str) -> bool:
        """A robot the world does not name, in a mission that does not let robots join."""
        if self.mission.spec.open_team or robot in self._team:
            return False
        self._refuse("strangers")
        return True

    def _on_activity(self, key: str, m: Activity, _sender: str) -> None:
        if m.robot == self.robot:
            return
        if key != self.bus.keys.activity(m.robot):
            self._refuse("spoofed")
            return
        if self._stranger(m.robot):
            return
        self._queue(m)

    def _on_event(self, key: str, m: MissionEvent, _sender: str) -> None:
        if m.robot == self.robot:
            return
        if key != self.bus.keys.event(m.robot):
            self._refuse("spoofed")
            return
        if self._stranger(m.robot):
            return
        self._queue(m)

    def _from_the_future(self, sent: float, m: Activity | MissionEvent, now: float) -> bool:
        """A message due now whose stamps (sent, its sim time, an activity's start) are
        later than this robot's clock by more than FUTURE_TOLERANCE: no teammate is that
        far ahead (in lockstep a message is due only once its step is past), so it is a
        forgery or a broken clock; kept, it would be a claim that never grows stale."""
        stamp = max(sent, m.sim_time, m.since if isinstance(m, Activity) else 0.0)
        if stamp > now + FUTURE_TOLERANCE:
            self._refuse("from_the_future")
            return True
        return False

    def _apply_inbox(self, now: float, lockstep: bool) -> None:
        """Apply the teammates' messages due at a tick at ``now`` (in lockstep: those sent
        before it), in their one order, at the time of the tick before (``self.now``)."""
        if not self._inbox:
            return
        due = [e for e in self._inbox if not lockstep or e[0] < now]
        self._inbox = [e for e in self._inbox if lockstep and e[0] >= now]
        if len(self._inbox) > MAX_INBOX:  # stamped far ahead, never due: forged
            self._inbox.sort(key=lambda e: e[0])
            for _ in self._inbox[MAX_INBOX:]:
                self._refuse("from_the_future")
            del self._inbox[MAX_INBOX:]
        due = [e for e in due if not self._from_the_future(e[0], e[3], now)]
        if not due:
            return
        due.sort(key=lambda e: (e[0], e[1], isinstance(e[3], MissionEvent), e[2]))
        for _sent, _robot, _seq, m in due:
            if isinstance(m, Activity):
                self.core.hear(m.robot, m.task, self.now, m.since, m.behavior_set)
                # a teammate's trial is timed from the tick this robot hears of it to the
                # tick it sees the task done, each one tick after the teammate's own, so
                # that it is measured as this robot's own trials are (a trial timed from
                # the tick before would make every teammate a tick slower than it is)
                self.learner.started(m.robot, m.task, now)
                self._heard[(m.robot, m.task)] = self.now
            else:
                self._event(m)

    def _event(self, m: MissionEvent) -> None:
        ident = (m.robot, m.seq, m.sim_time)  # a copy (event_copies) is the same message
        if ident in self._seen_events:
            self.counters["event_copies"] += 1
            return
        self._seen_events[ident] = None
        if len(self._seen_events) > 512:
            del self._seen_events[next(iter(self._seen_events))]
        self._events.append((m.sim_time, m.robot, m.kind, dict(m.data)))

    def _on_leave(self, role: str, member: str) -> None:
        if role == "agent" and not self.bus.lockstep:  # in lockstep, frames say who is alive
            self.core.depart(member, self.now)  # acted on only with extension R5

    def _follow_alive(self, alive: tuple[str, ...]) -> None:
        """Lockstep: a teammate the world no longer counts as live has departed, at this
        step (acted on only with extension R5)."""
        now_alive = set(alive)
        for mate in self._alive - now_alive:
            if mate != self.robot:
                self.core.depart(mate, self.now)
        self._alive = now_alive

    def _heard_on(self, task: str, within: float) -> list[str]:
        return [r for (r, t), at in self._heard.items() if t == task and self.now - at <= within]

    # -- the control step --------------------------------------------------------------------

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        self.seq += 1
        m = MissionEvent(robot=self.robot, kind=kind, seq=self.seq, sim_time=self.now, data=data)
        if self._rejoining:
            self._held_events.append(m)  # sent once the teammates reach this robot again
        else:
            self.bus.publish(self.bus.keys.event(self.robot), m)
        spec = self.mission.spec
        for i in range(1, spec.event_copies):
            self._copies.append((self.now + i * spec.event_spacing, m))

    def _send_copies(self) -> None:
        if self._rejoining:
            return
        for t in self._held_traces:
            self.bus.publish(self.bus.keys.trace(self.robot), t)
        self._held_traces.clear()
        for m in self._held_events:
            self.bus.publish(self.bus.keys.event(self.robot), m)
        self._held_events.clear()
        due = [c for c in self._copies if c[0] <= self.now]
        if due:
            self._copies = [c for c in self._copies if c[0] > self.now]
            for _at, m in due:
                self.bus.publish(self.bus.keys.event(self.robot), m)

    def _on_frame(self, _key: str, frame: SensorFrame, _sender: str) -> None:
        if frame.robot != self.robot:
            self._refuse("spoofed")
            return
        if frame.sim_time < self.now or frame.seq <= self.last_seq:
            self.counters["stale_frames"] += 1  # old, or the same frame sent again
            return
        # In lockstep the world sends no frames to an agent it counts as stopped (frozen):
        # a gap in the numbers means this agent was stopped, and what teammates sent
        # meanwhile it has lost, as the world's barrier has it. Whatever of that came in
        # anyway (the transport may hold some, as many as its timing allows) is dropped,
        # so that the run is the same every time.
        stopped = frame.lockstep and 0 <= self.last_seq < frame.seq - 1
        self.last_seq = frame.seq
        if stopped:
            # to the world's barrier this is a new start of the agent (a new boot number,
            # its counts from zero), as it counts a thawed robot's teammates from the thaw
            self.boot = max(self.boot + 1, time.time_ns() // 1000)
            self.bus.count_afresh(frame.sim_time)
            # a teammate started again while this process was stopped may not reach it,
            # nor it the teammate: declaring the token again shows the world when they
            # do, and until the world counts this robot live again it broadcasts nothing
            # (what it sent would be lost or not, as the OS has it)
            self.bus.redeclare_alive()
            self._rejoining = True
            missed = [e for e in self._inbox if e[0] <= frame.sim_time]
            self._inbox = [e for e in self._inbox if e[0] > frame.sim_time]
            self.counters["missed_while_stopped"] = self.counters.get(
                "missed_while_stopped", 0
            ) + len(missed)
        self.counters["frames"] += 1
        self.last_frame_wall = self.clock.now()
        if self.waiting:
            log.info("%s: sensor frames arriving (sim time %.2f)", self.robot, frame.sim_time)
            self.waiting = False
        bus = self.bus
        bus.lockstep = frame.lockstep
        bus.advance_sim(frame.sim_time)  # copies a fault held until now come in first
        self._apply_inbox(frame.sim_time, frame.lockstep)
        if frame.alive is not None:
            self._follow_alive(frame.alive)
        if frame.joining:
            # Lockstep: the world waits for this robot's answer before time goes on (a
            # start, a restart, a thaw), and its teammates are not yet counted as able to
            # hear it. It broadcasts nothing until time goes on, so that no peer message is
            # stamped with the held step after the hold began: what a teammate thawed at
            # this step drops, it drops whole (see Bus.count_afresh).
            self._rejoining = True
        elif self._rejoining:
            self._rejoining = False  # the world has ended its join: time goes on
        self.now = frame.sim_time
        bus.sim_now = frame.sim_time
        self.tick_count += 1
        ir = {
            n: frame.ir[i] if i < len(frame.ir) else math.inf for i, n in enumerate(self.ir_names)
        }
        self._send_copies()
        events, self._events = sorted(self._events, key=lambda e: (e[0], e[1])), []
        ctx = Context(
            robot=self.robot,
            now=self.now,
            frame=frame,
            ir=ir,
            body=self.body,
            board=self.board,
            args=self.args,
            emit=self._emit,
            heard=self._heard_on,
            tick=self.tick_count,
            events=events,
        )
        if self.tick_count == 1:
            self.board.start(ctx)
            self._recall(ctx)
        self.board.update(ctx)  # the beliefs hook: once a tick, before any feedback
        feedback = {name: bool(s.applicable(ctx)) for name, s in self.sets.items()}
        for name, fb in feedback.items():
            if self._feedback.get(name) and not fb:
                self._completed(self.sets[name].task)
        self._feedback = feedback

        trace = self.core.tick(self.now, feedback)
        if trace.deactivated is not None:
            reason = trace.end_reason.value if trace.end_reason else "unknown"
            self.sets[trace.deactivated].deactivate(ctx, reason)
            if trace.end_reason in (EndReason.ACQUIESCE_PSI, EndReason.ACQUIESCE_LAMBDA):
                self._own_attempt(trace.deactivated, done=False)  # given up: a failed trial
        if trace.activated is not None:
            self.sets[trace.activated].activate(ctx)
            self._activated_at = self.now
            self.learner.started(self.robot, self.sets[trace.activated].task, self.now)

        active = self.sets.get(trace.active) if trace.active else None
        command = Command.stop()
        suppressed: tuple[str, ...] = ()
        if active is not None:
            step = active.step(ctx)
            command = step.command
            suppressed = active.suppresses
            if step.status is not Status.RUNNING:
                # the set ends in this tick: done (a completed trial) or failed
                done = step.status is Status.DONE
                trace = self.core.finish(EndReason.DONE if done else EndReason.FAILED)
                active.deactivate(ctx, step.status.value)
                self._feedback[active.name] = False
                self._own_attempt(active.name, done=done)
                if done:
                    self._completed(active.task)
        for c in self.competences:
            if c.registry_name not in suppressed:
                command = c.adjust(ctx, command)
        keys = self.bus.keys
        task = trace.active_task
        if (
            not self._rejoining
            and self.schedule.due(self.now, task)
            and task is not None
            and trace.active is not None
        ):
            self.seq += 1
            self.bus.publish(
                keys.activity(self.robot),
                Activity(
                    robot=self.robot,
                    task=task,
                    behavior_set=trace.active,
                    seq=self.seq,
                    sim_time=self.now,
                    since=self.core.active_since or self.now,
                ),
            )
        traced = MotivationTrace(robot=self.robot, seq=self.tick_count, trace=trace)
        if self._rejoining:
            self._held_traces.append(traced)
        else:
            self.bus.publish(keys.trace(self.robot), traced)
        self._remember()  # (before the answer: in lockstep a kill comes after it)
        # the answer to the frame goes last: it says what this tick sent to the teammates
        heard = dict(self.bus.peer_heard)
        self._heard_reported = heard
        self.bus.publish(
            keys.cmd(self.robot),
            ActuatorCommand(
                robot=self.robot,
                seq=frame.seq,
                sim_time=self.now,
                left=command.left,
                right=command.right,
                gripper=command.gripper,  # type: ignore[arg-type]
                task=task or "",
                sent=self.bus.peer_sent,
                heard=heard,
                boot=self.boot,
            ),
        )
        if self.knowledge_path is not None and self.now >= self._next_save:
            self.save_knowledge()
            self._next_save = self.now + self.mission.spec.learning.save_every

    def _recall(self, ctx: Context) -> None:
        if self.memory_path is None:
            return
        memory = load_memory(self.memory_path, self.bus.keys.fleet, self.robot, self.now)
        if memory is not None:
            self.board.recall(memory, ctx)
            self.counters["recalled"] = 1

    def _remember(self) -> None:
        if self.memory_path is None or self.now < self._next_memory:
            return
        self._next_memory = self.now + 1.0
        memory = self.board.remember()
        if memory is None or memory == self._remembered:
            return
        self._remembered = memory
        save_memory(
            self.memory_path,
            Memory(fleet=self.bus.keys.fleet, robot=self.robot, sim_time=self.now, memory=memory),
        )

    def _own_attempt(self, name: str, done: bool) -> None:
        """One of this robot's own activations ended, with its task done or not."""
        self.learner.own_attempt(name, self.now - self._activated_at, done)

    def _completed(self, task: str) -> None:
        """The task was seen done: a trial for the learner, and new rates if they apply."""
        done = self.learner.completed(task, self.now)
        if done and self.mission.spec.learning.apply:
            self.core.apply_learned(self.learner.rates())

    # -- lifecycle ---------------------------------------------------------------------------

    def save_knowledge(self) -> None:
        if self.knowledge_path is not None:
            save_knowledge(self.knowledge_path, self.learner.knowledge())

    def check_silence(self) -> bool:
        """After ``silence_timeout`` wall seconds without a frame, stop the body and wait
        (once). Returns whether it went into waiting now."""
        if (
            self.waiting
            or self.clock.now() - self.last_frame_wall <= self.mission.spec.silence_timeout
        ):
            return False
        log.warning("%s: the world went silent; stopping and waiting", self.robot)
        self.waiting = True
        self.bus.publish(
            self.bus.keys.cmd(self.robot),
            ActuatorCommand(robot=self.robot, seq=-1, sim_time=self.now),
        )
        return True

    def report_heard(self) -> bool:
        """Lockstep: tell the world what has arrived from teammates since the last answer or
        report, when that changed. Returns whether it sent a report."""
        # every arrival of a teammate's token counts, also one for a teammate already seen
        # (its token comes after its subscriptions: from then on what this robot sends
        # reaches it; the world waits for that before a restarted teammate's first step)
        self._joins = {
            m: n for (r, m), n in self.bus.token_puts.items() if r == "agent" and m != self.robot
        }
        if not self.bus.lockstep or (
            self.bus.peer_heard == self._heard_reported
            and self._joins == self._joins_reported
            and self.boot == self._boot_reported
        ):
            return False
        heard = dict(self.bus.peer_heard)
        self._heard_reported = heard
        self._joins_reported = dict(self._joins)
        self._boot_reported = self.boot  # a new boot reports what it has seen, at once
        self.bus.publish(
            self.bus.keys.heard(self.robot),
            Heard(robot=self.robot, heard=heard, boot=self.boot, joins=dict(self._joins)),
        )
        return True

    def world_gone(self) -> bool:
        """Whether the world has been off the bus for ``exit_without_world`` wall seconds."""
        return self.world_presence.gone_for_good()

    def run(self) -> None:
        try:
            while not self.stop_event.is_set():
                self.bus.dispatch(0.1)
                self.report_heard()
                self.check_silence()
                if self.world_gone():
                    log.warning(
                        "%s: the world left the bus %.0f s ago; stopping",
                        self.robot,
                        self.world_presence.gone_for(),
                    )
                    break
        finally:
            self.save_knowledge()

    def install_signal_handlers(self) -> None:
        self.stop_event.catch_signals()
