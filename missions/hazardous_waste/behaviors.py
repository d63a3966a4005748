"""Behavior sets of the hazardous waste cleanup mission (Parker 1998, section IV).

Every robot starts at the room's entrance knowing only, qualitatively, where things are:
the spills lie in the left and right halves of the front third of the room, the goal site
at the back centre. ``find-locations`` measures the room (by following its walls with the
side IRs, ``methodical``, or by wandering west, north, east and south for a fixed time,
``wander``), computes the three places from the extremes of the robot's positions, and
broadcasts them in a ``locations`` event. ``move-spill(left)`` and ``move-spill(right)``
carry one spill object per activation from its site to the goal: go to the site, sweep it
with the front IRs, home on an object, grasp it (obstacle avoidance off), carry it, set it
down and back away; ``delivered`` tells the team. A sweep that finds nothing says
``site-empty``. ``report-progress`` goes to the entrance and sends a ``report`` event; the
team as a whole owes one every ``report_interval`` sim seconds.

The sensory feedback of each set, and the reading this mission takes of it:

- find-locations: the locations are not known yet.
- move-spill(site): the locations are known, the site is not believed empty (a sweep
  that found nothing, the robot's own or a teammate's, is believed for ``recheck`` s), and
  the robot does not hold an object of the other site. A teammate's ``delivered`` for the
  site is one instance of the task done: the feedback drops for that tick, so that a new
  need cycle starts (docs/model.md R1: a mover's claim is aged per object, not per spill),
  and the learner sees the teammate's trial end.
- report-progress: no report, the robot's own or a teammate's, for ``report_lead`` s.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Mapping
from typing import Any, Literal

import msgspec

from robot_agent.behavior import (
    BehaviorSet,
    Blackboard,
    Command,
    Competence,
    Context,
    Step,
    behavior,
    competence,
    typed_args,
)
from robot_agent.navigation import Extent, Navigator, turn_to
from robot_agent.navigation import pose_of as _pose
from robot_agent.navigation import wrap as _wrap

SITES = ("left", "right")
CLEARANCE = 0.3
"""How far the robot's centre stays from a wall it follows or reaches (m): added to the
extremes of its positions to estimate the room."""
GRIP_REACH = 0.235
"""From the robot's centre to the centre of an object in its gripper (m, an R-2)."""
CARRY_SILENCE = 10.0
"""Sim seconds without a word from a teammate that was carrying an object after which the
object counts as dropped where the teammate was last heard."""
CARRY_EVERY = 1.0
"""Sim seconds between two ``carrying`` events of a robot on its way to the goal."""
LOOK_AROUND = 0.9
"""How far from where a teammate dropped an object a robot takes what it sees for it (m):
the teammate may have gone on for a second after its last word, or the object been
shoved."""
SCAN_TIME = 8.0
"""Sim seconds a robot turns in place where an object was dropped, looking for it."""
TURN_TIMEOUT = 6.0
"""Sim seconds a turn in place may take before the robot sets off as it is (wedged)."""
LARGE = 0.2
"""Two IR hits further apart than this (m) are on something larger than a spill object."""
TRACK = 0.15
"""How far (m) a sighting may lie from the object being approached and still be taken
for it: an object's width and the IRs' noise. Further, it is another object or another
part of something large (the two front corners of a teammate), and following it would
turn the robot to and fro between the two."""
LANE_TIME = 20.0
"""Sim seconds a sweep may spend on its way to one point of its lanes before it goes on to
the next: a point that a teammate stands on (the reporter waiting at the entrance, beside
a spill) or that a pile blocks cannot be reached."""
PRESSED = 1.5
"""Sim seconds an approach may push something that spans the robot's front (both sides'
forward IRs see it within ``SPANS``), the break-beam unbroken, before the robot gives it
up: a spill object centred on the gripper breaks the beam as it meets the front, so what
spans the front that long is larger (a teammate, a crate). An object met off-centre is
seen on one side only, and the approach goes on (homing turns the robot onto it)."""
REJECT_TIME = 40.0
"""Sim seconds a point given up on during an approach is not approached again. What is
given up on is mostly larger than a spill object (a teammate passing, a crate), and the
sweep moves on meanwhile; but an object can be given up on too (met askew, found beside
the robot), and it must be tried again before the sweep is over, or the site would be
left with it."""
SPANS = 0.1
"""Both sides' forward IRs nearer than this (m): something spans the robot's front."""
DROP_BOX = (0.55, 0.3)
"""An object is set down once it is within these distances (x, y) of the goal's centre
as the robot computed it: the middle of the goal site, where objects set down earlier do
not stand in the way of the next."""


# -- arguments (a mission file's ``args``: the type's defaults.args < robot_args < a set's own)


class SiteArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The blackboard's arguments (``ctx.args``)."""

    recheck: float = 150.0
    """Sim seconds a sweep that found a site empty (the robot's own or a teammate's) is
    believed: move-spill for that site is not applicable meanwhile."""


class FindLocationsArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The arguments of both ways of finding the locations."""

    speed: float = 0.2
    """Forward speed (m/s)."""
    max_time: float = 240.0
    """Sim seconds after which the set fails (the room not measured)."""


class FindLocationsMethodicalArgs(FindLocationsArgs, kw_only=True, frozen=True):
    gap: float = 0.15
    """How far from the wall its side IRs keep the robot (m)."""


class FindLocationsWanderArgs(FindLocationsArgs, kw_only=True, frozen=True):
    leg: float = 25.0
    """Sim seconds each of the four directions is wandered."""


class MoveSpillArgs(msgspec.Struct, kw_only=True, frozen=True):
    site: Literal["left", "right"] = "left"
    """The spill this set moves."""
    speed: float = 0.2
    """Forward speed (m/s) on the way to the site and to the goal (a sweep goes slower)."""
    site_width: float = 1.2
    """The width (x) of the area swept at the site (m)."""
    site_depth: float = 1.0
    """The depth (y) of the area swept at the site (m)."""


class ReportProgressArgs(msgspec.Struct, kw_only=True, frozen=True):
    report_lead: float = 60.0
    """Sim seconds after the team's last report at which another falls due (the set is
    applicable)."""
    report_time: float = 4.0
    """Sim seconds the robot stands at the entrance before it sends its report."""
    speed: float = 0.2
    """Forward speed (m/s) on the way to the entrance."""
    report_interval: float | None = None
    """The interval (s) at which the team owes a report, as the mission file states it
    (mission.toml gives it in the type's defaults). No behavior reads it: ``report_lead``
    is what the set acts on, chosen so that a robot reaches the entrance within the
    interval; the scenarios' checks take their own ``interval``."""


class Bounds(Extent):
    """The extremes of a robot's positions while it measures the room."""

    def locations(self) -> dict[str, float]:
        """The spill sites and the goal, from the room the extremes imply (the room's
        sides parallel to the axes, the entrance in its front wall, y at its least), as
        a ``locations`` event carries them."""
        x0, y0 = self.lo[0] - CLEARANCE, self.lo[1] - CLEARANCE
        x1, y1 = self.hi[0] + CLEARANCE, self.hi[1] + CLEARANCE
        w, h = x1 - x0, y1 - y0
        return {
            "left_x": x0 + 0.25 * w,
            "left_y": y0 + 0.25 * h,
            "right_x": x0 + 0.75 * w,
            "right_y": y0 + 0.25 * h,
            "goal_x": x0 + 0.5 * w,
            "goal_y": y1 - 0.19 * h,
            "room_x0": x0,
            "room_y0": y0,
            "room_x1": x1,
            "room_y1": y1,
        }


def _fits_the_entrance(places: dict[str, float], home: tuple[float, float]) -> bool:
    """Whether a measured room can be the one the team is in: the robot started at its
    entrance, in the middle of the front wall, so its start lies in the front third of
    the room and in its middle third across (a room measured too small, by a robot that
    did not reach the walls, fails this)."""
    x0, y0, x1, y1 = (places[k] for k in ("room_x0", "room_y0", "room_x1", "room_y1"))
    w, h = x1 - x0, y1 - y0
    if w <= 0 or h <= 0:
        return False
    return 0.0 <= home[1] - y0 < h / 3 and x0 + w / 3 < home[0] < x1 - w / 3


class Site(Blackboard):
    """What a robot believes about the spills, the goal and the team's progress."""

    Args = SiteArgs

    def __init__(self) -> None:
        self.home: tuple[float, float] = (0.0, 0.0)
        """Where the robot started: the entrance, from which progress is reported."""
        self.places: dict[str, tuple[float, float]] = {}
        """left, right, goal: once found (own work or a teammate's ``locations``)."""
        self.room: tuple[float, float, float, float] | None = None
        self.found_by = ""
        self.empty_at: dict[str, float] = {}
        """When a sweep of each site last found nothing."""
        self.delivered: dict[str, int] = {s: 0 for s in SITES}
        self.delivery_tick: dict[str, int] = {}
        """The tick at which a teammate's delivery from a site was heard."""
        self.last_report = 0.0
        self.recheck = 150.0
        self.relocated = 0
        """How many times the robot forgot locations found wrong."""
        self.carried: dict[str, tuple[str, float, float, float]] = {}
        """Teammate → (site, x, y, sim time) of the object it was last heard carrying."""
        self.seen: dict[str, list[tuple[float, float]]] = {s: [] for s in SITES}
        """Where the robot itself saw objects of each site while it homed on another: gone
        to first by its next activation on that site (the last objects of a spill are
        often ones shoved off the rows a sweep follows)."""
        self.dropped: dict[str, list[tuple[float, float]]] = {s: [] for s in SITES}
        """Where teammates that fell silent while carrying an object of each site were
        last heard: the object lies there (a seized robot lets go of what it holds)."""

    def start(self, ctx: Context[Site]) -> None:
        pose = _pose(ctx)
        if pose is not None:
            self.home = (pose[0], pose[1])
        self.last_report = ctx.now
        self.recheck = typed_args(SiteArgs, ctx.args).recheck

    def known(self) -> bool:
        return "goal" in self.places

    def learn_places(self, data: dict[str, Any], by: str) -> None:
        """Believe the first well-formed ``locations`` report (own or a teammate's)."""
        if self.known():
            return
        try:
            places = {k: (float(data[k + "_x"]), float(data[k + "_y"])) for k in (*SITES, "goal")}
            room = tuple(float(data["room_" + k]) for k in ("x0", "y0", "x1", "y1"))
        except (KeyError, TypeError, ValueError):
            return  # a malformed report of places: not believed
        self.places = places
        self.room = (room[0], room[1], room[2], room[3])
        self.found_by = by

    def empty(self, site: str, now: float) -> bool:
        at = self.empty_at.get(site)
        return at is not None and now - at < self.recheck

    def update(self, ctx: Context[Site]) -> None:
        for t, robot, kind, data in ctx.events:
            site = str(data.get("site", ""))
            if kind == "locations":
                self.learn_places(data, robot)
            elif kind == "delivered" and site in SITES:
                self.delivered[site] += 1
                self.delivery_tick[site] = ctx.tick
                self.empty_at.pop(site, None)
            elif kind == "site-empty" and site in SITES:
                self.empty_at[site] = max(self.empty_at.get(site, -math.inf), t)
            elif kind == "report":
                self.last_report = max(self.last_report, t)
            elif kind == "carrying" and site in SITES:
                with contextlib.suppress(KeyError, TypeError, ValueError):
                    self.carried[robot] = (site, float(data["x"]), float(data["y"]), t)
            if kind == "delivered":
                self.carried.pop(robot, None)
        self._silent_carriers(ctx)
        self.check_places(ctx.now)

    def _silent_carriers(self, ctx: Context[Site]) -> None:
        """A teammate heard carrying an object that has since fell silent on its task
        dropped the object where it was last heard."""
        for robot, (site, x, y, t) in list(self.carried.items()):
            if ctx.now - t > CARRY_SILENCE and robot not in ctx.heard(
                f"move-spill-{site}", CARRY_SILENCE
            ):
                del self.carried[robot]
                self.dropped[site].append((x, y))

    def check_places(self, now: float) -> None:
        """Locations under which both spill sites were swept and found empty, with never an
        object delivered from either, are wrong (a finder that measured the room badly):
        forget them, so that find-locations is needed again and the next report of
        locations is believed."""
        if (
            self.known()
            and all(self.empty(site, now) for site in SITES)
            and self.total_delivered() == 0
        ):
            self.places = {}
            self.room = None
            self.found_by = ""
            self.empty_at.clear()
            self.relocated += 1

    def total_delivered(self) -> int:
        return sum(self.delivered.values())

    def report_of_places(self) -> dict[str, float]:
        if not self.known() or self.room is None:
            return {}
        out = {f"{k}_{a}": v for k, p in self.places.items() for a, v in zip("xy", p, strict=True)}
        out.update(zip(("room_x0", "room_y0", "room_x1", "room_y1"), self.room, strict=True))
        return out

    def remember(self) -> dict[str, Any] | None:
        return {
            "places": self.report_of_places(),
            "found_by": self.found_by,
            "empty_at": dict(self.empty_at),
            "delivered": dict(self.delivered),
            "last_report": self.last_report,
            "home": list(self.home),
        }

    def recall(self, memory: dict[str, Any], ctx: Context[Site]) -> None:
        places = memory.get("places")
        if isinstance(places, dict):
            self.learn_places(places, str(memory.get("found_by", "")))
        for k, v in (memory.get("empty_at") or {}).items():
            if k in SITES:
                self.empty_at[k] = float(v)
        for k, v in (memory.get("delivered") or {}).items():
            if k in SITES:
                self.delivered[k] = max(self.delivered[k], int(v))
        self.last_report = max(self.last_report, float(memory.get("last_report", 0.0)))
        home = memory.get("home")
        if isinstance(home, list) and len(home) == 2:
            self.home = (float(home[0]), float(home[1]))


@competence("avoid-obstacles-ahead")
class AvoidObstaclesAhead(Competence):
    """Turn away from anything close ahead, and back off when bumped in front, as
    avoid-obstacles does, with two differences for robots that turn in place often and
    work close to each other: it acts only on a command that drives forward (never on a
    turn in place, which it would undo with its own turn), and once it turns one way it
    keeps turning that way for ``hold`` s (a robot facing a teammate or a pile, near on
    both sides, would otherwise turn left and right on alternate ticks and stay where it
    is)."""

    def __init__(self, args: dict[str, Any]) -> None:
        super().__init__(args)
        self.near = float(args.get("near", 0.15))
        self.hold = float(args.get("hold", 1.0))
        self.until = -math.inf
        self.way = 1.0

    def adjust(self, ctx: Context[Any], command: Command) -> Command:
        if command.left + command.right <= 0.02:
            return command
        if any(ctx.frame.bump[:1]):
            return Command(-0.05, -0.1, command.gripper)
        left, right = ctx.ahead("left"), ctx.ahead("right")
        if ctx.now < self.until:
            return Command(-0.1 * self.way, 0.1 * self.way, command.gripper)
        if min(left, right) < self.near:
            self.way = -1.0 if left < right else 1.0  # away from the nearer side
            self.until = ctx.now + self.hold
            return Command(-0.1 * self.way, 0.1 * self.way, command.gripper)
        return command


# -- find-locations ------------------------------------------------------------------------


class FindLocations(BehaviorSet):
    Args = FindLocationsArgs
    args: FindLocationsArgs
    blackboard = Site

    def __init__(self, name: str, task: str, args: FindLocationsArgs | Mapping[str, Any]) -> None:
        super().__init__(name, task, typed_args(FindLocationsArgs, args))
        self.bounds = Bounds()
        self.began = 0.0

    def applicable(self, ctx: Context[Site]) -> bool:
        board = ctx.board
        return not board.known()

    def activate(self, ctx: Context[Site]) -> None:
        self.bounds = Bounds()
        self.began = ctx.now

    def _finish(self, ctx: Context[Site]) -> Step:
        board = ctx.board
        places = self.bounds.locations()
        if not _fits_the_entrance(places, board.home):
            return Step.failed()  # a room measured wrong: not reported to the team
        board.learn_places(places, ctx.robot)
        ctx.emit("locations", {**places, "by": self.name})
        return Step.done()

    def step(self, ctx: Context[Site]) -> Step:
        """Fail after ``max_time``; without a pose, stand still; else :meth:`measure`."""
        if ctx.now - self.began > self.args.max_time:
            return Step.failed()
        pose = _pose(ctx)
        if pose is None:
            return Step.running(Command.stop())
        return self.measure(ctx, pose)

    def measure(self, ctx: Context[Site], pose: tuple[float, float, float]) -> Step:
        """One tick of measuring the room, at ``pose``."""
        raise NotImplementedError


@behavior("find-locations-methodical")
class FindLocationsMethodical(FindLocations):
    """Drive to the front wall (behind the robot as it enters), then follow the walls with
    the wall on the left (side IRs) all round the room, back to where the wall was found,
    tracking the extremes of its positions."""

    Args = FindLocationsMethodicalArgs
    args: FindLocationsMethodicalArgs

    def __init__(
        self, name: str, task: str, args: FindLocationsMethodicalArgs | Mapping[str, Any]
    ) -> None:
        super().__init__(name, task, typed_args(FindLocationsMethodicalArgs, args))
        self.phase = "to-wall"
        self.found: tuple[float, float] | None = None
        self.travelled = 0.0
        self.turned = 0.0
        """The heading change since the wall was found (rad; a loop round the room with
        the wall on the left is a full turn clockwise, -2π)."""
        self.last: tuple[float, float, float] | None = None

    def activate(self, ctx: Context[Site]) -> None:
        super().activate(ctx)
        self.phase = "to-wall"
        self.found = None
        self.travelled = 0.0
        self.turned = 0.0
        self.last = None

    def measure(self, ctx: Context[Site], pose: tuple[float, float, float]) -> Step:
        x, y, h = pose
        ahead = min(ctx.ahead("left"), ctx.ahead("right"))
        if self.phase == "to-wall":
            cmd, there = turn_to(ctx, -math.pi / 2)
            if not there and self.last is None and ctx.now - self.began < TURN_TIMEOUT:
                return Step.running(cmd)
            self.last = (x, y, h)
            if ahead < 0.3 or any(ctx.frame.bump):
                self.phase = "follow"
                self.found = (x, y)
                return Step.running(Command.stop())
            return Step.running(ctx.drive(self.args.speed, _wrap(-math.pi / 2 - h)))
        self.bounds.see(x, y)
        if self.last is not None:
            self.travelled += math.dist(self.last[:2], (x, y))
            self.turned += _wrap(h - self.last[2])
        self.last = (x, y, h)
        if (
            self.found is not None
            and self.turned < -1.75 * math.pi
            and math.dist(self.found, (x, y)) < 0.4
        ):
            return self._finish(ctx)
        if ahead < 0.3:
            return Step.running(ctx.drive(0.0, -1.0))  # a corner: turn right, away from it
        front = ctx.ir.get("side:left:front", math.inf)
        rear = ctx.ir.get("side:left:rear", math.inf)
        if math.isinf(front) and math.isinf(rear):
            return Step.running(ctx.drive(0.12, 0.9))  # lost the wall: arc toward it
        side = min(front, rear)
        skew = (front - rear) if not (math.isinf(front) or math.isinf(rear)) else 0.0
        omega = 3.0 * (side - self.args.gap) + 4.0 * skew
        return Step.running(ctx.drive(self.args.speed, max(-1.2, min(1.2, omega))))


@behavior("find-locations-wander")
class FindLocationsWander(FindLocations):
    """Wander west, north, east and south, ``leg`` sim seconds each (obstacle avoidance
    on), tracking the extremes; needs no side IRs, and is less reliable."""

    Args = FindLocationsWanderArgs
    args: FindLocationsWanderArgs
    HEADINGS = (math.pi, math.pi / 2, 0.0, -math.pi / 2)

    def __init__(
        self, name: str, task: str, args: FindLocationsWanderArgs | Mapping[str, Any]
    ) -> None:
        super().__init__(name, task, typed_args(FindLocationsWanderArgs, args))
        self.index = 0
        self.leg_began: float | None = None
        self.turn_began: float | None = None
        self.veer = 0.0

    def activate(self, ctx: Context[Site]) -> None:
        super().activate(ctx)
        self.index = 0
        self.leg_began = None
        self.turn_began = None

    def measure(self, ctx: Context[Site], pose: tuple[float, float, float]) -> Step:
        self.bounds.see(pose[0], pose[1])
        heading = self.HEADINGS[self.index]
        if self.leg_began is None:
            cmd, there = turn_to(ctx, heading)
            if self.turn_began is None:
                self.turn_began = ctx.now
            if not there and ctx.now - self.turn_began < TURN_TIMEOUT:
                return Step.running(cmd)
            self.leg_began = ctx.now  # (a robot wedged in a corner sets off as it is)
            self.turn_began = None
            self.veer = 0.0
        if ctx.now - self.leg_began >= self.args.leg:
            self.index += 1
            self.leg_began = None
            if self.index == len(self.HEADINGS):
                return self._finish(ctx)
            return Step.running(Command.stop())
        left, right = ctx.ahead("left"), ctx.ahead("right")
        if min(left, right) < 0.3:
            # a wall, a crate, a spill or a teammate: arc round it, always to the same side
            # within a leg, and go on with the leg
            if self.veer == 0.0:
                self.veer = -1.0 if left < right else 1.0
            return Step.running(ctx.drive(0.1, 0.9 * self.veer))
        err = _wrap(heading - pose[2])
        return Step.running(ctx.drive(self.args.speed, max(-1.0, min(1.0, 2.0 * err))))


# -- move-spill ------------------------------------------------------------------------------


@behavior("move-spill")
class MoveSpill(BehaviorSet):
    """Carry one object of the spill at ``site`` (left/right) to the goal."""

    Args = MoveSpillArgs
    args: MoveSpillArgs
    blackboard = Site

    def __init__(self, name: str, task: str, args: MoveSpillArgs | Mapping[str, Any]) -> None:
        super().__init__(name, task, typed_args(MoveSpillArgs, args))
        self.site: str = self.args.site
        if self.site not in SITES:  # (a MoveSpillArgs built by hand is not checked)
            raise ValueError(f"move-spill: site must be one of {SITES}, not {self.site!r}")
        self.other = SITES[1 - SITES.index(self.site)]
        self.half = (self.args.site_width / 2, self.args.site_depth / 2)
        self.phase = "go"
        self.lanes: list[tuple[float, float]] | None = None
        """The sweep's lane points still to go to (None: not laid out yet)."""
        self.target: tuple[float, float] | None = None
        self.rejected: list[tuple[tuple[float, float], float]] = []
        """The points given up on during an approach, each with when (see REJECT_TIME)."""
        self.since = 0.0
        self.pressed_at: float | None = None
        """Since when the approach has been pressing something that spans the robot's front
        (None: it is not)."""
        self.lane_since = 0.0
        """Since when the sweep has been on its way to its current lane point."""
        self.nav = Navigator(close=0.8)
        self.sweeping = Navigator()
        """A sweep's own way between its lane points: round whatever stands in the way,
        however near the point (a lane point is a place, not an object; the objects are
        taken from the IRs before the robot moves on)."""
        self.looking: list[tuple[float, float]] = []
        self.recalled: list[tuple[float, float]] = []
        """Where this robot saw objects of this site before (``Site.seen``): gone to after
        the places of dropped objects and before the sweep."""
        self.scan_until: float | None = None
        self.last_carrying = -math.inf
        self.carrying = False
        """This set's robot holds an object of this site."""

    def applicable(self, ctx: Context[Site]) -> bool:
        board = ctx.board
        if ctx.frame.beam and ctx.frame.gripper == "closed":
            # holding an object: this set's (being grasped or carried) or the other site's
            return self.carrying or self.phase == "grasp"
        self.carrying = False
        if not board.known():
            return False
        if board.empty(self.site, ctx.now) and not board.dropped[self.site]:
            return False
        return board.delivery_tick.get(self.site) != ctx.tick

    def _enter(self, ctx: Context[Site], phase: str) -> None:
        self.phase = phase
        self.since = ctx.now
        self.pressed_at = None
        self.lane_since = ctx.now
        self.suppresses = ("avoid-obstacles-ahead",) if phase in ("approach", "grasp") else ()

    def activate(self, ctx: Context[Site]) -> None:
        board = ctx.board
        self.lanes = None  # laid out where the sweep begins
        self.looking = list(board.dropped[self.site])
        self.scan_until = None
        """Where a teammate dropped an object of this site: looked at first."""
        self.recalled = list(board.seen[self.site])
        self.rejected = []
        self.target = None
        self._enter(ctx, "carry" if self.carrying else "go")

    def deactivate(self, ctx: Context[Site], reason: str) -> None:
        self.suppresses = ()
        self.phase = "go"

    def _lay_lanes(self, ctx: Context[Site], at: tuple[float, float]) -> list[tuple[float, float]]:
        """The sweep's lane points: the site's rows, and one beyond it on the room's side,
        where objects that robots passing by have shoved end up. A robot that comes from the
        goal (after a delivery) is on that side: it begins with the row beyond and works
        toward the entrance; from the entrance, the other way. Each row is swept from the
        end nearer the robot, then to and fro."""
        board = ctx.board
        cx, cy = board.places[self.site]
        hx, hy = self.half
        rows = [cy - hy * 0.7, cy, cy + hy * 0.7, cy + hy * 1.4]
        if abs(at[1] - rows[-1]) < abs(at[1] - rows[0]):
            rows.reverse()
        ends = (cx - hx, cx + hx) if at[0] <= cx else (cx + hx, cx - hx)
        lanes: list[tuple[float, float]] = []
        for i, ry in enumerate(rows):
            xs = ends if i % 2 == 0 else ends[::-1]
            lanes += [(xs[0], ry), (xs[1], ry)]
        return lanes

    def rejects(self, p: tuple[float, float], now: float) -> bool:
        """Whether ``p`` is by a point given up on less than REJECT_TIME ago."""
        return any(math.dist(p, r) <= 0.25 and now - at < REJECT_TIME for r, at in self.rejected)

    def _plausible(self, ctx: Context[Site], p: tuple[float, float]) -> bool:
        """A spill object, not a wall, a crate far off or one just given up on."""
        board = ctx.board
        cx, cy = board.places[self.site]
        if any(math.dist(p, d) < LOOK_AROUND for d in self.looking):
            return not self.rejects(p, ctx.now)
        if abs(p[0] - cx) > self.half[0] + 0.15 or not (
            -self.half[1] - 0.15 < p[1] - cy < self.half[1] * 1.4 + 0.3
        ):
            return False
        if board.room is not None:
            x0, y0, x1, y1 = board.room
            if min(p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]) < 0.1:
                return False  # the wall itself (an object shoved against it is taken)
        return not self.rejects(p, ctx.now)

    def _spot(self, ctx: Context[Site]) -> tuple[float, float] | None:
        """The nearest plausible spill object the front or finger IRs see.

        Two rays that both see something, at points further apart than a spill object is
        wide, see something large (a wall, a crate, a teammate): not a spill object, and
        neither point is taken (the paper's "reject non-spill object")."""
        pose = _pose(ctx)
        if pose is None:
            return None
        x, y, h = pose
        hits: list[tuple[float, tuple[float, float]]] = []
        for ray in ctx.body.sensors.ir:
            if abs(ray.angle) > 30.0:
                continue
            d = ctx.ir.get(ray.name, math.inf)
            if not d < 0.45:
                continue
            ox = x + ray.offset[0] * math.cos(h) - ray.offset[1] * math.sin(h)
            oy = y + ray.offset[0] * math.sin(h) + ray.offset[1] * math.cos(h)
            a = h + math.radians(ray.angle)
            hits.append((d, (ox + (d + 0.05) * math.cos(a), oy + (d + 0.05) * math.sin(a))))
        if any(math.dist(p, q) > LARGE for (_, p), (_, q) in itertools.combinations(hits, 2)):
            return None
        best = min((hit for hit in hits if self._plausible(ctx, hit[1])), default=None)
        return None if best is None else best[1]

    def _at_fingers(self, ctx: Context[Site]) -> tuple[float, float] | None:
        """Where the object the finger IRs see lies (the nearer finger's hit, an object's
        half-width on), or None when they see nothing."""
        pose = _pose(ctx)
        if pose is None:
            return None
        x, y, h = pose
        best: tuple[float, float, float] | None = None
        for ray in ctx.body.sensors.ir:
            if not ray.name.startswith("finger:"):
                continue
            d = ctx.ir.get(ray.name, math.inf)
            if d < ray.range and (best is None or d < best[0]):
                best = (d, ray.offset[0], ray.offset[1])
        if best is None:
            return None
        d, ox, oy = best
        ahead = ox + d + 0.05
        return (
            x + ahead * math.cos(h) - oy * math.sin(h),
            y + ahead * math.sin(h) + oy * math.cos(h),
        )

    def _home(self, ctx: Context[Site], target: tuple[float, float]) -> Command:
        """Zero in on an object: face it (turning in place), then creep at it with the
        gripper's axis on it (the finger IRs, once they see it, say which way it lies)."""
        pose = _pose(ctx)
        if pose is None:
            return Command.stop()
        x, y, h = pose
        fl, fr = ctx.ir.get("finger:left", math.inf), ctx.ir.get("finger:right", math.inf)
        if fl < 0.2 or fr < 0.2:
            if abs(fl - fr) < 0.03 or (fl < 0.2 and fr < 0.2):
                return ctx.drive(0.05, 0.0)
            return ctx.drive(0.03, 0.5 if fl < fr else -0.5)
        err = _wrap(math.atan2(target[1] - y, target[0] - x) - h)
        if abs(err) > 0.2:
            return ctx.drive(0.0, math.copysign(0.8, err))
        return ctx.drive(0.06, 2.0 * err)

    def step(self, ctx: Context[Site]) -> Step:
        board = ctx.board
        pose = _pose(ctx)
        if pose is None:
            return Step.running(Command.stop())
        x, y, h = pose
        holding = ctx.frame.beam and ctx.frame.gripper == "closed"
        if self.phase == "go":
            cx, cy = board.places[self.site]
            spot = self._spot(ctx)
            if spot is not None:
                self.target = spot
                self._enter(ctx, "approach")
            elif self.looking:
                d = self.looking[0]
                if math.dist((x, y), d) >= 0.3:
                    return Step.running(self.nav.go(ctx, d, self.args.speed))
                if self.scan_until is None:
                    self.scan_until = ctx.now + SCAN_TIME  # look all round from there
                if ctx.now < self.scan_until:
                    return Step.running(ctx.drive(0.0, 0.8))
                self.scan_until = None  # nothing there (any more)
                self.looking.pop(0)
                if d in board.dropped[self.site]:
                    board.dropped[self.site].remove(d)
                if not self.looking and board.empty(self.site, ctx.now):
                    return Step.done()
                return Step.running(Command.stop())
            elif self.recalled:
                d = min(self.recalled, key=lambda p: math.dist(p, (x, y)))
                if math.dist((x, y), d) >= 0.3 and ctx.now - self.lane_since <= LANE_TIME:
                    return Step.running(self.nav.go(ctx, d, self.args.speed))
                self.recalled.remove(d)  # not seen on the way there (gone), or out of reach
                self.lane_since = ctx.now
                if d in board.seen[self.site]:
                    board.seen[self.site].remove(d)
                return Step.running(Command.stop())
            elif math.dist((x, y), (cx, cy)) < self.half[0] + 0.1:
                self._enter(ctx, "sweep")
            else:
                other = board.places[self.other]
                return Step.running(self.nav.go(ctx, (cx, cy), self.args.speed, (other,)))
        if self.phase == "sweep":
            spot = self._spot(ctx)  # (go found none)
            if self.lanes is None:
                self.lanes = self._lay_lanes(ctx, (x, y))
            if spot is not None:
                self.target = spot
                self._enter(ctx, "approach")
            else:
                while self.lanes and (
                    math.dist((x, y), self.lanes[0]) < 0.15 or ctx.now - self.lane_since > LANE_TIME
                ):
                    self.lanes.pop(0)  # reached, or out of reach
                    self.lane_since = ctx.now
                if not self.lanes:
                    board.seen[self.site].clear()
                    board.empty_at[self.site] = ctx.now
                    ctx.emit("site-empty", {"site": self.site})
                    return Step.done()
                return Step.running(self.sweeping.go(ctx, self.lanes[0], 0.12))
        if self.phase == "approach":
            if ctx.frame.beam:
                self._enter(ctx, "grasp")
                return Step.running(Command(gripper="close"))
            spot = self._spot(ctx)
            held = self._at_fingers(ctx)
            if held is not None:
                # what the finger IRs see is what the gripper is on: the surest sighting
                # there is (a target taken from afar can be off by more than TRACK, and the
                # robot then stood "beside" it with the object in front of its fingers)
                self.target = held
            elif spot is not None and self.target is not None:
                if math.dist(spot, self.target) < TRACK:
                    self.target = spot
                elif all(math.dist(spot, p) > TRACK for p in board.seen[self.site]):
                    board.seen[self.site].append(spot)  # another object: remembered
            spans = max(ctx.ahead("left"), ctx.ahead("right")) < SPANS
            if not (any(ctx.frame.bump[:1]) and spans):
                self.pressed_at = None
            elif self.pressed_at is None:
                self.pressed_at = ctx.now
            beside = (
                held is None and self.target is not None and math.dist((x, y), self.target) < 0.2
            )
            pushed = self.pressed_at is not None and ctx.now - self.pressed_at > PRESSED
            if self.target is None or beside or pushed or ctx.now - self.since > 15.0:
                # lost, beside the robot where the gripper cannot reach, pushed without
                # breaking the beam, or not got in time: given up on for REJECT_TIME
                if pushed and spot is not None:
                    self.rejected.append((spot, ctx.now))  # what it is pressed against now
                if self.target is not None:
                    self.rejected.append((self.target, ctx.now))
                    board.seen[self.site] = [
                        p for p in board.seen[self.site] if math.dist(p, self.target) > 0.4
                    ]  # (what was seen beside it may have been part of it)
                self._enter(ctx, "sweep")
                return Step.running(ctx.drive(-0.1, 0.0))
            return Step.running(self._home(ctx, self.target))
        if self.phase == "grasp":
            if holding:
                self.carrying = True
                for d in [d for d in board.dropped[self.site] if math.dist(d, (x, y)) < 0.6]:
                    board.dropped[self.site].remove(d)
                self.looking = [d for d in self.looking if math.dist(d, (x, y)) >= 0.6]
                grip = (x + GRIP_REACH * math.cos(h), y + GRIP_REACH * math.sin(h))
                board.seen[self.site] = [
                    p for p in board.seen[self.site] if math.dist(p, grip) > 0.2
                ]
                self.recalled = [p for p in self.recalled if math.dist(p, grip) > 0.2]
                self._enter(ctx, "carry")
            elif ctx.now - self.since > 1.0:
                self._enter(ctx, "sweep")
                return Step.running(Command(gripper="open"))
            else:
                return Step.running(Command(gripper="close"))
        if self.phase == "carry":
            if not holding:
                self.carrying = False
                self._enter(ctx, "go")  # dropped on the way
                return Step.running(Command(gripper="open"))
            if ctx.now - self.last_carrying >= CARRY_EVERY:
                # where it is with the object, for a teammate to find it if it stops here
                self.last_carrying = ctx.now
                ctx.emit("carrying", {"site": self.site, "x": round(x, 3), "y": round(y, 3)})
            gx, gy = board.places["goal"]
            grip = (x + GRIP_REACH * math.cos(h), y + GRIP_REACH * math.sin(h))
            if abs(grip[0] - gx) < DROP_BOX[0] and abs(grip[1] - gy) < DROP_BOX[1]:
                self._enter(ctx, "release")  # anywhere in the middle of the goal site
                return Step.running(Command(gripper="open"))
            # aim at a spot of its own along the goal's width, so that objects set down
            # earlier do not stand in front of the next
            lane = ((board.total_delivered() % 5) - 2) * 0.2
            aim = (gx + lane, gy - GRIP_REACH)
            return Step.running(self.nav.go(ctx, aim, self.args.speed, (board.places[self.other],)))
        if self.phase == "release":
            if ctx.frame.gripper == "closed":
                return Step.running(Command(gripper="open"))
            self.carrying = False
            self._enter(ctx, "back")
        if self.phase == "back":
            if ctx.now - self.since < 2.0:
                return Step.running(ctx.drive(-0.12, 0.0))
            board.delivered[self.site] += 1
            ctx.emit("delivered", {"site": self.site, "count": board.delivered[self.site]})
            return Step.done()
        return Step.running(Command.stop())


# -- report-progress -------------------------------------------------------------------------


@behavior("report-progress")
class ReportProgress(BehaviorSet):
    """Go to the entrance and report what the team has done."""

    Args = ReportProgressArgs
    args: ReportProgressArgs
    blackboard = Site

    def __init__(self, name: str, task: str, args: ReportProgressArgs | Mapping[str, Any]) -> None:
        super().__init__(name, task, typed_args(ReportProgressArgs, args))
        self.arrived: float | None = None
        self.nav = Navigator()

    def applicable(self, ctx: Context[Site]) -> bool:
        return ctx.now - ctx.board.last_report >= self.args.report_lead

    def activate(self, ctx: Context[Site]) -> None:
        self.arrived = None

    def step(self, ctx: Context[Site]) -> Step:
        board = ctx.board
        pose = _pose(ctx)
        if pose is None:
            return Step.running(Command.stop())
        if self.arrived is None:
            if math.dist((pose[0], pose[1]), board.home) < 0.25:
                self.arrived = ctx.now
            else:
                return Step.running(self.nav.go(ctx, board.home, self.args.speed))
        if ctx.now - self.arrived < self.args.report_time:
            return Step.running(Command.stop())
        board.last_report = ctx.now
        ctx.emit(
            "report",
            {
                "delivered": board.total_delivered(),
                "left": board.delivered["left"],
                "right": board.delivered["right"],
                "locations_known": board.known(),
                "found_by": board.found_by,
                "empty": ",".join(s for s in SITES if board.empty(s, ctx.now)),
            },
        )
        return Step.done()
