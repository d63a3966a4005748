"""The toy mission's one behavior set, written against the framework's contract only
(docs/writing-a-mission.md walks through it)."""

from __future__ import annotations

import math

import msgspec

from robot_agent.behavior import BehaviorSet, Blackboard, Context, Step, behavior
from robot_agent.navigation import pose_of, steer


class Seen(Blackboard):
    """What the robot believes: whether it has arrived."""

    def __init__(self) -> None:
        self.arrived = False
        self.ticks = 0

    def update(self, ctx: Context[Seen]) -> None:
        self.ticks += 1


class GoToArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The set's arguments, as the mission file gives them."""

    goal: tuple[float, float]
    """Where to go (x, y metres)."""
    speed: float = 0.3
    """Forward speed (m/s)."""
    near: float = 0.15
    """How close counts as there (m)."""


@behavior("toy-go-to")
class GoTo(BehaviorSet):
    Args = GoToArgs
    args: GoToArgs
    blackboard = Seen

    def applicable(self, ctx: Context[Seen]) -> bool:
        return not ctx.board.arrived

    def step(self, ctx: Context[Seen]) -> Step:
        pose = pose_of(ctx)
        if pose is None:
            return Step.failed()
        x, y = self.args.goal
        if math.hypot(x - pose[0], y - pose[1]) < self.args.near:
            ctx.board.arrived = True
            return Step.done()
        return Step.running(steer(ctx, (x, y), self.args.speed))
