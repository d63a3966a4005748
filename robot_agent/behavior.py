"""Behavior sets and always-on competences: the small classes a mission provides.

The agent owns the lifecycle; a behavior set fills in hooks:

- ``applicable(ctx)``: its sensory feedback (the ALLIANCE input), asked every tick;
- ``activate(ctx)`` when its motivational behavior crosses θ;
- ``step(ctx) -> Command`` every tick while active;
- ``deactivate(ctx, reason)`` when it stops (feedback, acquiescence).

A competence (such as obstacle avoidance) runs below the behavior sets every tick and
may change the command, unless the active set names it in ``suppresses``. Both are
registered by name, so a mission file can name them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

from alliance_net.messages import SensorFrame


@dataclass(frozen=True)
class Command:
    left: float = 0.0
    right: float = 0.0
    gripper: str = "hold"

    @staticmethod
    def stop() -> Command:
        return Command()

    @staticmethod
    def drive(v: float, omega: float = 0.0, track: float = 0.225) -> Command:
        """Forward speed v (m/s) and turn rate ω (rad/s, counter-clockwise)."""
        return Command(v - omega * track / 2, v + omega * track / 2)


@dataclass
class Context:
    """What a behavior sees at one tick. Only its own robot's sensors and messages."""

    robot: str
    now: float
    frame: SensorFrame
    ir: Mapping[str, float]
    """IR readings by ray name (``front:left``...); inf: nothing seen or sensor dead."""
    shared: dict[str, Any]
    """State the robot's behaviors share (beliefs built from sensors and messages)."""
    args: Mapping[str, Any]
    """The mission's arguments for this robot."""
    emit: Callable[[str, dict[str, Any]], None]
    """Broadcast a mission event (kind, data) to the team."""
    heard: Callable[[str, float], list[str]]
    """heard(task, within_s): teammates heard claiming ``task`` in the last seconds."""
    tick: int = 0
    events: list[tuple[float, str, str, dict[str, Any]]] = field(default_factory=list)
    """Teammates' mission events received since the last tick, oldest first: (sim time it
    was sent, robot, kind, data). A message that arrives late (delayed, reordered) can be
    older than one already seen."""


class BehaviorSet:
    """Base of every behavior set."""

    registry_name: ClassVar[str] = ""
    suppresses: ClassVar[tuple[str, ...]] = ()

    def __init__(self, name: str, task: str, args: Mapping[str, Any]) -> None:
        self.name = name
        self.task = task
        self.args = dict(args)

    def applicable(self, ctx: Context) -> bool:
        raise NotImplementedError

    def activate(self, ctx: Context) -> None:
        """Called once when the set becomes active."""

    def step(self, ctx: Context) -> Command:
        return Command.stop()

    def deactivate(self, ctx: Context, reason: str) -> None:
        """Called once when the set stops being active."""


class Competence:
    """Base of every always-on competence."""

    registry_name: ClassVar[str] = ""

    def __init__(self, args: Mapping[str, Any]) -> None:
        self.args = dict(args)

    def adjust(self, ctx: Context, command: Command) -> Command:
        return command


BEHAVIORS: dict[str, type[BehaviorSet]] = {}
COMPETENCES: dict[str, type[Competence]] = {}

B = TypeVar("B", bound=type[BehaviorSet])
C = TypeVar("C", bound=type[Competence])


def behavior(name: str) -> Callable[[B], B]:
    def register(cls: B) -> B:
        if name in BEHAVIORS:
            raise ValueError(f"behavior {name!r} is registered twice")
        cls.registry_name = name
        BEHAVIORS[name] = cls
        return cls

    return register


def competence(name: str) -> Callable[[C], C]:
    def register(cls: C) -> C:
        if name in COMPETENCES:
            raise ValueError(f"competence {name!r} is registered twice")
        cls.registry_name = name
        COMPETENCES[name] = cls
        return cls

    return register


@competence("avoid-obstacles")
class AvoidObstacles(Competence):
    """Turn away from anything close ahead; back off when bumped in front."""

    def adjust(self, ctx: Context, command: Command) -> Command:
        if command.left <= 0 and command.right <= 0:
            return command  # not moving forward
        near = float(self.args.get("near", 0.15))
        left = min(
            (v for k, v in ctx.ir.items() if k.startswith("front:left")), default=float("inf")
        )
        right = min(
            (v for k, v in ctx.ir.items() if k.startswith("front:right")), default=float("inf")
        )
        bumped = bool(ctx.frame.bump) and ctx.frame.bump[0]
        if bumped:
            return Command(-0.05, -0.1, command.gripper)
        if left < near or right < near:
            turn = 0.1
            return (
                Command(turn, -turn, command.gripper)
                if left < right
                else Command(-turn, turn, command.gripper)
            )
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

    def applicable(self, ctx: Context) -> bool:
        return ctx.now < self.until

    def activate(self, ctx: Context) -> None:
        self.started = ctx.now

    def step(self, ctx: Context) -> Command:
        phase = (ctx.now - self.started) % self.turn_every
        if phase < 1.0:
            return Command.drive(0.0, 0.8)
        return Command.drive(self.speed)
