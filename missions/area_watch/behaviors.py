"""Behavior sets of the area watch mission: one per area, for a large team.

``watch-area`` (arguments ``area``, its rectangle ``x0``, ``y0``, ``x1``, ``y1``,
``distance`` and ``speed``): drive to the area round what stands in the way, wander in it
until the robot has driven ``distance`` m inside, then report the area watched (a
``watched-<area>`` mission event, which the world counts from a robot standing in the
area) and tell the team. The sensory feedback of a set is that its area is not known to
be watched.

A robot knows an area watched from its own report or a teammate's ``watched`` event.
Every robot repeats what it knows every ``GOSSIP`` sim seconds, so that a lost message
delays a teammate's knowledge but cannot leave it believing for ever that an area is still
to watch; what it knows survives a restart of its agent (the blackboard's memory).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import msgspec

from robot_agent.behavior import (
    BehaviorSet,
    Blackboard,
    Command,
    Context,
    Step,
    behavior,
    typed_args,
)
from robot_agent.navigation import Headway, Navigator, pose_of, steer

GOSSIP = 5.0
"""Sim seconds between two repetitions of what a robot knows watched."""
STRIDE = 0.15
"""Distances are counted in strides of this length (m), so that the noise of each position
fix does not add up."""
EDGE = 0.45
"""A wanderer this near its area's edge, heading out, turns back toward the middle."""
STUCK_AFTER = 5.0
"""Sim seconds without 5 cm of headway after which a wanderer backs off and turns."""


class Watch(Blackboard):
    """Which areas the robot knows watched."""

    def __init__(self) -> None:
        self.watched: set[str] = set()
        self.last_gossip = -math.inf

    def start(self, ctx: Context[Watch]) -> None:
        self.last_gossip = ctx.now

    def update(self, ctx: Context[Watch]) -> None:
        for _t, _robot, kind, data in ctx.events:
            if kind == "watched":
                self.watched.update(a for a in str(data.get("areas", "")).split(",") if a)
        if self.watched and ctx.now - self.last_gossip >= GOSSIP:
            self.tell(ctx)

    def finish(self, ctx: Context[Watch], area: str) -> None:
        """The robot's own report of ``area``: believed, and told at once."""
        self.watched.add(area)
        ctx.emit(f"watched-{area}", {"area": area})
        self.tell(ctx)

    def tell(self, ctx: Context[Watch]) -> None:
        ctx.emit("watched", {"areas": ",".join(sorted(self.watched))})
        self.last_gossip = ctx.now

    def remember(self) -> dict[str, Any] | None:
        return {"watched": sorted(self.watched)} if self.watched else None

    def recall(self, memory: dict[str, Any], ctx: Context[Watch]) -> None:
        self.watched.update(str(a) for a in memory.get("watched", []))


class WatchAreaArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The arguments of ``watch-area``."""

    x0: float
    y0: float
    x1: float
    y1: float
    """The area's rectangle (m): its corners (x0, y0) and (x1, y1)."""
    area: str | None = None
    """The area's name, as its report (``watched-<area>``) and the team's gossip name it.
    None: the set's name."""
    distance: float = 5.0
    """How far the robot drives inside the area before it reports it watched (m)."""
    speed: float = 0.25
    """Forward speed (m/s)."""


@behavior("watch-area")
class WatchArea(BehaviorSet):
    Args = WatchAreaArgs
    args: WatchAreaArgs
    blackboard = Watch

    def __init__(self, name: str, task: str, args: WatchAreaArgs | Mapping[str, Any]) -> None:
        try:
            decoded = typed_args(WatchAreaArgs, args)
        except msgspec.ValidationError as exc:  # a ValueError, as before
            raise ValueError(f"behavior set {name!r}: {exc}") from None
        super().__init__(name, task, decoded)
        a = self.args
        self.area = name if a.area is None else a.area
        box = (a.x0, a.y0, a.x1, a.y1)
        self.box = box
        if box[2] - box[0] <= 2 * EDGE or box[3] - box[1] <= 2 * EDGE:
            raise ValueError(f"behavior set {name!r}: the area {box} is too small to wander in")
        self.distance = a.distance
        self.speed = a.speed
        self.navigator = Navigator()
        self.headway = Headway(STUCK_AFTER)
        self.covered = 0.0
        self.last: tuple[float, float] | None = None
        self.next_turn = 0.0
        self.turning_until = -math.inf
        self.backing_until = -math.inf
        self.veer = 1.0

    @property
    def middle(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box
        return ((x0 + x1) / 2, (y0 + y1) / 2)

    def _inside(self, x: float, y: float, margin: float = 0.0) -> bool:
        x0, y0, x1, y1 = self.box
        return x0 + margin <= x <= x1 - margin and y0 + margin <= y <= y1 - margin

    def applicable(self, ctx: Context[Watch]) -> bool:
        return self.area not in ctx.board.watched

    def activate(self, ctx: Context[Watch]) -> None:
        self.covered = 0.0
        self.last = None
        self.headway.clear()
        self.next_turn = ctx.now + self.rng.uniform(3.0, 6.0)
        self.turning_until = self.backing_until = -math.inf

    def step(self, ctx: Context[Watch]) -> Step:
        pose = pose_of(ctx)
        if pose is None:
            return Step.running(Command.stop())
        x, y, heading = pose
        if not self._inside(x, y, 0.2):  # on its way (or drifted out): to the middle
            self.last = None
            return Step.running(self.navigator.go(ctx, self.middle, self.speed))
        if self.last is None:
            self.last = (x, y)
        elif math.dist(self.last, (x, y)) >= STRIDE:
            self.covered += math.dist(self.last, (x, y))
            self.last = (x, y)
        if self.covered >= self.distance:
            ctx.board.finish(ctx, self.area)
            return Step.done()
        return Step.running(self._wander(ctx, x, y, heading))

    def _wander(self, ctx: Context[Watch], x: float, y: float, heading: float) -> Command:
        now = ctx.now
        if now < self.backing_until:
            return ctx.drive(-0.1, self.veer)
        if self.headway.stuck(now, (x, y)):
            self.veer = self.rng.choice((-1.0, 1.0))
            self.backing_until = now + 1.5
            return ctx.drive(-0.1, self.veer)
        ahead = (x + EDGE * math.cos(heading), y + EDGE * math.sin(heading))
        if not self._inside(*ahead):  # about to leave: head back toward the middle
            return steer(ctx, self.middle, self.speed)
        if now < self.turning_until:
            return ctx.drive(0.05, self.veer * 0.9)
        if now >= self.next_turn:
            self.veer = self.rng.choice((-1.0, 1.0))
            self.turning_until = now + self.rng.uniform(0.8, 2.0)
            self.next_turn = now + self.rng.uniform(3.0, 6.0)
        return ctx.drive(self.speed)
