"""The behavior-set contract: the one page a mission author reads.

The agent (:mod:`robot_agent.agent`) owns the lifecycle and calls a mission's classes in
this order on every sensor frame (one tick):

1. ``Blackboard.start(ctx)`` once, on the robot's first tick (then ``recall(memory,
   ctx)`` if this agent is a restart and the blackboard remembered something before); then
   ``Blackboard.update(ctx)`` every tick: the robot's beliefs, built from its own sensors
   (``ctx.frame``, ``ctx.ir``) and its teammates' mission events (``ctx.events``). This is
   the only place beliefs change from outside a behavior set; it runs once a tick, before
   any feedback is asked.
2. ``BehaviorSet.applicable(ctx) -> bool`` for every set: its sensory feedback, the
   ALLIANCE input. It reads the blackboard and the sensors and changes nothing.
3. The motivation core ticks (impatience, acquiescence, cross-inhibition) and may end the
   active set (``deactivate(ctx, reason)``) or start one (``activate(ctx)``).
4. ``BehaviorSet.step(ctx) -> Step`` for the active set: a :class:`Status` and a
   :class:`Command`. ``Status.DONE`` ends the set in this same tick: its task is done (the
   learner counts a completed trial) and its motivation starts again from zero.
   ``Status.FAILED`` ends it too, with no completion. ``Status.RUNNING`` goes on.
5. Every always-on :class:`Competence` not named in the active set's ``suppresses`` may
   change the command (``adjust``); the agent sends it to the body.

What a behavior sees is a :class:`Context`: its robot's id, the sim time, the frame, the
IR readings by ray name, its body type (``ctx.body``: footprint, track, sensor layout,
so a generic behavior works on any body), the mission's blackboard (``ctx.board``), the
robot's mission arguments, ``emit(kind, data)`` to broadcast a mission event, and
``heard(task, within)``. Sets share state only through the blackboard: each mission
declares one :class:`Blackboard` subclass with typed fields, named by its sets'
``blackboard`` class attribute.

Behaviors and competences are registered by name (``@behavior("name")``,
``@competence("name")``) in the modules a mission package lists, so its mission file can
name them.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar, Generic, TypeVar

import msgspec

from alliance_net.messages import SensorFrame
from alliance_net.worlds.bodies import BodyType, IrRay


@dataclass(frozen=True)
class Command:
    """Wheel speeds (m/s) and the gripper."""

    left: float = 0.0
    right: float = 0.0
    gripper: str = "hold"

    @staticmethod
    def stop() -> Command:
        return Command()

    def with_gripper(self, gripper: str) -> Command:
        """The same wheel speeds with the gripper told ``open``, ``close`` or ``hold``."""
        return Command(self.left, self.right, gripper)

    @staticmethod
    def drive(v: float, omega: float, track: float) -> Command:
        """Forward speed v (m/s) and turn rate ω (rad/s, counter-clockwise) for wheels
        ``track`` metres apart (``ctx.drive`` fills in the robot's own track)."""
        return Command(v - omega * track / 2, v + omega * track / 2)


class Status(StrEnum):
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class Step:
    """What the active set did in one tick."""

    command: Command
    status: Status = Status.RUNNING

    @staticmethod
    def running(command: Command) -> Step:
        return Step(command, Status.RUNNING)

    @staticmethod
    def done(command: Command | None = None) -> Step:
        return Step(command or Command.stop(), Status.DONE)

    @staticmethod
    def failed(command: Command | None = None) -> Step:
        return Step(command or Command.stop(), Status.FAILED)


class Blackboard:
    """What a robot's behavior sets share: a mission subclasses it with typed fields.

    ``Args`` (optional): a msgspec Struct of the arguments it reads, which ``ctx.args``
    then holds (decoded from the type's ``defaults.args`` and the robot's ``robot_args``).

    ``start`` runs on the robot's first tick (when its first frame has come: the pose is
    known); ``update`` runs at the start of every tick after that one.

    ``remember`` and ``recall`` are the robot's own non-volatile store
    (:mod:`robot_agent.memory`): what ``remember`` returns (JSON-able; None: nothing) is
    written to the robot's disk, at most once a sim second and only when it changed; an
    agent started again in the same run gets it back through ``recall``, right after
    ``start``. Nothing is kept from one run to the next.
    """

    Args: ClassVar[type[Any] | None] = None

    def start(self, ctx: Context[Any]) -> None:
        """Initial beliefs (from the robot's arguments and first frame)."""

    def update(self, ctx: Context[Any]) -> None:
        """Beliefs from this tick's sensors and teammates' events."""

    def remember(self) -> dict[str, Any] | None:
        """What the robot keeps across a restart of its agent (default: nothing)."""
        return None

    def recall(self, memory: dict[str, Any], ctx: Context[Any]) -> None:
        """Beliefs from what an earlier start of this robot's agent remembered."""


BoardT = TypeVar("BoardT", bound=Blackboard)


@dataclass
class Context(Generic[BoardT]):
    """What a behavior sees at one tick. Only its own robot's sensors and messages.

    Generic in the mission's blackboard: a behavior that takes ``ctx: Context[Site]`` has
    ``ctx.board`` typed as a ``Site`` (a bare ``Context`` leaves it ``Any``)."""

    robot: str
    now: float
    frame: SensorFrame
    ir: Mapping[str, float]
    """IR readings by ray name (as the body type names its rays); inf: nothing seen or the
    sensor is dead."""
    body: BodyType
    board: BoardT
    """The mission's :class:`Blackboard` (typed by the mission's own subclass)."""
    args: Any
    """The robot's arguments: the blackboard's ``Args`` Struct, decoded from the type's
    ``defaults.args`` and the robot's ``robot_args`` (a dict of both when the blackboard
    declares no ``Args``)."""
    emit: Callable[[str, dict[str, Any]], None]
    """Broadcast a mission event (kind, data) to the team."""
    heard: Callable[[str, float], list[str]]
    """heard(task, within_s): teammates heard claiming ``task`` in the last seconds."""
    tick: int = 0
    events: list[tuple[float, str, str, dict[str, Any]]] = field(default_factory=list)
    """Teammates' mission events received since the last tick, oldest first: (sim time it
    was sent, robot, kind, data). A message that arrives late (delayed, reordered) can be
    older than one already seen."""

    def drive(self, v: float, omega: float = 0.0) -> Command:
        """Forward speed v (m/s) and turn rate ω (rad/s) for this robot's wheels."""
        return Command.drive(v, omega, self.body.track)

    def ahead(self, side: str) -> float:
        """The nearest reading of the IRs looking ahead on one side (``left``/``right``)."""
        return min(
            (self.ir.get(r.name, math.inf) for r in forward_rays(self.body, side)), default=math.inf
        )


def forward_rays(body: BodyType, side: str) -> tuple[IrRay, ...]:
    """The body's IRs that look ahead (within 60° of the heading) on ``side``: by angle, or
    for a ray straight ahead by where it sits on the body."""

    def on(r: IrRay) -> bool:
        angle = (r.angle + 180.0) % 360.0 - 180.0  # a ring's 315° is 45° to the right
        if abs(angle) > 60.0:
            return False
        lean = angle if angle != 0.0 else r.offset[1]
        return lean >= 0.0 if side == "left" else lean <= 0.0

    return tuple(r for r in body.sensors.ir if on(r))


class BehaviorSet:
    """Base of every behavior set (see the module's docstring for the contract).

    ``Args``: a msgspec Struct of the set's arguments; ``self.args`` is then one, decoded
    from the mission file before any process starts (see :mod:`robot_agent.arguments`).
    A set without ``Args`` gets a dict (deprecated)."""

    registry_name: ClassVar[str] = ""
    Args: ClassVar[type[Any] | None] = None
    suppresses: tuple[str, ...] = ()
    """Competences switched off while this set is active (read every tick: a set may
    change it between phases)."""
    blackboard: ClassVar[type[Blackboard]] = Blackboard
    """The mission's blackboard class, which the agent makes one of per robot."""

    def __init__(self, name: str, task: str, args: Any) -> None:
        self.name = name
        self.task = task
        self.args: Any = dict(args) if isinstance(args, Mapping) else args
        self.rng = random.Random(name)
        """The set's random numbers: the agent seeds it from the run's seed, the robot and
        the set, so one seed replays a run."""

    def applicable(self, ctx: Context[Any]) -> bool:
        raise NotImplementedError

    def activate(self, ctx: Context[Any]) -> None:
        """Called once when the set becomes active."""

    def step(self, ctx: Context[Any]) -> Step:
        return Step.running(Command.stop())

    def deactivate(self, ctx: Context[Any], reason: str) -> None:
        """Called once when the set stops being active (also after DONE or FAILED)."""


class Competence:
    """Base of every always-on competence."""

    registry_name: ClassVar[str] = ""

    def __init__(self, args: Mapping[str, Any]) -> None:
        self.args: Any = dict(args)

    def adjust(self, ctx: Context[Any], command: Command) -> Command:
        return command


BEHAVIORS: dict[str, type[BehaviorSet]] = {}
COMPETENCES: dict[str, type[Competence]] = {}

B = TypeVar("B", bound=type[BehaviorSet])
C = TypeVar("C", bound=type[Competence])


def behavior(name: str) -> Callable[[B], B]:
    def register(cls: B) -> B:
        known = BEHAVIORS.get(name)
        if known is not None and known.__qualname__ != cls.__qualname__:
            raise ValueError(f"behavior {name!r} is registered twice")
        cls.registry_name = name
        BEHAVIORS[name] = cls
        return cls

    return register


def competence(name: str) -> Callable[[C], C]:
    def register(cls: C) -> C:
        known = COMPETENCES.get(name)
        if known is not None and known.__qualname__ != cls.__qualname__:
            raise ValueError(f"competence {name!r} is registered twice")
        cls.registry_name = name
        COMPETENCES[name] = cls
        return cls

    return register


StructT = TypeVar("StructT", bound=msgspec.Struct)


def typed_args(struct: type[StructT], args: StructT | Mapping[str, Any]) -> StructT:
    """A set's (or blackboard's) arguments as its ``Args`` Struct: as the agent gives them
    (decoded from the mission file), or from a dict, as a set built by hand was given them
    before they were typed (the keys the Struct takes are decoded, a number may be written
    as a string, as ``float()`` took it; the other keys are left alone)."""
    if isinstance(args, Mapping):
        keys = {f.encode_name for f in msgspec.structs.fields(struct)}
        return msgspec.convert({k: v for k, v in args.items() if k in keys}, struct, strict=False)
    return args


def blackboard_of(sets: list[BehaviorSet]) -> type[Blackboard]:
    """The one blackboard class a robot's sets share: the most derived of theirs, which
    must be a subclass of every other."""
    return blackboard_for({s.name: type(s) for s in sets})


def blackboard_for(classes: Mapping[str, type[BehaviorSet]]) -> type[Blackboard]:
    """:func:`blackboard_of` for the sets' classes (set name → class)."""
    best: type[Blackboard] = Blackboard
    for name, cls in classes.items():
        b = cls.blackboard
        if issubclass(b, best):
            best = b
        elif not issubclass(best, b):
            raise ValueError(
                f"behavior set {name!r} shares a {b.__name__}, the others a {best.__name__}"
            )
    return best


TURN_GAP = 0.5
"""Sim seconds after its last turn past which avoid-obstacles chooses its way afresh (the
behavior drove elsewhere meanwhile, or did not drive forward)."""


@competence("avoid-obstacles")
class AvoidObstacles(Competence):
    """Turn away from anything close ahead; back off when bumped in front. It acts on a
    command that drives forward only (a turn in place or a reverse is left as it is).

    Once it turns one way it keeps turning that way, tick after tick, until nothing is
    close ahead on either side. Choosing afresh each tick, a robot that faces a corner or
    a teammate squarely, near on both sides, turned left and right on alternate ticks as
    the noise of its IRs went, and stayed where it was: a wandering robot stood in a corner
    of the room that way for 72 s, until ψ gave its task up."""

    def __init__(self, args: Mapping[str, Any]) -> None:
        super().__init__(args)
        self.way = 0.0
        """The way it is turning (1: counter-clockwise, -1: clockwise, 0: not turning)."""
        self.last = -math.inf
        """The sim time of the last tick at which it turned."""

    def adjust(self, ctx: Context[Any], command: Command) -> Command:
        if command.left + command.right <= 0.02:
            return command  # not moving forward
        near = float(self.args.get("near", 0.15))
        left, right = ctx.ahead("left"), ctx.ahead("right")
        bumped = bool(ctx.frame.bump) and ctx.frame.bump[0]
        if bumped:
            return Command(-0.05, -0.1, command.gripper)
        if left < near or right < near:
            if self.way == 0.0 or ctx.now - self.last > TURN_GAP:
                self.way = -1.0 if left < right else 1.0  # away from the nearer side
            self.last = ctx.now
            turn = 0.1
            return Command(-turn * self.way, turn * self.way, command.gripper)
        self.way = 0.0
        return command


@behavior("wander")
class Wander(BehaviorSet):
    """Drive about, turning now and then (obstacles are the competence's business).

    Always applicable unless ``until`` (sim seconds) has passed. For load tests and as the
    simplest example of a behavior set.
    """

    def __init__(self, name: str, task: str, args: Mapping[str, Any]) -> None:
        super().__init__(name, task, args)
        self.speed = float(args.get("speed", 0.15))
        self.until = float(args.get("until", float("inf")))
        self.turn_every = float(args.get("turn_every", 5.0))
        self.started = 0.0

    def applicable(self, ctx: Context[Any]) -> bool:
        return ctx.now < self.until

    def activate(self, ctx: Context[Any]) -> None:
        self.started = ctx.now

    def step(self, ctx: Context[Any]) -> Step:
        phase = (ctx.now - self.started) % self.turn_every
        if phase < 1.0:
            return Step.running(ctx.drive(0.0, 0.8))
        return Step.running(ctx.drive(self.speed))
