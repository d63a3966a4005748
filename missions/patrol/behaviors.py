"""Behavior sets of the patrol mission (the ROS paper, section V).

Every robot knows the room's extents (its map: the ``room_*`` arguments) and where the
report area is. The three patrol tasks are each needed once:

- ``boundary-patrol``: drive to the nearest wall, then follow the walls with the wall on
  the left (side IRs) until back where the wall was found, having come near every wall
  and driven most of the room's perimeter (a loop round a pillar or a teammate does not
  count);
- ``wander-left-side`` / ``wander-right-side``: wander with obstacle avoidance, kept on
  its half of the room by its pose, until it has driven ``distance`` m there;
- ``report``: applicable only once the other three are done; go to the report area and
  publish a ``report`` event (the world, as referee, completes the mission on it).

The sensory feedback of each set is that its task is not known to be done. A robot knows
a task done from its own completion or a teammate's ``done`` event. Since a lost
completion message would leave a robot believing forever that a task is still to do (it
would do it again, and never report), every robot repeats what it knows done every
``GOSSIP`` sim seconds: lost messages delay the report, as in the paper's second
experiment, but cannot stop it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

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
from robot_agent.navigation import Extent, Headway, Navigator, pose_of, steer, turn_to, wrap

GOSSIP = 5.0
"""Sim seconds between two repetitions of what a robot knows done."""
TURN_TIMEOUT = 6.0
"""Sim seconds a turn in place may take before the robot sets off as it is (wedged)."""
LOST_FOR = 3.0
"""Sim seconds a wall follower arcs toward a wall it lost before it heads straight for
the nearest wall instead (an arc begun facing away from the wall closes on itself)."""
NEAR = 0.3
"""Something closer than this ahead (m) is in the way."""
STUCK_AFTER = 6.0
"""Sim seconds without 5 cm of headway after which a wanderer backs off and turns."""
WEDGED_AFTER = 3.0
"""Sim seconds a wall follower may turn in place, away from what is ahead, without its
heading changing before it backs off: wedged between the wall and a teammate parked by it
(at seed 628 of patrol_nofault r0 stood so for 50 s, until φ let a teammate take the
patrol over)."""
BACK_OFF = 1.5
"""Sim seconds a wedged wall follower backs off, straight, before it turns again."""
STRIDE = 0.15
"""Distances are counted in strides of this length (m) between measured positions, so
that the noise of each position fix (a few cm) does not add up to metres."""


class PatrolArgs(msgspec.Struct, kw_only=True, frozen=True):
    """What the blackboard reads of a robot's arguments (its type's ``defaults.args`` under
    its ``robot_args``): the room's extents, its map."""

    room_x0: float = 0.0
    room_y0: float = 0.0
    room_x1: float = 6.0
    room_y1: float = 4.0


class Patrol(Blackboard):
    """What a robot believes about the patrol: which tasks are done, by whom, and whether
    the report is out."""

    Args = PatrolArgs

    def __init__(self) -> None:
        self.done: dict[str, tuple[str, float]] = {}
        """Task → (robot, sim time) of the first completion the robot knows of."""
        self.reported = False
        self.room = (0.0, 0.0, 6.0, 4.0)
        self.last_gossip = -math.inf

    def start(self, ctx: Context[Patrol]) -> None:
        a: PatrolArgs = ctx.args
        self.room = (a.room_x0, a.room_y0, a.room_x1, a.room_y1)
        self.last_gossip = ctx.now

    def update(self, ctx: Context[Patrol]) -> None:
        for t, robot, kind, data in ctx.events:
            if kind == "done":
                for task in str(data.get("tasks", "")).split(","):
                    if task and task not in self.done:
                        self.done[task] = (robot, t)
            elif kind == "report":
                self.reported = True
        if self.done and ctx.now - self.last_gossip >= GOSSIP:
            self._tell(ctx, "")

    def finish(self, ctx: Context[Patrol], task: str) -> None:
        """The robot's own completion of ``task``: believed, and told at once."""
        self.done.setdefault(task, (ctx.robot, ctx.now))
        self._tell(ctx, task)

    def _tell(self, ctx: Context[Patrol], task: str) -> None:
        ctx.emit("done", {"task": task, "tasks": ",".join(sorted(self.done))})
        self.last_gossip = ctx.now

    @property
    def midline(self) -> float:
        return (self.room[0] + self.room[2]) / 2

    @property
    def perimeter(self) -> float:
        return 2 * ((self.room[2] - self.room[0]) + (self.room[3] - self.room[1]))

    def remember(self) -> dict[str, Any] | None:
        return {
            "done": {t: [r, at] for t, (r, at) in self.done.items()},
            "reported": self.reported,
        }

    def recall(self, memory: dict[str, Any], ctx: Context[Patrol]) -> None:
        for task, v in (memory.get("done") or {}).items():
            if isinstance(v, list) and len(v) == 2:
                self.done.setdefault(str(task), (str(v[0]), float(v[1])))
        self.reported = self.reported or bool(memory.get("reported", False))


class PatrolTaskArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The arguments every patrol task takes."""

    speed: float = 0.2
    """Forward speed (m/s)."""


class _PatrolTask(BehaviorSet):
    """A task needed once: applicable while nobody is known to have done it."""

    Args = PatrolTaskArgs
    args: PatrolTaskArgs
    blackboard = Patrol

    def __init__(self, name: str, task: str, args: PatrolTaskArgs | Mapping[str, Any]) -> None:
        super().__init__(name, task, typed_args(PatrolTaskArgs, args))
        self.speed = self.args.speed

    def applicable(self, ctx: Context[Patrol]) -> bool:
        return self.task not in ctx.board.done


# -- boundary-patrol ------------------------------------------------------------------------


def side_rays(ctx: Context[Patrol], side: str = "left") -> tuple[float, float]:
    """The readings of the IRs looking sideways (60° to 120° off the heading) on ``side``:
    (the frontmost, the rearmost) by where they sit on the body; inf: nothing seen, or no
    such ray."""
    sign = 1.0 if side == "left" else -1.0
    rays = sorted(
        (r for r in ctx.body.sensors.ir if 60.0 <= sign * r.angle <= 120.0),
        key=lambda r: -r.offset[0],
    )
    if not rays:
        return math.inf, math.inf
    return ctx.ir.get(rays[0].name, math.inf), ctx.ir.get(rays[-1].name, math.inf)


class BoundaryPatrolArgs(PatrolTaskArgs, kw_only=True, frozen=True):
    """The arguments of ``boundary-patrol``."""

    gap: float = 0.15
    """How far from the wall it keeps its side IRs (m)."""


@behavior("boundary-patrol")
class BoundaryPatrol(_PatrolTask):
    """Find the nearest wall, then follow the walls with the wall on the left (the side
    IRs) until back at the point where the wall was found, tracking how far it has gone
    and the extremes of its positions. Obstacle avoidance is off: the follower turns away from
    what is ahead itself, and the competence would fight the wall it follows."""

    Args = BoundaryPatrolArgs
    args: BoundaryPatrolArgs
    suppresses = ("avoid-obstacles",)

    def __init__(self, name: str, task: str, args: BoundaryPatrolArgs | Mapping[str, Any]) -> None:
        super().__init__(name, task, typed_args(BoundaryPatrolArgs, args))
        self.gap = self.args.gap
        self.phase = "to-wall"
        self.heading = 0.0
        self.turn_began = 0.0
        self.found: tuple[float, float] | None = None
        self.travelled = 0.0
        self.extent = Extent()
        """The extremes of its positions since the wall was found: a loop round the room
        reaches near every wall (a loop round a pillar, or circles where a teammate pushed
        it off the wall, do not)."""
        self.set_off = False
        """Whether it has turned to the wall's heading (or given up turning) and set off."""
        self.stride: tuple[float, float] | None = None
        self.lost_since: float | None = None
        self.seeking: float | None = None
        """The heading it drives on, straight, until something is ahead: to the nearest
        wall after losing the one it followed, or away from what it was circling."""
        self.ccw = 0.0
        self.stride_heading = 0.0
        self.turning: tuple[float, float] | None = None
        """Since when, and from what heading, it has been turning away from what is ahead
        (None: it is not)."""
        self.backing_until = -math.inf

    def activate(self, ctx: Context[Patrol]) -> None:
        self.turning = None
        self.backing_until = -math.inf
        self.stride = None
        self.lost_since = None
        self.seeking = None
        self.phase = "to-wall"
        self.found = None
        self.travelled = 0.0
        self.extent = Extent()
        self.set_off = False
        self.turn_began = ctx.now
        pose = pose_of(ctx)
        board = ctx.board
        if pose is not None:
            self.heading = _nearest_wall(pose[0], pose[1], board.room)

    def step(self, ctx: Context[Patrol]) -> Step:
        pose = pose_of(ctx)
        if pose is None:
            return Step.running(Command.stop())
        if self.phase == "to-wall":
            return self._to_wall(ctx, pose)
        return self._follow(ctx, pose)

    def _to_wall(self, ctx: Context[Patrol], pose: tuple[float, float, float]) -> Step:
        x, y, h = pose
        board = ctx.board
        cmd, there = turn_to(ctx, self.heading)
        if not there and not self.set_off and ctx.now - self.turn_began < TURN_TIMEOUT:
            return Step.running(cmd)
        self.set_off = True
        ahead = min(ctx.ahead("left"), ctx.ahead("right"))
        wall = _distance_to_wall(x, y, self.heading, board.room)
        if ahead < NEAR or any(ctx.frame.bump):
            if wall < 0.6:
                self.phase = "follow"
                self.found = (x, y)
                return Step.running(Command.stop())
            # a pillar or a teammate on the way to the wall: go round it
            return Step.running(ctx.drive(0.08, -1.0))
        return Step.running(
            ctx.drive(self.speed, max(-1.2, min(1.2, 2.0 * wrap(self.heading - h))))
        )

    def _follow(self, ctx: Context[Patrol], pose: tuple[float, float, float]) -> Step:
        x, y, h = pose
        board = ctx.board
        self.extent.see(x, y)
        if self.stride is None or math.dist(self.stride, (x, y)) >= STRIDE:
            if self.stride is not None:
                self.travelled += math.dist(self.stride, (x, y))
                # turning left, net, since it last turned right: circling something on
                # its left (a teammate parked by the wall, a pillar), not the room
                self.ccw = max(0.0, self.ccw + wrap(h - self.stride_heading))
            self.stride = (x, y)
            self.stride_heading = h
        if self.ccw > 1.5 * math.pi and self.seeking is None:
            self.ccw = 0.0
            self.seeking = wrap(h - math.pi / 2)  # leave it: away to the right, straight on
        if (
            self.found is not None
            and math.dist(self.found, (x, y)) < 0.4
            and self.travelled > 0.6 * board.perimeter
            and self.extent.near_every_wall(board.room, 0.6)
        ):
            board.finish(ctx, self.task)
            return Step.done()
        ahead = min(ctx.ahead("left"), ctx.ahead("right"))
        if ctx.now < self.backing_until:
            return Step.running(ctx.drive(-0.1, 0.0))
        if ahead < NEAR or (ctx.frame.bump and ctx.frame.bump[0]):
            if self.seeking is not None:  # reached what it headed for: follow it from here
                self.seeking = None
                self.lost_since = ctx.now
            if self.turning is None:
                self.turning = (ctx.now, h)
            elif ctx.now - self.turning[0] > WEDGED_AFTER:
                if abs(wrap(h - self.turning[1])) < 0.2:  # the turn gets nowhere: wedged
                    self.backing_until = ctx.now + BACK_OFF
                    self.turning = None
                    return Step.running(ctx.drive(-0.1, 0.0))
                self.turning = (ctx.now, h)
            return Step.running(ctx.drive(0.0, -1.0))  # a corner: turn right, away from it
        self.turning = None
        if self.seeking is not None:  # straight on to the wall, whatever is beside it
            err = wrap(self.seeking - h)
            if abs(err) > 0.3:
                return Step.running(ctx.drive(0.0, math.copysign(1.0, err)))
            return Step.running(ctx.drive(self.speed, 2.0 * err))
        front, rear = side_rays(ctx, "left")
        if math.isinf(front) and math.isinf(rear):
            # lost the wall: arc toward it (round a corner); lost for longer (it turned
            # away from the wall, or a teammate pushed it off), head straight for the
            # nearest wall by the map
            if self.lost_since is None:
                self.lost_since = ctx.now
            if ctx.now - self.lost_since < LOST_FOR:
                return Step.running(ctx.drive(0.12, 0.9))
            self.seeking = _nearest_wall(x, y, board.room)
            return Step.running(Command.stop())
        self.lost_since = None
        side = min(front, rear)
        skew = (front - rear) if not (math.isinf(front) or math.isinf(rear)) else 0.0
        omega = 3.0 * (side - self.gap) + 4.0 * skew
        return Step.running(ctx.drive(self.speed, max(-1.2, min(1.2, omega))))


def _nearest_wall(x: float, y: float, room: tuple[float, float, float, float]) -> float:
    """The heading (rad) straight at the wall nearest to (x, y)."""
    x0, y0, x1, y1 = room
    options = (
        (x - x0, math.pi),
        (x1 - x, 0.0),
        (y - y0, -math.pi / 2),
        (y1 - y, math.pi / 2),
    )
    return min(options)[1]


def _distance_to_wall(
    x: float, y: float, heading: float, room: tuple[float, float, float, float]
) -> float:
    """How far the wall is from (x, y) along ``heading`` (one of the four axis headings)."""
    x0, y0, x1, y1 = room
    c, s = math.cos(heading), math.sin(heading)
    if abs(c) > abs(s):
        return x1 - x if c > 0 else x - x0
    return y1 - y if s > 0 else y - y0


# -- wander-left-side / wander-right-side --------------------------------------------------


class WanderSideArgs(PatrolTaskArgs, kw_only=True, frozen=True):
    """The arguments of ``wander-side``."""

    side: Literal["left", "right"] = "left"
    """The half of the room it wanders: left (x below the room's midline) or right."""
    distance: float = 12.0
    """How far it drives on its side before its task is done (m)."""
    margin: float = 0.35
    """How far past the midline its side begins (m)."""


@behavior("wander-side")
class WanderSide(_PatrolTask):
    """Wander one half of the room (``side``: left, x below the room's midline, or
    right), turning now and then by the set's own seeded generator and away from what is
    ahead, until it has driven ``distance`` m on its side. Off its side (by its pose) it
    heads back; only the driving on its side counts. The always-on obstacle avoidance
    stays on."""

    Args = WanderSideArgs
    args: WanderSideArgs

    def __init__(self, name: str, task: str, args: WanderSideArgs | Mapping[str, Any]) -> None:
        try:
            decoded = typed_args(WanderSideArgs, args)
        except msgspec.ValidationError as exc:  # a ValueError, as before
            raise ValueError(f"behavior set {name!r}: {exc}") from None
        super().__init__(name, task, decoded)
        self.side: str = self.args.side
        self.distance = self.args.distance
        self.margin = self.args.margin
        self.covered = 0.0
        self.last: tuple[float, float] | None = None
        self.next_turn = 0.0
        self.turning_until = -math.inf
        self.veer = 1.0
        self.headway = Headway(STUCK_AFTER)
        self.backing_until = -math.inf

    def activate(self, ctx: Context[Patrol]) -> None:
        self.covered = 0.0
        self.last = None
        self.headway.clear()
        self.next_turn = ctx.now + self.rng.uniform(4.0, 9.0)
        self.turning_until = -math.inf
        self.backing_until = -math.inf

    def _mine(self, x: float, board: Patrol) -> bool:
        mid = board.midline
        return x < mid - self.margin if self.side == "left" else x > mid + self.margin

    def step(self, ctx: Context[Patrol]) -> Step:
        pose = pose_of(ctx)
        if pose is None:
            return Step.running(Command.stop())
        x, y, _ = pose
        board = ctx.board
        mine = self._mine(x, board)
        if self.last is None or not mine:
            self.last = (x, y) if mine else None
        elif math.dist(self.last, (x, y)) >= STRIDE:
            self.covered += math.dist(self.last, (x, y))
            self.last = (x, y)
        if self.covered >= self.distance:
            board.finish(ctx, self.task)
            return Step.done()
        if ctx.now < self.backing_until:
            return Step.running(ctx.drive(-0.1, self.veer))
        if self.headway.stuck(ctx.now, (x, y)):
            self.veer = self.rng.choice((-1.0, 1.0))
            self.backing_until = ctx.now + 2.0
            return Step.running(ctx.drive(-0.1, self.veer))
        if not mine:  # back to its own half, well inside it
            mid = board.midline
            gx = mid - 1.0 if self.side == "left" else mid + 1.0
            gy = min(max(y, board.room[1] + 0.8), board.room[3] - 0.8)
            return Step.running(steer(ctx, (gx, gy), self.speed))
        left, right = ctx.ahead("left"), ctx.ahead("right")
        if min(left, right) < NEAR:
            # a wall, a pillar or a teammate: turn away from the nearer side for a while
            if ctx.now >= self.turning_until:
                self.veer = -1.0 if left < right else 1.0
                self.turning_until = ctx.now + self.rng.uniform(0.8, 1.8)
            return Step.running(ctx.drive(0.03, 1.2 * self.veer))
        if ctx.now >= self.next_turn:
            self.veer = self.rng.choice((-1.0, 1.0))
            self.turning_until = ctx.now + self.rng.uniform(0.6, 2.0)
            self.next_turn = ctx.now + self.rng.uniform(4.0, 9.0)
        if ctx.now < self.turning_until:
            return Step.running(ctx.drive(0.08, 1.0 * self.veer))
        return Step.running(ctx.drive(self.speed))


# -- report ------------------------------------------------------------------------------


class ReportArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The arguments of ``patrol-report``."""

    after: str | tuple[str, ...] = ""
    """The tasks that must be known done first: a list of task names, or one string of
    them separated by commas."""
    report_x: float = 3.0
    """Where it heads for, x (m): the report area's middle."""
    report_y: float = 3.4
    """Where it heads for, y (m)."""
    report_zone: str = "report-area"
    """The report area as the robot's zone sensor names it."""
    speed: float = 0.2
    """Forward speed (m/s)."""

    @property
    def tasks(self) -> tuple[str, ...]:
        """``after``, one task name each."""
        names = self.after.split(",") if isinstance(self.after, str) else self.after
        return tuple(t for t in names if t)


@behavior("patrol-report")
class Report(BehaviorSet):
    """Once every task in ``after`` is known done: go to the report area (toward
    ``report_x``, ``report_y``; the zone sensor says when the robot is in
    ``report_zone``) and publish the report."""

    Args = ReportArgs
    args: ReportArgs
    blackboard = Patrol

    def __init__(self, name: str, task: str, args: ReportArgs | Mapping[str, Any]) -> None:
        super().__init__(name, task, typed_args(ReportArgs, args))
        self.after = self.args.tasks
        self.target = (self.args.report_x, self.args.report_y)
        self.zone = self.args.report_zone
        """The report area as the robot's zone sensor names it: inside it anywhere, the
        robot reports (its middle may be taken by a teammate standing there)."""
        self.speed = self.args.speed
        self.nav = Navigator()

    def applicable(self, ctx: Context[Patrol]) -> bool:
        board = ctx.board
        return not board.reported and all(t in board.done for t in self.after)

    def activate(self, ctx: Context[Patrol]) -> None:
        self.nav = Navigator()

    def step(self, ctx: Context[Patrol]) -> Step:
        pose = pose_of(ctx)
        if pose is None:
            return Step.running(Command.stop())
        board = ctx.board
        if self.zone in ctx.frame.zones or math.dist(pose[:2], self.target) < 0.2:
            done = ",".join(sorted(board.done))
            ctx.emit("report", {"done": done})
            board.reported = True
            return Step.done()
        return Step.running(self.nav.go(ctx, self.target, self.speed))
