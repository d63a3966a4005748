"""A behavior set with a bug that shows at ``raise_at`` sim seconds."""

from __future__ import annotations

import msgspec

from robot_agent.behavior import BehaviorSet, Blackboard, Context, Step, behavior


class WanderArgs(msgspec.Struct, kw_only=True, frozen=True):
    raise_at: float
    """The sim time at which ``step`` raises."""


@behavior("toy-raise-at")
class RaiseAt(BehaviorSet):
    Args = WanderArgs
    args: WanderArgs

    def applicable(self, ctx: Context[Blackboard]) -> bool:
        return True

    def step(self, ctx: Context[Blackboard]) -> Step:
        if ctx.now >= self.args.raise_at:
            raise ZeroDivisionError(f"a bug in the toy behavior at sim {ctx.now:.1f} s")
        return Step.running(ctx.drive(0.1, 0.3))
