"""The toy mission as it was written before typed arguments (a dict of them): it must
still load and pass, with a deprecation warning at most."""

from __future__ import annotations

import math

from robot_agent.behavior import BehaviorSet, Blackboard, Context, Step, behavior


class Seen(Blackboard):
    def __init__(self) -> None:
        self.arrived = False
        self.ticks = 0

    def update(self, ctx: Context) -> None:
        self.ticks += 1


@behavior("legacy-go-to")
class GoTo(BehaviorSet):
    blackboard = Seen

    def __init__(self, name: str, task: str, args: dict[str, object]) -> None:
        super().__init__(name, task, args)
        self.x = float(str(args["x"]))
        self.y = float(str(args["y"]))

    def applicable(self, ctx: Context) -> bool:
        return not ctx.board.arrived

    def step(self, ctx: Context) -> Step:
        pose = ctx.frame.pose
        if pose is None:
            return Step.failed()
        dx, dy = self.x - pose.x, self.y - pose.y
        if math.hypot(dx, dy) < 0.15:
            ctx.board.arrived = True
            return Step.done()
        err = (math.atan2(dy, dx) - pose.heading + math.pi) % (2 * math.pi) - math.pi
        v = 0.3 if abs(err) < 0.4 else 0.0
        return Step.running(ctx.drive(v, max(-1.5, min(1.5, 3.0 * err))))
