"""Testing a mission's behaviors in a unit test, without processes or Zenoh.

Two levels, as a behavior is written:

- :func:`context` makes the :class:`~robot_agent.behavior.Context` one behavior set sees
  at one tick, from a few readings (a pose, IR ranges by ray name, bumpers, teammates'
  events), with the blackboard started on the first tick and updated on every one, as the
  agent does. Tick a set by hand: ``s.applicable(ctx)``, ``s.step(ctx)``.
- :class:`Robot` is one robot of a mission file with its real agent: the behavior sets the
  file names with their decoded arguments, the blackboard, the motivation core and the
  competences, on an in-memory bus, ticked on scripted frames in lockstep. Each
  :meth:`Robot.tick` gives back the command, the decision trace and what the robot
  broadcast; :meth:`Robot.hear` delivers a teammate's broadcast with the next frame.

A whole team in one process against the real world (physics, sensors, the mission's
objectives) is :class:`alliance_app.testing.Team`.

Example (the toy mission of docs/writing-a-mission.md)::

    from robot_agent.testing import Robot

    def test_the_scout_heads_for_the_goal() -> None:
        r = Robot("toy_goal", "scout")
        first = r.tick(pose=(1.0, 1.5, 0.0))
        assert first.feedback["go-to-goal"] and first.active is None
        ticks = r.run(2.0, pose=(1.0, 1.5, 0.0))  # its motivation reaches θ within 1 s
        assert ticks[-1].active == "go-to-goal" and ticks[-1].command.left > 0
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import msgspec

from alliance_net.bus.base import Member
from alliance_net.bus.memory import MemoryBus, MemoryHub
from alliance_net.core.trace import TickTrace
from alliance_net.keys import Keys
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    Broadcast,
    MissionEvent,
    MotivationTrace,
    Pose,
    SensorFrame,
)
from alliance_net.mission import Mission
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES, BodyType
from robot_agent.agent import Agent
from robot_agent.behavior import Blackboard, Context
from robot_agent.mission import load_mission

B = TypeVar("B", bound=Blackboard)
A = TypeVar("A")

PoseLike = Pose | tuple[float, float, float] | None
"""A pose: a :class:`Pose`, ``(x, y, heading_radians)``, or None (no position fix)."""


def _pose(p: PoseLike) -> Pose | None:
    if p is None or isinstance(p, Pose):
        return p
    return Pose(float(p[0]), float(p[1]), float(p[2]))


def _body(body: str | BodyType | None) -> BodyType:
    if body is None:
        return next(iter(BUILTIN_BODY_TYPES.values()))  # the catalog's first
    return BUILTIN_BODY_TYPES[body] if isinstance(body, str) else body


def arguments(args: type[A], **values: Any) -> A:
    """A behavior's ``Args`` Struct from keyword values, decoded as the mission file's are
    (``[x, y]`` lists become points, ints become floats)."""
    return msgspec.convert(values, args)


def context(
    board: B,
    *,
    now: float = 0.0,
    tick: int = 1,
    robot: str = "r",
    pose: PoseLike = None,
    ir: Mapping[str, float] | None = None,
    bump: tuple[bool, ...] = (),
    beam: bool = False,
    gripper: str = "open",
    zones: tuple[str, ...] = (),
    body: str | BodyType | None = None,
    args: Any = None,
    events: Iterable[tuple[float, str, str, dict[str, Any]]] = (),
    emitted: list[tuple[str, dict[str, Any]]] | None = None,
    heard: Callable[[str, float], list[str]] | None = None,
) -> Context[B]:
    """The context a behavior set sees at one tick, with ``board`` started (at ``tick`` 1)
    and updated on it, as the agent does before any feedback is asked.

    ``body`` is a body type or a built-in one's name (default: the catalog's first);
    ``ir`` gives ranges by ray name (the body's other rays read inf: nothing seen);
    ``events`` are teammates' mission events (sim time sent, robot, kind, data);
    what the behavior emits is appended to ``emitted``; ``heard(task, within)`` answers
    which teammates claimed a task lately (default: none). ``args`` is ``ctx.args`` (the
    blackboard's ``Args``, see :func:`arguments`; default: an empty dict)."""
    shape = _body(body)
    readings = dict(ir or {})
    names = [r.name for r in shape.sensors.ir]
    unknown = sorted(set(readings) - set(names))
    if unknown:
        raise ValueError(f"no IR rays {unknown} on a {shape.name} (its rays: {names})")
    frame = SensorFrame(
        robot=robot,
        seq=tick,
        sim_time=now,
        pose=_pose(pose),
        ir=tuple(readings.get(n, math.inf) for n in names),
        bump=bump,
        beam=beam,
        gripper="closed" if gripper == "closed" else "open",
        zones=zones,
    )
    sink = emitted if emitted is not None else []
    ctx: Context[B] = Context(
        robot=robot,
        now=now,
        frame=frame,
        ir={n: readings.get(n, math.inf) for n in names},
        body=shape,
        board=board,
        args={} if args is None else args,
        emit=lambda kind, data: sink.append((kind, data)),
        heard=heard or (lambda _task, _within: []),
        tick=tick,
        events=list(events),
    )
    if tick == 1:
        board.start(ctx)
    board.update(ctx)
    return ctx


@dataclass
class Tick:
    """What one robot did at one tick."""

    command: ActuatorCommand
    """Its answer to the frame: wheel speeds, gripper, the active task."""
    trace: TickTrace
    """The decision: feedback, motivations, what activated or ended and why."""
    broadcasts: list[Broadcast] = field(default_factory=list)
    """What it broadcast at this tick (activity, mission events)."""

    @property
    def active(self) -> str | None:
        """The behavior set active after the tick (None: none)."""
        return self.trace.active

    @property
    def events(self) -> list[MissionEvent]:
        """The mission events it broadcast at this tick."""
        return [m for m in self.broadcasts if isinstance(m, MissionEvent)]

    @property
    def motivation(self) -> dict[str, float]:
        """Each behavior set's motivation after the tick."""
        return {s.name: s.motivation for s in self.trace.sets}

    @property
    def feedback(self) -> dict[str, bool]:
        """Each behavior set's sensory feedback at the tick."""
        return {s.name: s.feedback for s in self.trace.sets}


class Robot:
    """One robot of a mission, its real agent ticked in this process on scripted frames.

    ``mission`` is an installed mission's name, a mission file, or a loaded
    :class:`~alliance_net.mission.Mission`; the robot's arguments are decoded and checked
    as they are before a fleet starts. Frames come every ``step`` sim seconds (the
    world's 10 Hz by default); the robot's teammates are the mission's other robots, all
    counted live unless :meth:`tick` is told otherwise."""

    def __init__(
        self,
        mission: str | Mission,
        robot: str,
        *,
        seed: int = 0,
        world: str | None = None,
        step: float = 0.1,
    ) -> None:
        self.mission = load_mission(mission, world) if isinstance(mission, str) else mission
        self.mission.check_robot(robot)
        self.robot = robot
        self.step = step
        hub = MemoryHub()
        keys = Keys(f"harness-{robot}")
        self._world = MemoryBus(hub, keys, Member("world", "world"))
        self._answers: list[ActuatorCommand] = []
        self._traces: list[TickTrace] = []
        self._sent: list[Broadcast] = []
        self._world.subscribe(keys.cmd(robot), ActuatorCommand, self._on(self._answers))
        self._world.subscribe(keys.trace(robot), MotivationTrace, self._on_trace)
        self._world.subscribe(keys.activity(robot), Activity, self._on(self._sent))
        self._world.subscribe(keys.event(robot), MissionEvent, self._on(self._sent))
        self.agent = Agent(
            self.mission, robot, MemoryBus(hub, keys, Member("agent", robot)), seed=seed
        )
        self._inbox: list[Broadcast] = []
        self._seq = 0
        self.now = -step
        self.ir_names = [r.name for r in self.agent.body.sensors.ir]

    @staticmethod
    def _on(into: list[Any]) -> Callable[[str, Any, str], None]:
        return lambda _key, m, _sender: into.append(m)

    def _on_trace(self, _key: str, m: MotivationTrace, _sender: str) -> None:
        self._traces.append(m.trace)

    @property
    def board(self) -> Any:
        """The robot's blackboard (the mission's class)."""
        return self.agent.board

    @property
    def sets(self) -> dict[str, Any]:
        """The robot's behavior sets by name."""
        return self.agent.sets

    def hear(self, message: Broadcast) -> None:
        """Deliver a teammate's broadcast (an :class:`Activity` or a
        :class:`MissionEvent`) with the next frame, as the world's radio would."""
        self._inbox.append(message)

    def claim(self, teammate: str, task: str, behavior_set: str = "") -> None:
        """A teammate says it works on ``task`` (its activity broadcast, sent now)."""
        at = max(0.0, self.now)
        self.hear(
            Activity(
                robot=teammate, task=task, behavior_set=behavior_set or task, sim_time=at, since=at
            )
        )

    def tick(
        self,
        *,
        pose: PoseLike = None,
        ir: Mapping[str, float] | None = None,
        bump: tuple[bool, ...] = (),
        beam: bool = False,
        gripper: str = "open",
        zones: tuple[str, ...] = (),
        alive: Iterable[str] | None = None,
    ) -> Tick:
        """One frame (``step`` sim seconds after the last) and the agent's tick on it."""
        unknown = sorted(set(ir or {}) - set(self.ir_names))
        if unknown:
            raise ValueError(f"no IR rays {unknown} on this robot (its rays: {self.ir_names})")
        self._seq += 1
        self.now = round(self.now + self.step, 9)
        readings = dict(ir or {})
        inbox = sorted(
            self._inbox,
            key=lambda m: (m.sim_time, m.robot, isinstance(m, MissionEvent), m.seq),
        )
        self._inbox = []
        frame = SensorFrame(
            robot=self.robot,
            seq=self._seq,
            sim_time=self.now,
            pose=_pose(pose),
            lockstep=True,
            alive=tuple(sorted(self.mission.robots if alive is None else alive)),
            inbox=tuple(inbox),
            ir=tuple(readings.get(n, math.inf) for n in self.ir_names),
            bump=bump,
            beam=beam,
            gripper="closed" if gripper == "closed" else "open",
            zones=zones,
        )
        return self.tick_on(frame)

    def tick_on(self, frame: SensorFrame) -> Tick:
        """The agent's tick on a frame made by hand."""
        before = len(self._sent)
        self._world.publish(self._world.keys.sense(self.robot), frame)
        for _ in range(3):
            self.agent.bus.dispatch(0.0)
            self._world.dispatch(0.0)
        if not self._answers or self._answers[-1].seq != frame.seq:
            raise RuntimeError(f"the agent did not answer frame {frame.seq} (see its counters)")
        self.now = frame.sim_time
        return Tick(self._answers[-1], self._traces[-1], self._sent[before:])

    def run(self, seconds: float, **readings: Any) -> list[Tick]:
        """Tick for ``seconds`` sim seconds on the same readings."""
        return [self.tick(**readings) for _ in range(max(1, round(seconds / self.step)))]
