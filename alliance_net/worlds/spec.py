"""The description of a mission's world, as a TOML file, decoded and validated.

Lengths are metres, angles degrees, masses kilograms, forces newtons, rates hertz. A
world names its arena, barriers (walls inside the arena, with openings), zones (free
names and kinds), objects, robots with their body types, the objectives whose progress
is the mission's ground truth, and any features a mission registered (a top-level table
each). Objective kinds and features are parts registered by kind
(:mod:`alliance_net.worlds.parts`): this module knows none of them by name.
:func:`load_world` reports every problem as a :class:`~alliance_net.errors.ConfigError`
naming the file, the field and what was expected.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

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
    center: Vec
    size: Vec
    """Width and height of the rectangle (axis-aligned)."""
    kind: Name = "area"
    """What the zone is, in the mission's words (free: the viewers colour zones by kind)."""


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
    while held it is carried high, clear of barriers, bodies and other objects."""
    pending: bool = False
    """Not in the world at the start: a feature of the world brings it in later
    (``position`` is unused)."""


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


class Physics(Strict, frozen=True, forbid_unknown_fields=True):
    step: Annotated[float, msgspec.Meta(gt=0.0, le=0.1)] = 0.02
    gravity: Positive = 9.81
    command_timeout: Positive = 0.5
    """Sim seconds without a command after which a robot stops in place."""
    idle_brake: NonNegative = 0.3
    """Rolling friction coefficient of a robot whose drive is off (no commands): it
    stops, and another robot can shove it."""
    clock_rate: Positive = 10.0
    state_rate: Positive = 10.0
    """World snapshots a sim second (what the view and the report draw the arena from)."""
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
    objectives: list[Any] = msgspec.field(default_factory=list)
    """Each an :class:`~alliance_net.worlds.parts.ObjectiveSpec` of a registered kind."""
    features: dict[str, list[Any]] = msgspec.field(default_factory=dict)
    """Feature name → its entries (each a registered feature's Struct); in a world file,
    a top-level table named by the feature (``[[hand_outs]]``, say)."""
    body_types: dict[str, BodyType] = msgspec.field(default_factory=dict)
    physics: Physics = msgspec.field(default_factory=Physics)
    radio: RadioSpec = msgspec.field(default_factory=RadioSpec)
    seed: int = 0

    def body_type(self, name: str) -> BodyType:
        return self.body_types.get(name) or BUILTIN_BODY_TYPES[name]

    def truth_keys(self) -> set[str]:
        """Every ground-truth key the world reports for its objectives."""
        return {f"{ob.name}.{k}" for ob in self.objectives for k in ob.keys}

    def parts(self) -> list[Any]:
        """Every objective, then every feature entry (in the file's order): what the
        world server runs, each made by its spec's ``part()``."""
        return [*self.objectives, *(e for entries in self.features.values() for e in entries)]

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


OLD_OBJECTIVE_FIELDS = frozenset(
    {"object", "direction", "distance", "max_heading_error", "objects", "zone", "event"}
    | {"cell", "fraction"}
)
"""The fields objectives shared when one struct held every kind: a world file of an earlier
version may give one its kind does not use, which is ignored (with a warning)."""


def _objective(raw: Any, at: str, source: str) -> Any:
    from alliance_net.worlds.parts import OBJECTIVES

    if not isinstance(raw, dict) or not isinstance(raw.get("kind"), str):
        raise ConfigError(source, f"{at}.kind", f"one of the objective kinds {sorted(OBJECTIVES)}")
    kind = raw["kind"]
    cls = OBJECTIVES.get(kind)
    if cls is None:
        raise ConfigError(
            source, f"{at}.kind", f"one of the objective kinds {sorted(OBJECTIVES)}, not {kind!r}"
        )
    own = {f.encode_name for f in msgspec.structs.fields(cls)}
    unused = sorted(k for k in raw if k not in own and k in OLD_OBJECTIVE_FIELDS)
    if unused:
        import warnings

        warnings.warn(
            f"{source}: {at}: {', '.join(unused)} mean nothing to a {kind} objective (ignored)",
            DeprecationWarning,
            stacklevel=4,
        )
    try:
        kept = {k: v for k, v in raw.items() if k not in unused}
        return msgspec.convert(kept, cls)
    except msgspec.ValidationError as exc:
        err = field_error(source, exc)
        inner = "" if err.field == "$" else f".{err.field}"
        raise ConfigError(source, f"{at}{inner}", err.expected) from None


def _feature(name: str, raw: Any, source: str) -> list[Any]:
    from alliance_net.worlds.parts import FEATURES

    cls = FEATURES[name]
    if not isinstance(raw, list):
        raise ConfigError(source, name, f"a list of {name} (an array of tables: [[{name}]])")
    out = []
    for i, entry in enumerate(raw):
        try:
            out.append(msgspec.convert(entry, cls))
        except msgspec.ValidationError as exc:
            err = field_error(source, exc)
            inner = "" if err.field == "$" else f".{err.field}"
            raise ConfigError(source, f"{name}[{i}]{inner}", err.expected) from None
    return out


def world_from_data(data: dict[str, Any], source: str) -> WorldSpec:
    from alliance_net.missions import import_world_parts
    from alliance_net.worlds.parts import FEATURES

    import_world_parts()
    data = dict(_upgrade(data))
    tables = dict(data.pop("features", None) or {})
    for name in list(data):
        if name in FEATURES:
            tables[name] = data.pop(name)
    raw_objectives = data.pop("objectives", [])
    if not isinstance(raw_objectives, list):
        raise ConfigError(source, "objectives", "a list of objectives ([[objectives]])")
    unknown = sorted(set(tables) - set(FEATURES))
    if unknown:
        raise ConfigError(
            source, unknown[0], f"one of the registered world features {sorted(FEATURES)}"
        )
    try:
        spec = msgspec.convert(data, WorldSpec)
    except msgspec.ValidationError as exc:
        err = field_error(source, exc)
        if err.expected.startswith("no such field") and FEATURES:
            err = ConfigError(
                source, err.field, f"{err.expected}; the registered features: {sorted(FEATURES)}"
            )
        raise err from None
    objectives = [_objective(o, f"objectives[{i}]", source) for i, o in enumerate(raw_objectives)]
    features = {name: _feature(name, raw, source) for name, raw in tables.items()}
    spec = msgspec.structs.replace(spec, objectives=objectives, features=features)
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
    parts = [(f"objectives[{i}]", ob) for i, ob in enumerate(w.objectives)]
    parts += [(f"{n}[{i}]", e) for n, es in w.features.items() for i, e in enumerate(es)]
    for at, part in parts:
        part.check(w, lambda field, expected, at=at: fail(f"{at}.{field}", expected))
    for i, o in enumerate(w.objects):
        if o.pending and not any(part.brings(o) for _at, part in parts):
            fail(f"objects[{i}].pending", "an object some feature of the world brings in")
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
