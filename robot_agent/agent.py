"""The robot agent: one process per robot, the decision core attached to a body.

On each sensor frame of its robot the agent runs one tick of the behavior-set contract
(:mod:`robot_agent.behavior`): the mission's blackboard updates its beliefs, every
behavior set gives its sensory feedback, the motivation core ticks, the active set steps
(ending at once when it says done or failed) and the always-on competences adjust its
command. It then publishes the actuator command (answering that frame), its activity
broadcast at rate ρ and the tick's trace. Teammates' activity broadcasts feed the core;
their mission events feed the blackboard. Where they come from and where the robot's own
go is the one seam between a lockstep world and a real-time fleet
(:mod:`robot_agent.radio`), chosen by the first frame. Time is the frames' sim time; only
the silence timeout is in wall seconds, read from the injected clock.

A tick is a walk through named stages, each a method of its own: frame (:meth:`_accept`)
→ inbox (:meth:`_receive`) → beliefs (:meth:`_hear`, :meth:`_believe`) → feedback
(:meth:`_sense`) → motivation (:meth:`_motivate`) → behavior (:meth:`_behave`) → command
(:meth:`_adjust`) → outbox (:meth:`_broadcast`) → answer (:meth:`_answer`).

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
from pathlib import Path
from typing import Any

from alliance_net.bus.base import Bus
from alliance_net.clock import WALL, Clock
from alliance_net.core.allocation import ALLOCATORS, AllianceAllocator, Allocator
from alliance_net.core.auction import AuctionAllocator
from alliance_net.core.broadcast import BroadcastSchedule
from alliance_net.core.central import DISPATCHER, DispatchedAllocator
from alliance_net.core.learning import Knowledge, Learner
from alliance_net.core.motivation import MotivationCore
from alliance_net.core.trace import EndReason, TickTrace
from alliance_net.knowledge import load_knowledge, save_knowledge
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    Allocation,
    Broadcast,
    MissionEvent,
    MotivationTrace,
    SensorFrame,
)
from alliance_net.mission import Mission
from alliance_net.settle import settle
from alliance_net.stopflag import StopFlag
from alliance_net.watch import FUTURE_TOLERANCE, WorldPresence
from robot_agent.arguments import robot_args
from robot_agent.behavior import (
    BEHAVIORS,
    COMPETENCES,
    BehaviorSet,
    Command,
    Context,
    Status,
    blackboard_for,
)
from robot_agent.memory import Memory, load_memory, save_memory
from robot_agent.radio import PeerRadio, Radio, WorldRadio

log = logging.getLogger(__name__)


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
        allocator: str = "alliance",
    ) -> None:
        self.mission = mission
        self.seed = seed
        self.robot = robot
        self.bus = bus
        self.clock = clock
        self.params = mission.robot_params(robot)
        self.core = MotivationCore(self.params)
        t = mission.type_of(robot)
        classes = {s.name: BEHAVIORS[s.behavior] for s in mission.sets_of(robot)}
        board = blackboard_for(classes)
        decoded = robot_args(mission, robot, classes, board)
        self.sets: dict[str, BehaviorSet] = {}
        for s, bs in zip(mission.sets_of(robot), self.params.behavior_sets, strict=True):
            self.sets[s.name] = classes[s.name](s.name, bs.task, decoded.sets[s.name])
        for name, bs_ in self.sets.items():  # one stream per robot and set, from the run's seed
            bs_.rng = random.Random(f"{seed}/{robot}/{name}")
        self.board = board()
        self.competences = [COMPETENCES[c]({}) for c in t.competences]
        self.body = mission.world.body_type(mission.bodies[robot])
        self.ir_names = [r.name for r in self.body.sensors.ir]  # the order of SensorFrame.ir
        self.schedule = BroadcastSchedule(self.params.rho)
        """Under a baseline allocator: when to publish the activity its observers follow."""
        self.args = decoded.board
        self.now = 0.0
        self.tick_count = 0
        self.seq = 0
        self.stop_event = StopFlag()
        self.last_frame_wall = clock.now()
        self.last_seq = -1
        self.waiting = True
        self.radio: Radio | None = None
        """Where the inbox comes from and the outbox goes: chosen by the first frame."""
        self._answer_sent: ActuatorCommand | None = None
        """The answer to the latest frame (sent again if the world sends that frame again)."""
        self._events: list[tuple[float, str, str, dict[str, Any]]] = []
        self._alive: set[str] = set()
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
            "frames_again": 0,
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
        self.allocator = self._allocator(allocator)
        """Who decides which set runs: ALLIANCE's motivation core, or a baseline."""
        self._next_save = learning.save_every
        self._saved: Knowledge | None = None
        self._activated_at = 0.0

        bus.subscribe(bus.keys.sense(robot), SensorFrame, self._on_frame)
        bus.watch_members(on_leave=self._on_leave)
        self.world_presence = WorldPresence(bus, clock, exit_without_world)
        """The agent stops once the world has been off the bus ``exit_without_world`` wall
        seconds (0: never)."""
        bus.declare_alive()

    def _expected(self, name: str) -> float | None:
        """What L-ALLIANCE's knowledge says set ``name`` takes this robot: its own trials
        of the set, else of the set's task (a baseline's fitness, or cost)."""
        t = self.learner.set_time(name)
        if t is None:
            t = self.learner.task_time(self.robot, self.sets[name].task)
        return t

    def _next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def _allocator(self, name: str) -> Allocator:
        spec = self.mission.spec.allocation
        if name == "alliance":
            return AllianceAllocator(self.core, self._next_seq)
        if name == "auction":
            return AuctionAllocator(self.params, self._next_seq, spec.auction, self._expected)
        if name == "central":
            return DispatchedAllocator(self.params, self._next_seq, spec.central, self._expected)
        raise ValueError(f"allocator: one of {list(ALLOCATORS)}, not {name!r}")

    # -- teammates ------------------------------------------------------------------------

    # A tick applies the teammates' messages its frame's radio gives it, in their one order
    # (sent sim time, sender, activity before event, number), at the time of the tick
    # before: in lockstep the world delivers exactly what the fault layer lets through by
    # the frame's sim time, so the same run decides the same way.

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

    def _from_the_future(self, sent: float, m: Broadcast, now: float) -> bool:
        """A message whose stamps (sent, its sim time, an activity's start) are later than
        this robot's clock by more than FUTURE_TOLERANCE: no teammate is that far ahead,
        so it is a forgery or a broken clock; kept, it would be a claim that never grows
        stale."""
        stamp = max(sent, m.sim_time, m.since if isinstance(m, Activity) else 0.0)
        if stamp > now + FUTURE_TOLERANCE:
            self._refuse("from_the_future")
            return True
        return False

    def _hear(self, inbox: list[tuple[float, Broadcast]], now: float) -> None:
        """Stage *beliefs* (teammates): apply the messages of a tick at ``now``, at the
        time of the tick before (``self.now``)."""
        for sent, m in inbox:
            dispatched = isinstance(m, Allocation) and m.robot == DISPATCHER
            if (not dispatched and self._stranger(m.robot)) or self._from_the_future(sent, m, now):
                continue
            if isinstance(m, Activity):
                self.allocator.hear(m, self.now)
                # a teammate's trial is timed from the tick this robot hears of it to the
                # tick it sees the task done, each one tick after the teammate's own, so
                # that it is measured as this robot's own trials are (a trial timed from
                # the tick before would make every teammate a tick slower than it is)
                self.learner.started(m.robot, m.task, now)
                self._heard[(m.robot, m.task)] = self.now
            elif isinstance(m, Allocation):
                self.allocator.hear(m, self.now)
                if m.kind in ("heartbeat", "state") and m.task:  # a teammate on a task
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
            self.allocator.depart(member, self.now)  # (ALLIANCE: only with extension R5)

    def _follow_alive(self, alive: tuple[str, ...]) -> None:
        """Lockstep: a teammate the world no longer counts as live has departed, at this
        step (acted on only with extension R5)."""
        now_alive = set(alive)
        for mate in self._alive - now_alive:
            if mate != self.robot:
                self.allocator.depart(mate, self.now)
        self._alive = now_alive

    def _heard_on(self, task: str, within: float) -> list[str]:
        return [r for (r, t), at in self._heard.items() if t == task and self.now - at <= within]

    # -- the control step: one method a stage ------------------------------------------------

    def _emit(self, kind: str, data: dict[str, Any]) -> None:
        self.seq += 1
        m = MissionEvent(robot=self.robot, kind=kind, seq=self.seq, sim_time=self.now, data=data)
        assert self.radio is not None  # (a behavior emits during a tick, after the first frame)
        self.radio.send(m)
        spec = self.mission.spec
        for i in range(1, spec.event_copies):
            self._copies.append((self.now + i * spec.event_spacing, m))

    def _on_frame(self, _key: str, frame: SensorFrame, _sender: str) -> None:
        if not self._accept(frame):
            return
        inbox = self._receive(frame)
        now = frame.sim_time
        self._hear(inbox, now)
        if frame.alive is not None:
            self._follow_alive(frame.alive)
        self.now = now
        self.bus.sim_now = now
        self.tick_count += 1
        self._send_copies()
        ctx = self._context(frame)
        self._believe(ctx)
        feedback = self._sense(ctx)
        trace = self._motivate(ctx, feedback)
        trace, command, suppressed = self._behave(ctx, trace)
        command = self._adjust(ctx, command, suppressed)
        self._broadcast(trace)
        self.bus.publish(
            self.bus.keys.trace(self.robot),
            MotivationTrace(robot=self.robot, seq=self.tick_count, trace=trace),
        )
        self._remember()  # (before the answer: in lockstep a kill comes after it)
        self._answer(frame, command, trace.active_task)
        if self.knowledge_path is not None and self.now >= self._next_save:
            self.save_knowledge()
            self._next_save = self.now + self.mission.spec.learning.save_every

    def _accept(self, frame: SensorFrame) -> bool:
        """Stage *frame*: whether to tick on it. A frame sent again (the world's answer
        wait: the first answer may have been lost) gets the answer it got before."""
        if frame.robot != self.robot:
            self._refuse("spoofed")
            return False
        if frame.seq == self.last_seq and self._answer_sent is not None:
            self.counters["frames_again"] += 1
            self.bus.publish(self.bus.keys.cmd(self.robot), self._answer_sent)
            return False
        if frame.sim_time < self.now or frame.seq <= self.last_seq:
            self.counters["stale_frames"] += 1  # old
            return False
        self.last_seq = frame.seq
        self.counters["frames"] += 1
        self.last_frame_wall = self.clock.now()
        if self.waiting:
            log.info("%s: sensor frames arriving (sim time %.2f)", self.robot, frame.sim_time)
            self.waiting = False
        if self.radio is None:
            self.bus.lockstep = frame.lockstep
            self.radio = (
                WorldRadio(self.bus, self.robot)
                if frame.lockstep
                else PeerRadio(
                    self.bus, self.robot, self._refuse, self.allocator.name != "alliance"
                )
            )
            settle()  # start-up is over: what it made is never scanned again
        return True

    def _receive(self, frame: SensorFrame) -> list[tuple[float, Broadcast]]:
        """Stage *inbox*: the teammates' messages this frame's radio gives."""
        assert self.radio is not None
        return self.radio.inbox(frame)

    def _send_copies(self) -> None:
        due = [c for c in self._copies if c[0] <= self.now]
        if due:
            assert self.radio is not None
            self._copies = [c for c in self._copies if c[0] > self.now]
            for _at, m in due:
                self.radio.send(m)

    def _context(self, frame: SensorFrame) -> Context[Any]:
        ir = {
            n: frame.ir[i] if i < len(frame.ir) else math.inf for i, n in enumerate(self.ir_names)
        }
        events, self._events = sorted(self._events, key=lambda e: (e[0], e[1])), []
        return Context(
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

    def _believe(self, ctx: Context[Any]) -> None:
        """Stage *beliefs* (the mission's blackboard): started on the first tick, updated
        once a tick before any feedback."""
        if self.tick_count == 1:
            self.board.start(ctx)
            self._recall(ctx)
        self.board.update(ctx)

    def _sense(self, ctx: Context[Any]) -> dict[str, bool]:
        """Stage *feedback*: every behavior set's sensory feedback; a set whose feedback
        went off has seen its task done."""
        feedback = {name: bool(s.applicable(ctx)) for name, s in self.sets.items()}
        for name, fb in feedback.items():
            if self._feedback.get(name) and not fb:
                self._completed(self.sets[name].task)
        self._feedback = feedback
        return feedback

    def _motivate(self, ctx: Context[Any], feedback: dict[str, bool]) -> TickTrace:
        """Stage *motivation*: the core's tick, and the sets it ends and starts."""
        trace = self.allocator.tick(self.now, feedback)
        if trace.deactivated is not None:
            reason = trace.end_reason.value if trace.end_reason else "unknown"
            self.sets[trace.deactivated].deactivate(ctx, reason)
            if trace.end_reason in (EndReason.ACQUIESCE_PSI, EndReason.ACQUIESCE_LAMBDA):
                self._own_attempt(trace.deactivated, done=False)  # given up: a failed trial
        if trace.activated is not None:
            self.sets[trace.activated].activate(ctx)
            self._activated_at = self.now
            self.learner.started(self.robot, self.sets[trace.activated].task, self.now)
        return trace

    def _behave(
        self, ctx: Context[Any], trace: TickTrace
    ) -> tuple[TickTrace, Command, tuple[str, ...]]:
        """Stage *behavior*: the active set's step; a set that says done or failed ends in
        this tick. Returns the trace, the command and the competences it suppresses."""
        active = self.sets.get(trace.active) if trace.active else None
        if active is None:
            return trace, Command.stop(), ()
        step = active.step(ctx)
        if step.status is not Status.RUNNING:
            done = step.status is Status.DONE
            trace = self.allocator.finish(EndReason.DONE if done else EndReason.FAILED)
            active.deactivate(ctx, step.status.value)
            self._feedback[active.name] = False
            self._own_attempt(active.name, done=done)
            if done:
                self._completed(active.task)
        return trace, step.command, active.suppresses

    def _adjust(self, ctx: Context[Any], command: Command, suppressed: tuple[str, ...]) -> Command:
        """Stage *command*: the always-on competences the active set does not suppress."""
        for c in self.competences:
            if c.registry_name not in suppressed:
                command = c.adjust(ctx, command)
        return command

    def _broadcast(self, trace: TickTrace) -> None:
        """Stage *outbox*: what the allocator broadcasts (ALLIANCE: the robot's activity, at
        rate ρ while a set is active). Under a baseline the robot also publishes its
        activity at ρ on its own key for the observers (the record, the view, the status
        line), not to its teammates: it is not part of that allocator's traffic."""
        assert self.radio is not None
        for m in self.allocator.outbox(self.now, trace):
            self.radio.send(m)
        if self.allocator.name == "alliance":
            return
        task = trace.active_task
        if task is None or trace.active is None or not self.schedule.due(self.now, task):
            return
        since = self.allocator.active_since
        seen = Activity(
            robot=self.robot,
            task=task,
            behavior_set=trace.active,
            seq=0,
            sim_time=self.now,
            since=self.now if since is None else since,
        )
        self.bus.publish(self.bus.keys.activity(self.robot), seen)

    def _answer(self, frame: SensorFrame, command: Command, task: str | None) -> None:
        """Stage *answer*: the command, last (in lockstep it carries the outbox, and it is
        what the world waits for)."""
        assert self.radio is not None
        self._answer_sent = ActuatorCommand(
            robot=self.robot,
            seq=frame.seq,
            sim_time=self.now,
            left=command.left,
            right=command.right,
            gripper=command.gripper,  # type: ignore[arg-type]
            task=task or "",
            outbox=self.radio.outbox(),
        )
        self.bus.publish(self.bus.keys.cmd(self.robot), self._answer_sent)

    def _recall(self, ctx: Context[Any]) -> None:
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
        """Write the learned knowledge, unless it is what was written last."""
        if self.knowledge_path is None:
            return
        knowledge = self.learner.knowledge()
        if knowledge != self._saved:
            save_knowledge(self.knowledge_path, knowledge)
            self._saved = knowledge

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

    def world_gone(self) -> bool:
        """Whether the world has been off the bus for ``exit_without_world`` wall seconds."""
        return self.world_presence.gone_for_good()

    def run(self) -> None:
        try:
            while not self.stop_event.is_set():
                self.bus.dispatch(0.1)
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
