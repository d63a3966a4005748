"""The description of a mission's world, as a TOML file, decoded and validated.

Lengths are metres, angles degrees, masses kilograms, forces newtons, rates hertz. A
world names its arena, barriers (walls inside the arena, with openings), zones,
objects, robots with their body types, and the objectives whose progress is the
mission's ground truth. :func:`load_world` reports every problem as a
:class:`~alliance_net.errors.ConfigError` naming the file, the field and what was
expected.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec

from alliance_net.errors import ConfigError, field_error, load_toml
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES, BodyType

Positive = Annotated[float, msgspec.Meta(gt=0.0)]
NonNegative = Annotated[float, msgspec.Meta(ge=0.0)]
Name = Annotated[str, msgspec.Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")]
Vec = tuple[float, float]


class Strict(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    pass


class Arena(Strict, frozen=True, forbid_unknown_fields=True):
    width: Positive
    height: Positive
    wall: Positive = 0.05
    """Thickness of the outer walls."""


class Opening(Strict, frozen=True, forbid_unknown_fields=True):
    at: NonNegative
    """Distance of the opening's centre from the barrier's start."""
    width: Positive


class Barrier(Strict, frozen=True, forbid_unknown_fields=True):
    start: Vec
    end: Vec
    thickness: Positive = 0.05
    openings: list[Opening] = msgspec.field(default_factory=list)
    name: str = ""


class Zone(Strict, frozen=True, forbid_unknown_fields=True):
    name: Name
    kind: Literal["start", "goal", "entrance", "report", "bay", "dock", "area"]
    center: Vec
    size: Vec
    """Width and height of the rectangle (axis-aligned)."""


class WorldObject(Strict, frozen=True, forbid_unknown_fields=True):
    name: Name
    kind: Name
    """What the object is, in the mission's words (an objective may name its objects by
    kind); the physics goes by the fields below."""
    position: Vec
    size: Vec
    """Length (along its heading) and width."""
    heading: float = 0.0
    mass: Positive = 1.0
    friction: NonNegative = 0.5
    """Floor friction coefficient μ."""
    friction_points: Annotated[int, msgspec.Meta(ge=1, le=9)] = 1
    """Where the floor holds it: 1 at the centre; 3 at both ends and the centre (a long
    object then pivots about its far end when shoved at one end)."""
    graspable: bool = False
    static: bool = False
    handover: bool = False
    """Two grippers may hold it at once (a hand-over from one robot to another), and
    while held it is carried high, clear of barriers, bodies and other objects (a
    baton)."""
    pending: bool = False
    """Not in the world at the start: a dispenser hands it out (``position`` is unused)."""


class Dispenser(Strict, frozen=True, forbid_unknown_fields=True):
    """Someone at a zone (the human at the start of a relay) who hands the next pending
    object to a robot that asks: a robot standing in ``zone`` with its gripper open and
    empty broadcasts a mission event of kind ``event``, and ``delay`` sim seconds later,
    if it is still there, the object is put between its gripper's fingers. An object that
    lies dropped outside the zone and outside every deliver zone for ``return_after`` sim
    seconds is picked up and handed out again (0: never)."""

    zone: str
    objects: str
    """The object kind or name prefix handed out, in the order the objects are listed."""
    event: str = "ask"
    delay: NonNegative = 1.0
    return_after: NonNegative = 0.0


class RobotSpec(Strict, frozen=True, forbid_unknown_fields=True):
    id: Name
    body: Name
    """A body type: built in (``alliance_net/worlds/bodies.toml``) or in ``body_types``."""
    position: Vec
    heading: float = 0.0
    disabled_sensors: list[str] = msgspec.field(default_factory=list)
    """Sensors dead from the start, such as ``ir:side`` (all side IRs)."""
    spare: bool = False
    """Not placed at the start: a body the chaos controller can add later."""


class Objective(Strict, frozen=True, forbid_unknown_fields=True):
    kind: Literal["displace", "deliver", "coverage", "travel", "report"]
    """displace: move one object a distance along a direction, keeping its heading;
    deliver: bring objects into a zone; coverage: visit a fraction of a zone's cells;
    travel: the robots drive a distance, in all, inside a zone; report: a robot standing
    in a zone broadcasts a mission event of kind ``event`` (the world hears it as a
    referee would, whatever the transport faults do to the robots' radio)."""
    name: Name = "objective"
    required: bool = True
    """Whether the mission is complete only once this objective is met (false: a measure
    of progress only, drawn and recorded)."""
    object: str = ""
    """displace: the object."""
    direction: Vec = (1.0, 0.0)
    distance: NonNegative = 0.0
    """displace: how far along ``direction`` the object must go; travel: how far the
    robots must drive inside the zone."""
    max_heading_error: NonNegative = 180.0
    objects: str = ""
    """deliver: the object kind (``spill``, ``baton``) or a name prefix."""
    zone: str = ""
    """deliver: where to; coverage, travel: which zone (empty: the whole arena); report:
    where the reporting robot must stand."""
    event: str = ""
    """report: the kind of the mission event that is the report."""
    cell: Positive = 0.5
    fraction: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 1.0


class Physics(Strict, frozen=True, forbid_unknown_fields=True):
    step: Annotated[float, msgspec.Meta(gt=0.0, le=0.1)] = 0.02
    gravity: Positive = 9.81
    command_timeout: Positive = 0.5
    """Sim seconds without a command after which a robot stops in place."""
    idle_brake: NonNegative = 0.3
    """Rolling friction coefficient of a robot whose drive is off (no commands): it
    stops, and another robot can shove it."""
    clock_rate: Positive = 10.0
    state_rate: Positive = 5.0
    truth_rate: Positive = 2.0


class RadioSpec(Strict, frozen=True, forbid_unknown_fields=True):
    """How the robots' broadcasts carry in a lockstep world (the world is the radio)."""

    range: Positive | None = None
    """Metres: a broadcast reaches only teammates this near its sender (None: all)."""


class WorldSpec(Strict, frozen=True, forbid_unknown_fields=True):
    name: Name
    arena: Arena
    robots: list[RobotSpec]
    barriers: list[Barrier] = msgspec.field(default_factory=list)
    zones: list[Zone] = msgspec.field(default_factory=list)
    objects: list[WorldObject] = msgspec.field(default_factory=list)
    objectives: list[Objective] = msgspec.field(default_factory=list)
    dispensers: list[Dispenser] = msgspec.field(default_factory=list)
    body_types: dict[str, BodyType] = msgspec.field(default_factory=dict)
    physics: Physics = msgspec.field(default_factory=Physics)
    radio: RadioSpec = msgspec.field(default_factory=RadioSpec)
    seed: int = 0

    def body_type(self, name: str) -> BodyType:
        return self.body_types.get(name) or BUILTIN_BODY_TYPES[name]

    def truth_keys(self) -> set[str]:
        """Every ground-truth key the world reports for its objectives."""
        per_kind = {
            "displace": ("displacement", "heading_error", "x", "y", "progress"),
            "deliver": ("delivered", "total", "progress"),
            "coverage": ("progress",),
            "travel": ("distance", "progress"),
            "report": ("reported", "progress"),
        }
        return {f"{ob.name}.{k}" for ob in self.objectives for k in per_kind[ob.kind]}

    def robot(self, robot_id: str) -> RobotSpec:
        for r in self.robots:
            if r.id == robot_id:
                return r
        raise KeyError(robot_id)


LEGACY_OBJECTIVE_KINDS = {"push_box": "displace"}  # legacy spelling, still accepted
LEGACY_BODY_FIELDS = {"push_force": "drive_force"}  # legacy spelling, still accepted


def _upgrade(data: dict[str, Any]) -> dict[str, Any]:
    """World files written for earlier versions still load: old names, new meaning."""
    objectives = data.get("objectives")
    if isinstance(objectives, list):
        data = dict(data)
        data["objectives"] = [
            {**o, "kind": LEGACY_OBJECTIVE_KINDS.get(str(o["kind"]), o["kind"])}
            if isinstance(o, dict) and "kind" in o
            else o
            for o in objectives
        ]
    bodies = data.get("body_types")
    if isinstance(bodies, dict):
        data = dict(data)
        data["body_types"] = {
            name: {LEGACY_BODY_FIELDS.get(k, k): v for k, v in b.items()}
            if isinstance(b, dict)
            else b
            for name, b in bodies.items()
        }
    return data


def world_from_data(data: dict[str, Any], source: str) -> WorldSpec:
    data = _upgrade(data)
    try:
        spec = msgspec.convert(data, WorldSpec)
    except msgspec.ValidationError as exc:
        raise field_error(source, exc) from None
    _check(spec, source)
    return spec


def load_world(path: str | Path) -> WorldSpec:
    """Read a world file; errors name the file, the field and what was expected."""
    p = Path(path)
    data = load_toml(p, "world")
    return world_from_data(data, str(p))


def find_world(name_or_path: str) -> WorldSpec:
    """A path to a world file, or the name of a world an installed mission ships."""
    from alliance_net.missions import resolve

    return load_world(resolve(name_or_path, "world"))


def _check(w: WorldSpec, source: str) -> None:
    def fail(field: str, expected: str) -> None:
        raise ConfigError(source, field, expected)

    def inside(p: Vec) -> bool:
        return 0.0 <= p[0] <= w.arena.width and 0.0 <= p[1] <= w.arena.height

    seen: set[str] = set()
    for i, z in enumerate(w.zones):
        if z.name in seen:
            fail(f"zones[{i}].name", f"a unique name (duplicate {z.name!r})")
        seen.add(z.name)
        if z.size[0] <= 0 or z.size[1] <= 0:
            fail(f"zones[{i}].size", "a positive width and height")
    names: set[str] = set()
    for i, o in enumerate(w.objects):
        if o.name in names:
            fail(f"objects[{i}].name", f"a unique name (duplicate {o.name!r})")
        names.add(o.name)
        if o.pending and not o.graspable:
            fail(f"objects[{i}].graspable", "true for a pending object (a dispenser hands it)")
        if not inside(o.position):
            fail(
                f"objects[{i}].position",
                f"a point inside the {w.arena.width} x {w.arena.height} arena",
            )
        if o.size[0] <= 0 or o.size[1] <= 0:
            fail(f"objects[{i}].size", "a positive length and width")
    for i, b in enumerate(w.barriers):
        length = math.dist(b.start, b.end)
        if length <= 0:
            fail(f"barriers[{i}].end", "a point different from start")
        for j, op in enumerate(b.openings):
            if op.at + op.width / 2 > length or op.at - op.width / 2 < 0:
                fail(
                    f"barriers[{i}].openings[{j}]",
                    f"an opening within the barrier's {length:.2f} m",
                )
    for i, d in enumerate(w.dispensers):
        if d.zone not in seen:
            fail(f"dispensers[{i}].zone", f"one of the zones {sorted(seen)}")
        if not any(
            o.pending and (o.kind == d.objects or o.name.startswith(d.objects)) for o in w.objects
        ):
            fail(f"dispensers[{i}].objects", "an object kind or name prefix of pending objects")
    for i, o in enumerate(w.objects):
        if o.pending and not any(
            o.kind == d.objects or o.name.startswith(d.objects) for d in w.dispensers
        ):
            fail(f"objects[{i}].pending", "an object some dispenser hands out (see dispensers)")
    ids: set[str] = set()
    for name, bt in w.body_types.items():
        if name != bt.name:
            fail(f"body_types.{name}.name", f"the table's own key {name!r}")
    for i, r in enumerate(w.robots):
        if r.id in ids:
            fail(f"robots[{i}].id", f"a unique id (duplicate {r.id!r})")
        ids.add(r.id)
        if r.body not in w.body_types and r.body not in BUILTIN_BODY_TYPES:
            known = sorted(set(BUILTIN_BODY_TYPES) | set(w.body_types))
            fail(f"robots[{i}].body", f"one of the body types {known}, not {r.body!r}")
        if not inside(r.position):
            fail(
                f"robots[{i}].position",
                f"a point inside the {w.arena.width} x {w.arena.height} arena",
            )
        sensors = w.body_type(r.body).sensor_names()
        for j, s in enumerate(r.disabled_sensors):
            if not any(n == s or n.startswith(s + ":") for n in sensors):
                fail(
                    f"robots[{i}].disabled_sensors[{j}]", f"a sensor of {r.body} {sorted(sensors)}"
                )
    for i, ob in enumerate(w.objectives):
        at = f"objectives[{i}]"
        if ob.kind == "displace":
            if ob.object not in names:
                fail(f"{at}.object", f"the name of one of the objects {sorted(names)}")
            if math.hypot(*ob.direction) == 0:
                fail(f"{at}.direction", "a non-zero vector")
        if ob.kind == "deliver":
            if ob.zone not in seen:
                fail(f"{at}.zone", f"one of the zones {sorted(seen)}")
            if not any(o.kind == ob.objects or o.name.startswith(ob.objects) for o in w.objects):
                fail(f"{at}.objects", "an object kind or name prefix that matches some object")
        if ob.kind in ("coverage", "travel") and ob.zone and ob.zone not in seen:
            fail(f"{at}.zone", f"one of the zones {sorted(seen)} (or empty for the arena)")
        if ob.kind == "travel" and ob.distance <= 0:
            fail(f"{at}.distance", "a distance above 0 m")
        if ob.kind == "report":
            if ob.zone not in seen:
                fail(f"{at}.zone", f"one of the zones {sorted(seen)}")
            if not ob.event:
                fail(f"{at}.event", "the kind of the mission event that reports")
