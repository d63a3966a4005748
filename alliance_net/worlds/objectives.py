"""The objective kinds every world may name, each its fields and its part.

- ``displace``: move one object a distance along a direction, keeping its heading;
- ``deliver``: bring objects (a kind, or a name prefix) into a zone, and leave them there;
- ``coverage``: the robots visit a fraction of a zone's cells;
- ``travel``: the robots drive a distance, in all, inside a zone;
- ``report``: a robot standing in a zone broadcasts a mission event of a kind (the world
  hears it as a referee would, whatever the transport faults do to the robots' radio).

Each reports ``progress``, from 0 to 1, and it is 1 exactly when the objective is met: a
reader (a progress bar, the report) can take 100 % for "done" and anything less for not
yet. A mission's own kinds register the same way (:mod:`alliance_net.worlds.parts`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, ClassVar

import msgspec

from alliance_net.worlds.parts import ObjectivePart, ObjectiveSpec, WorldView, objective
from alliance_net.worlds.spec import NonNegative, Positive, Vec, WorldSpec

Fail = Callable[[str, str], None]


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _zone_names(world: WorldSpec) -> list[str]:
    return sorted(z.name for z in world.zones)


def _matches(kind_or_prefix: str, name: str, kind: str) -> bool:
    return kind == kind_or_prefix or name.startswith(kind_or_prefix)


ALMOST = 0.99
"""The most progress an objective that is not met reports (one whose measure has reached
its target while another condition fails: an object moved far enough, but turned too far)."""


def progress(fraction: float, met: bool) -> float:
    """A fraction of the way, bounded to 0..1, and 1 exactly when the objective is met."""
    if met:
        return 1.0
    return min(ALMOST, max(0.0, fraction))


@objective("displace")
class Displace(ObjectiveSpec, frozen=True, forbid_unknown_fields=True, kw_only=True):
    object: str = ""
    direction: Vec = (1.0, 0.0)
    distance: NonNegative = 0.0
    """How far along ``direction`` the object must go."""
    max_heading_error: NonNegative = 180.0
    """Degrees the object may have turned when it gets there."""
    keys: ClassVar[tuple[str, ...]] = ("displacement", "heading_error", "x", "y", "progress")
    units: ClassVar[dict[str, str]] = {
        "displacement": "m",
        "heading_error": "°",
        "x": "m",
        "y": "m",
        "progress": "%",
    }

    def check(self, world: WorldSpec, fail: Fail) -> None:
        names = sorted(o.name for o in world.objects)
        if self.object not in names:
            fail("object", f"the name of one of the objects {names}")
        if math.hypot(*self.direction) == 0:
            fail("direction", "a non-zero vector")

    def part(self) -> ObjectivePart:
        return _Displace(self)


class _Displace(ObjectivePart):
    def __init__(self, spec: Displace) -> None:
        self.spec = spec
        norm = math.hypot(*spec.direction)
        self.unit = (spec.direction[0] / norm, spec.direction[1] / norm)

    def truth(self, world: WorldView) -> tuple[dict[str, float], bool]:
        s = self.spec
        o = next(o for o in world.object_views() if o.spec.name == s.object)
        x, y = o.position
        disp = (x - o.start[0]) * self.unit[0] + (y - o.start[1]) * self.unit[1]
        err = math.degrees(_wrap(o.angle - o.start_angle))
        met = disp >= s.distance and abs(err) <= s.max_heading_error
        frac = disp / s.distance if s.distance > 0 else 1.0
        values = {
            "displacement": disp,
            "heading_error": err,
            "x": x,
            "y": y,
            "progress": progress(frac, met),
        }
        return values, met


@objective("deliver")
class Deliver(ObjectiveSpec, frozen=True, forbid_unknown_fields=True, kw_only=True):
    objects: str = ""
    """The object kind, or a name prefix."""
    zone: str = ""
    """Where to."""
    keys: ClassVar[tuple[str, ...]] = ("delivered", "total", "progress")

    def check(self, world: WorldSpec, fail: Fail) -> None:
        if self.zone not in _zone_names(world):
            fail("zone", f"one of the zones {_zone_names(world)}")
        if not any(_matches(self.objects, o.name, o.kind) for o in world.objects):
            fail("objects", "an object kind or name prefix that matches some object")

    def part(self) -> ObjectivePart:
        return _Deliver(self)


class _Deliver(ObjectivePart):
    """Every object of the kind (those not in the world yet count too) lies in the zone,
    held by nobody."""

    def __init__(self, spec: Deliver) -> None:
        self.spec = spec

    def truth(self, world: WorldView) -> tuple[dict[str, float], bool]:
        s = self.spec
        mine = [o for o in world.object_views() if _matches(s.objects, o.spec.name, o.spec.kind)]
        waiting = sum(1 for o in world.offstage if _matches(s.objects, o.name, o.kind))
        inside = sum(1 for o in mine if not o.holders and world.in_zone(o.position, s.zone))
        total = len(mine) + waiting
        values = {
            "delivered": float(inside),
            "total": float(total),
            "progress": progress(inside / total if total else 1.0, inside == total),
        }
        return values, inside == total


@objective("coverage")
class Coverage(ObjectiveSpec, frozen=True, forbid_unknown_fields=True, kw_only=True):
    zone: str = ""
    """Which zone (empty: the whole arena)."""
    cell: Positive = 0.5
    fraction: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 1.0
    """The share of the zone's cells the robots must visit."""
    keys: ClassVar[tuple[str, ...]] = ("covered", "progress")
    units: ClassVar[dict[str, str]] = {"covered": "%", "progress": "%"}

    def check(self, world: WorldSpec, fail: Fail) -> None:
        if self.zone and self.zone not in _zone_names(world):
            fail("zone", f"one of the zones {_zone_names(world)} (or empty for the arena)")

    def part(self) -> ObjectivePart:
        return _Coverage(self)


class _Coverage(ObjectivePart):
    def __init__(self, spec: Coverage) -> None:
        self.spec = spec
        self.visited: set[tuple[int, int]] = set()
        self.cells = 0

    def step(self, world: WorldView) -> None:
        s = self.spec
        for _robot, p in world.robot_positions():
            if s.zone and not world.in_zone(p, s.zone):
                continue
            self.visited.add((int(p[0] // s.cell), int(p[1] // s.cell)))

    def truth(self, world: WorldView) -> tuple[dict[str, float], bool]:
        s = self.spec
        if not self.cells:
            if s.zone:
                w, h = next(z.size for z in world.spec.zones if z.name == s.zone)
            else:
                w, h = world.spec.arena.width, world.spec.arena.height
            self.cells = max(1, math.ceil(w / s.cell)) * max(1, math.ceil(h / s.cell))
        frac = min(1.0, len(self.visited) / self.cells)
        met = frac >= s.fraction
        # progress towards the fraction asked for, not of the whole zone
        return {"covered": frac, "progress": progress(frac / s.fraction, met)}, met


@objective("travel")
class Travel(ObjectiveSpec, frozen=True, forbid_unknown_fields=True, kw_only=True):
    distance: NonNegative = 0.0
    """How far the robots must drive, in all, inside the zone (above 0)."""
    zone: str = ""
    """Which zone (empty: the whole arena)."""
    keys: ClassVar[tuple[str, ...]] = ("distance", "progress")
    units: ClassVar[dict[str, str]] = {"distance": "m", "progress": "%"}

    def check(self, world: WorldSpec, fail: Fail) -> None:
        if self.zone and self.zone not in _zone_names(world):
            fail("zone", f"one of the zones {_zone_names(world)} (or empty for the arena)")
        if self.distance <= 0:
            fail("distance", "a distance above 0 m")

    def part(self) -> ObjectivePart:
        return _Travel(self)


class _Travel(ObjectivePart):
    """Each robot's step counts when the zone holds both its ends (a body that just
    joined or came back starts afresh)."""

    def __init__(self, spec: Travel) -> None:
        self.spec = spec
        self.far = 0.0
        self.last: dict[str, tuple[float, float]] = {}

    def step(self, world: WorldView) -> None:
        zone = self.spec.zone
        now: dict[str, tuple[float, float]] = {}
        for robot, p in world.robot_positions():
            now[robot] = p
            last = self.last.get(robot)
            if last is None:
                continue
            if not zone or (world.in_zone(last, zone) and world.in_zone(p, zone)):
                self.far += math.dist(last, p)
        self.last = now

    def truth(self, world: WorldView) -> tuple[dict[str, float], bool]:
        far = self.far
        met = far >= self.spec.distance
        values = {"distance": far, "progress": progress(far / self.spec.distance, met)}
        return values, met


@objective("report")
class Report(ObjectiveSpec, frozen=True, forbid_unknown_fields=True, kw_only=True):
    zone: str = ""
    """Where the reporting robot must stand."""
    event: str = ""
    """The kind of the mission event that is the report."""
    keys: ClassVar[tuple[str, ...]] = ("reported", "progress")

    def check(self, world: WorldSpec, fail: Fail) -> None:
        if self.zone not in _zone_names(world):
            fail("zone", f"one of the zones {_zone_names(world)}")
        if not self.event:
            fail("event", "the kind of the mission event that reports")

    def part(self) -> ObjectivePart:
        return _Report(self)


class _Report(ObjectivePart):
    """Met by the first report heard from a robot standing in the zone."""

    hears_events = True

    def __init__(self, spec: Report) -> None:
        self.spec = spec
        self.reported: tuple[float, str] | None = None
        """(sim time, robot) of the report that met it."""

    def hear(self, world: WorldView, robot: str, kind: str, sim_time: float) -> str | None:
        if self.reported is not None or kind != self.spec.event:
            return None
        p = world.robot_position(robot)
        if p is None or not world.in_zone(p, self.spec.zone):
            return None
        self.reported = (sim_time, robot)
        return f"report {self.spec.name}"

    def truth(self, world: WorldView) -> tuple[dict[str, float], bool]:
        done = self.reported is not None
        return {"reported": float(done), "progress": float(done)}, done
