"""A run's record as an MCAP file that Foxglove and the other MCAP tools open.

Every entry of the record goes in:

- each message on the channel of its key (topic ``/`` + the key), JSON-encoded, with a
  JSON schema per message type (``alliance.<Type>``) made from the message definitions;
  JSON has no infinity, so an IR ray that sees nothing (inf in the record) reads null, and
  the schema says so;
- a payload that does not decode as its key's type (a malformed message, or a key this
  version does not know) goes in unchanged on a channel of the same topic with the
  ``msgpack`` encoding and no schema, so nothing of the record is lost;
- each membership change (a liveliness token appearing or going) on
  ``/<prefix>/membership``.

Times: a message's publish time is the wall-clock time at which the recorder received it.
Its log time is its sim time (the message's own, ``sim_time`` or a trace's ``now``, else
that of the last world clock message before it) counted from the wall-clock time of the
record's first entry (``sim_epoch_ns`` in the file's ``alliance.run`` metadata), so that
the file is dated by the run's wall clock while a player's timeline, playback speed and
seeks follow sim time, as a ROS 2 bag recorded with ``use_sim_time`` does. The reason
(docs/export.md): a lockstep run goes through sim time many times faster than wall time,
and unevenly, and every other view of a run (report, figures, verdict, browser view)
speaks sim time. Messages are written in log time order.

Five topics are derived for Foxglove's 3D panel, all ``foxglove.*`` protobuf messages in
the frame ``arena``, stamped with the log time of the world snapshot they come from, each
entity carrying its sim time in its metadata (``sim_time``):

- ``/foxglove/layout`` (``SceneUpdate``), once, at the record's first entry: the arena's
  outline, the walls, the zones with their names, the fixed objects. A seek finds it as
  the latest message on its topic, as a latched topic would be found;
- ``/foxglove/scene`` (``SceneUpdate``), per world snapshot: each body (a robot in the
  colour of its active behavior set, with its heading and a label; an object), and the
  part of each robot's trail since the last ``/foxglove/trails`` message. A body that
  leaves the world (seized, removed) is deleted (a ``SceneEntityDeletion`` by id) at the
  first snapshot without it;
- ``/foxglove/trails`` (``SceneUpdate``), every :data:`TRAIL_EVERY` snapshots and when a
  robot leaves: each robot's whole trail up to then, coloured by the set it had active
  there, and the deletion of a trail whose robot left (so the latest message is the whole
  picture);
- ``/foxglove/ir`` (``SceneUpdate``), per snapshot: each robot's IR rays from its latest
  sensor reading, red to what a ray sees, grey to its range when it sees nothing;
- ``/foxglove/tf`` (``FrameTransforms``), per snapshot: a frame per body under ``arena``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import msgspec
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from mcap.writer import CompressionType, Writer

from alliance_app.scene import WORLD_FILE, Scene, layout, load_scene
from alliance_net.messages import BodyState, Clock, MotivationTrace, SensorFrame, WorldState
from alliance_net.record import Record

PROFILE = "alliance"
"""The MCAP header's profile: the layout this module writes (see docs/export.md)."""
JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
TRAIL_EVERY = 25
"""World snapshots between two messages on ``/foxglove/trails`` (5 s of sim time at the
worlds' usual 5 snapshots a second)."""
TRAIL_STEP = 0.01
"""A trail gains a point when its robot has moved this far (metres) or changed its set."""

NON_FINITE = {"SensorFrame": ("ir",)}
"""Number arrays that may hold inf in the record (an IR ray that sees nothing): null in
the JSON, and so allowed by the schema."""

MEMBERSHIP_SCHEMA = {
    "$schema": JSON_SCHEMA_DIALECT,
    "title": "alliance.Membership",
    "type": "object",
    "properties": {
        "kind": {"type": "string", "enum": ["join", "leave"]},
        "key": {"type": "string"},
        "role": {"type": "string"},
        "id": {"type": "string"},
    },
    "required": ["kind", "key"],
}

OBJECT_COLOUR = "#c8a165"
FIXED_COLOUR = "#777777"
ZONE_COLOUR = "#cfe8cf"
ZONE_TEXT = "#5a7a5a"
RAY_HIT = "#d62728"
RAY_MISS = "#787878"


@dataclass
class Exported:
    messages: int = 0
    """Every message written, derived ones included."""
    channels: int = 0
    from_record: int = 0
    """Entries of the record written (messages and membership changes)."""
    undecoded: int = 0
    derived: int = 0


def _ns(seconds: float) -> int:
    return max(0, round(seconds * 1e9))


def json_schema(type_: Any) -> dict[str, Any]:
    """The JSON schema of a message type, as its messages are written: the type's own
    definition at the top (with the definitions it refers to beside it), null allowed
    where the record may hold inf (:data:`NON_FINITE`)."""
    s = msgspec.json.schema(type_)
    defs: dict[str, Any] = s.get("$defs", {})
    for struct, fields in NON_FINITE.items():
        for name in fields:
            prop = defs.get(struct, {}).get("properties", {}).get(name)
            if prop is not None and prop.get("items") == {"type": "number"}:
                prop["items"] = {
                    "type": ["number", "null"],
                    "description": "null: infinite (an IR ray that sees nothing)",
                }
    ref = s.get("$ref")
    root = defs.get(ref.rsplit("/", 1)[-1], {}) if isinstance(ref, str) else s
    out = {"$schema": JSON_SCHEMA_DIALECT, **root}
    if defs:
        out["$defs"] = defs
    return out


class _Channels:
    def __init__(self, writer: Writer) -> None:
        self.w = writer
        self.schemas: dict[str, int] = {}
        self.channels: dict[tuple[str, str], int] = {}

    def schema(self, name: str, encoding: str, data: Callable[[], bytes]) -> int:
        """The id of the schema ``name``; ``data`` is called only the first time."""
        if name not in self.schemas:
            self.schemas[name] = self.w.register_schema(name=name, encoding=encoding, data=data())
        return self.schemas[name]

    def channel(self, topic: str, encoding: str, schema_id: int) -> int:
        key = (topic, encoding)
        if key not in self.channels:
            self.channels[key] = self.w.register_channel(
                topic=topic, message_encoding=encoding, schema_id=schema_id
            )
        return self.channels[key]


Put = Callable[[int, float, float, bytes], None]
"""Write a message: (channel, sim time, wall time received, data)."""


def _sim_of(m: Any, clock: float) -> float:
    if isinstance(m, MotivationTrace):
        return float(m.trace.now)
    t = getattr(m, "sim_time", None)
    return float(t) if isinstance(t, int | float) else clock


def export(directory: str | Path, out: str | Path) -> Exported:
    """Write the record of the run in ``directory`` to the MCAP file ``out``."""
    d = Path(directory)
    rec = Record(d)
    scene = load_scene(d)
    result = Exported()
    entries = list(rec.decoded())
    epoch = _ns(entries[0][0].t) if entries else 0  # sim time 0: the first entry's wall time
    pending: list[tuple[int, int, int, int, bytes, int]] = []
    seq: dict[int, int] = {}

    def put(channel: int, sim: float, wall: float, data: bytes) -> None:
        seq[channel] = seq.get(channel, 0) + 1
        pending.append((epoch + _ns(sim), len(pending), channel, _ns(wall), data, seq[channel]))

    with open(out, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=f"alliance-net {_version()}")
        ch = _Channels(writer)
        fox = _Foxglove(scene, ch, put, epoch)
        if entries:
            fox.layout(entries[0][0].t)
        clock = 0.0
        membership_topic = f"/{rec.keys.prefix}/membership"
        for e, m in entries:
            if e.kind in ("join", "leave"):
                sid = ch.schema(
                    "alliance.Membership",
                    "jsonschema",
                    lambda: msgspec.json.encode(MEMBERSHIP_SCHEMA),
                )
                cid = ch.channel(membership_topic, "json", sid)
                try:
                    role, member = rec.keys.member_of(e.key)
                except ValueError:
                    role, member = "", ""
                body = {"kind": e.kind, "key": e.key, "role": role, "id": member}
                put(cid, clock, e.t, msgspec.json.encode(body))
                result.from_record += 1
                continue
            if e.kind != "msg":
                continue
            topic = "/" + e.key
            if m is None:
                cid = ch.channel(topic, "msgpack", 0)
                put(cid, clock, e.t, e.payload)
                result.undecoded += 1
                result.from_record += 1
                continue
            if isinstance(m, Clock) and m.sim_time >= clock:
                clock = m.sim_time
            type_ = rec.type_of(e.key)
            sid = ch.schema(
                f"alliance.{type(m).__name__}",
                "jsonschema",
                lambda: msgspec.json.encode(json_schema(type_)),  # noqa: B023 - called at once
            )
            cid = ch.channel(topic, "json", sid)
            put(cid, _sim_of(m, clock), e.t, msgspec.json.encode(m))
            result.from_record += 1
            if isinstance(m, SensorFrame):
                fox.sense(m)
            elif isinstance(m, WorldState):
                fox.snapshot(m, e.t)
        # in log time order (a message's own sim time may precede the last clock's), the
        # record's order among equal times
        pending.sort(key=lambda p: (p[0], p[1]))
        for log_time, _order, channel, publish_time, data, sequence in pending:
            writer.add_message(
                channel_id=channel,
                log_time=log_time,
                publish_time=publish_time,
                data=data,
                sequence=sequence,
            )
        result.messages = len(pending)
        result.derived = fox.count
        _describe(writer, d, epoch)
        writer.finish()  # type: ignore[no-untyped-call]
        result.channels = len(ch.channels)
    return result


def _version() -> str:
    try:
        return metadata.version("alliance-net")
    except metadata.PackageNotFoundError:
        return "unknown"


def _describe(writer: Writer, d: Path, epoch: int) -> None:
    """The run's identity and the file's times as an MCAP metadata record (``alliance.run``),
    and the run's world as an attachment."""
    info: dict[str, str] = {
        "sim_epoch_ns": str(epoch),
        "log_time": "sim_epoch_ns + sim time (sim_epoch_ns: the record's first entry)",
        "publish_time": "wall clock: when the recorder received the message",
    }
    meta = d / "fleet.json"
    if meta.exists():
        data = msgspec.json.decode(meta.read_bytes())
        if isinstance(data, dict):
            for k in ("mission", "scenario", "seed", "fleet", "prefix"):
                if data.get(k) is not None:
                    info[k] = str(data[k])
    writer.add_metadata(name="alliance.run", data=info)
    world = d / WORLD_FILE
    if world.exists():
        writer.add_attachment(
            create_time=epoch,
            log_time=epoch,
            name=WORLD_FILE,
            media_type="application/json",
            data=world.read_bytes(),
        )


def _quat(heading: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2))


def _color(hex_colour: str, a: float = 1.0) -> Color:
    h = hex_colour.lstrip("#")
    return Color(r=int(h[0:2], 16) / 255, g=int(h[2:4], 16) / 255, b=int(h[4:6], 16) / 255, a=a)


def _stamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _delete(stamp: Timestamp, ids: list[str]) -> list[SceneEntityDeletion]:
    """Deletions by id (a player applies them before the entities of the same update)."""
    return [
        SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.MatchingId, id=i)
        for i in ids
    ]


def _pose(x: float, y: float, z: float, heading: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=_quat(heading))


def _text(x: float, y: float, z: float, text: str, colour: str = "#000000") -> TextPrimitive:
    return TextPrimitive(
        pose=_pose(x, y, z),
        billboard=True,
        font_size=14.0,
        scale_invariant=True,
        color=_color(colour),
        text=text,
    )


def _trail_entity(
    robot_id: str, points: Any, stamp: Timestamp, meta: list[KeyValuePair]
) -> SceneEntity:
    """A robot's trail (or its newest part) as the scene entity ``<robot>/trail``."""
    return SceneEntity(
        timestamp=stamp,
        frame_id="arena",
        id=f"{robot_id}/trail",
        metadata=meta,
        lines=_Trail.line(points),
    )


@dataclass
class _Trail:
    points: list[tuple[float, float, str]] = field(default_factory=list)
    closed: int = 0
    """Points already sent on ``/foxglove/trails``."""

    def add(self, x: float, y: float, colour: str) -> None:
        if self.points:
            px, py, pc = self.points[-1]
            if pc == colour and math.hypot(x - px, y - py) < TRAIL_STEP:
                return
        self.points.append((x, y, colour))

    @staticmethod
    def line(points: list[tuple[float, float, str]]) -> list[LinePrimitive]:
        if len(points) < 2:
            return []
        return [
            LinePrimitive(
                type=LinePrimitiveLineType.LineStrip,
                thickness=2.0,
                scale_invariant=True,
                points=[Point3(x=x, y=y, z=0.02) for x, y, _ in points],
                colors=[_color(c) for _, _, c in points],
            )
        ]


class _Foxglove:
    """The derived 3D topics, fed with the record's sensor frames and world snapshots."""

    def __init__(self, scene: Scene, ch: _Channels, put: Put, epoch: int) -> None:
        self.scene = scene
        self.ch = ch
        self.put = put
        self.epoch = epoch
        self.count = 0
        self.rays: dict[str, list[tuple[float, float, float, float]]] = {}
        self.ir: dict[str, tuple[float, ...]] = {}
        self.trails: dict[str, _Trail] = {}
        self.present: set[str] = set()
        self.snapshots = 0
        self.last_sim: float | None = None
        self.colours: dict[str | None, str] = {}
        self.topics: dict[str, int] = {}

    def _send(
        self, topic: str, sim: float, wall: float, message: SceneUpdate | FrameTransforms
    ) -> None:
        cid = self.topics.get(topic)
        if cid is None:
            s = type(message).get_schema()
            sid = self.ch.schema(s.name, s.encoding, lambda: s.data)
            cid = self.topics[topic] = self.ch.channel(topic, s.encoding, sid)
        self.put(cid, sim, wall, message.encode())
        self.count += 1

    def _colour_of_set(self, behavior_set: str | None) -> str:
        if behavior_set not in self.colours:
            self.colours[behavior_set] = self.scene.colour_of_set(behavior_set)
        return self.colours[behavior_set]

    def layout(self, wall: float) -> None:
        """The static layout, once."""
        world = self.scene.world
        if world is None:
            return
        lay = layout(world)
        stamp = _stamp(self.epoch)
        entities = []
        black = _color("#000000")
        walls = [
            LinePrimitive(
                type=LinePrimitiveLineType.LineList,
                thickness=w["thickness"],
                points=[
                    Point3(x=w["from"][0], y=w["from"][1], z=0.01),
                    Point3(x=w["to"][0], y=w["to"][1], z=0.01),
                ],
                color=black,
            )
            for w in lay["walls"]
        ]
        aw, ah = lay["arena"]["width"], lay["arena"]["height"]
        walls.append(
            LinePrimitive(
                type=LinePrimitiveLineType.LineLoop,
                thickness=max(0.02, world.arena.wall),
                points=[Point3(x=x, y=y, z=0.01) for x, y in ((0, 0), (aw, 0), (aw, ah), (0, ah))],
                color=black,
            )
        )
        entities.append(SceneEntity(timestamp=stamp, frame_id="arena", id="walls", lines=walls))
        for z in lay["zones"]:
            (cx, cy), (w, h) = z["center"], z["size"]
            entities.append(
                SceneEntity(
                    timestamp=stamp,
                    frame_id="arena",
                    id=f"zone/{z['name']}",
                    metadata=[KeyValuePair(key="kind", value=z["kind"])],
                    cubes=[
                        CubePrimitive(
                            pose=_pose(cx, cy, 0.0),
                            size=Vector3(x=w, y=h, z=0.005),
                            color=_color(ZONE_COLOUR, 0.6),
                        )
                    ],
                    texts=[_text(cx, cy + h / 2 - 0.1, 0.05, z["name"], ZONE_TEXT)],
                )
            )
        for o in world.objects:
            if not o.static:
                continue
            entities.append(
                SceneEntity(
                    timestamp=stamp,
                    frame_id="arena",
                    id=f"fixed/{o.name}",
                    cubes=[
                        CubePrimitive(
                            pose=_pose(*o.position, 0.1, math.radians(o.heading)),
                            size=Vector3(x=o.size[0], y=o.size[1], z=0.2),
                            color=_color(FIXED_COLOUR),
                        )
                    ],
                )
            )
        self._send("/foxglove/layout", 0.0, wall, SceneUpdate(entities=entities))

    def sense(self, m: SensorFrame) -> None:
        self.ir[m.robot] = m.ir

    def _rays_of(self, kind: str) -> list[tuple[float, float, float, float]]:
        """A body type's IR rays: (angle rad, offset x, offset y, range)."""
        if kind not in self.rays:
            world = self.scene.world
            try:
                ir = world.body_type(kind).sensors.ir if world is not None else ()
            except KeyError:
                ir = ()
            self.rays[kind] = [(math.radians(r.angle), *r.offset, r.range) for r in ir]
        return self.rays[kind]

    def snapshot(self, m: WorldState, wall: float) -> None:
        """One world snapshot: the scene, the IR rays, the transforms, and now and then
        the trails."""
        if self.last_sim is not None and m.sim_time < self.last_sim:
            return  # a late copy (as the scene skips it)
        self.last_sim = sim = m.sim_time
        self.snapshots += 1
        stamp = _stamp(self.epoch + _ns(sim))
        meta = [KeyValuePair(key="sim_time", value=f"{sim:.3f}")]
        ids = {b.id for b in m.bodies}
        gone = sorted(self.present - ids)
        self.present = ids
        sent = []  # the gone robots whose trails are on the trails topic: deleted at once
        for g in gone:
            trail = self.trails.pop(g, None)
            if trail is not None and trail.closed > 0:
                sent.append(g)

        entities, rays, transforms = [], [], []
        for b in m.bodies:
            robot = self.scene.is_robot(b)
            entities.append(self._body(b, robot, sim, stamp, meta))
            transforms.append(
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id="arena",
                    child_frame_id=b.id,
                    translation=Vector3(x=b.x, y=b.y, z=0.0),
                    rotation=_quat(b.heading),
                )
            )
            if not robot:
                continue
            trail = self.trails.setdefault(b.id, _Trail())
            trail.add(b.x, b.y, self._colour_of_set(self.scene.active_at(b.id, sim)))
            rays.append(self._ray_entity(b, stamp, meta))
        if self.snapshots % TRAIL_EVERY == 0 or sent:
            self._trails(sim, wall, stamp, meta, [f"{g}/trail" for g in sent])
        for robot_id, trail in self.trails.items():
            recent = trail.points[max(0, trail.closed - 1) :]
            entities.append(_trail_entity(robot_id, recent, stamp, meta))
        self._send(
            "/foxglove/scene",
            sim,
            wall,
            SceneUpdate(
                deletions=_delete(stamp, [i for g in gone for i in (g, f"{g}/trail")]),
                entities=entities,
            ),
        )
        self._send(
            "/foxglove/ir",
            sim,
            wall,
            SceneUpdate(deletions=_delete(stamp, [f"{g}/ir" for g in gone]), entities=rays),
        )
        self._send("/foxglove/tf", sim, wall, FrameTransforms(transforms=transforms))

    def _trails(
        self,
        sim: float,
        wall: float,
        stamp: Timestamp,
        meta: list[KeyValuePair],
        deleted: list[str],
    ) -> None:
        """Every robot's whole trail (each replaces its predecessor by id), and the
        deletion of those of robots gone since the last time."""
        entities = []
        for robot_id, trail in self.trails.items():
            trail.closed = len(trail.points)
            entities.append(_trail_entity(robot_id, trail.points, stamp, meta))
        self._send(
            "/foxglove/trails",
            sim,
            wall,
            SceneUpdate(deletions=_delete(stamp, deleted), entities=entities),
        )

    def _body(
        self, b: BodyState, robot: bool, sim: float, stamp: Timestamp, meta: list[KeyValuePair]
    ) -> SceneEntity:
        length, width = self.scene.size_of(b)
        if not robot:
            return SceneEntity(
                timestamp=stamp,
                frame_id="arena",
                id=b.id,
                metadata=[*meta, KeyValuePair(key="kind", value=b.kind)],
                cubes=[
                    CubePrimitive(
                        pose=_pose(b.x, b.y, 0.1, b.heading),
                        size=Vector3(x=length, y=width, z=0.2),
                        color=_color(OBJECT_COLOUR),
                    )
                ],
            )
        active = self.scene.active_at(b.id, sim)
        return SceneEntity(
            timestamp=stamp,
            frame_id="arena",
            id=b.id,
            metadata=[
                *meta,
                KeyValuePair(key="kind", value=b.kind),
                KeyValuePair(key="behavior_set", value=active or ""),
            ],
            cubes=[
                CubePrimitive(
                    pose=_pose(b.x, b.y, 0.1, b.heading),
                    size=Vector3(x=length, y=width, z=0.2),
                    color=_color(self._colour_of_set(active)),
                )
            ],
            arrows=[
                ArrowPrimitive(
                    pose=_pose(b.x, b.y, 0.22, b.heading),
                    shaft_length=length * 0.45,
                    shaft_diameter=0.02,
                    head_length=0.07,
                    head_diameter=0.06,
                    color=_color("#000000"),
                )
            ],
            texts=[_text(b.x, b.y, 0.45, f"{b.id}: {active or '-'}")],
        )

    def _ray_entity(self, b: BodyState, stamp: Timestamp, meta: list[KeyValuePair]) -> SceneEntity:
        c, s = math.cos(b.heading), math.sin(b.heading)
        points, colours = [], []
        for (angle, ox, oy, reach), reading in zip(
            self._rays_of(b.kind), self.ir.get(b.id, ()), strict=False
        ):
            sx, sy = b.x + c * ox - s * oy, b.y + s * ox + c * oy
            hit = math.isfinite(reading)
            length = reading if hit else reach
            ex = sx + math.cos(b.heading + angle) * length
            ey = sy + math.sin(b.heading + angle) * length
            colour = _color(RAY_HIT) if hit else _color(RAY_MISS, 0.5)
            points += [Point3(x=sx, y=sy, z=0.15), Point3(x=ex, y=ey, z=0.15)]
            colours += [colour, colour]
        lines = (
            [
                LinePrimitive(
                    type=LinePrimitiveLineType.LineList,
                    thickness=1.5,
                    scale_invariant=True,
                    points=points,
                    colors=colours,
                )
            ]
            if points
            else []
        )
        return SceneEntity(
            timestamp=stamp, frame_id="arena", id=f"{b.id}/ir", metadata=meta, lines=lines
        )


def read_back(path: str | Path) -> dict[str, list[tuple[int, int, str, bytes]]]:
    """Every message of an MCAP file by topic, in the order the recorder received them
    (publish time, then each channel's sequence): (log time ns, publish time ns, message
    encoding, data)."""
    from mcap.reader import make_reader

    got: dict[str, list[tuple[int, int, int, str, bytes]]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append(
                (
                    message.publish_time,
                    message.sequence,
                    message.log_time,
                    channel.message_encoding,
                    message.data,
                )
            )
    return {
        topic: [(log, pub, enc, data) for pub, _seq, log, enc, data in sorted(items)]
        for topic, items in got.items()
    }


def expected_payloads(directory: str | Path) -> dict[str, list[tuple[float, Any]]]:
    """What :func:`export` must have written for the record's own entries, by topic, each
    with the wall time the recorder received it: the decoded message (its JSON must decode
    back to an equal one), raw bytes for the undecodable, ``("membership", kind, key)``
    for a membership change."""
    rec = Record(directory)
    out: dict[str, list[tuple[float, Any]]] = {}
    membership_topic = f"/{rec.keys.prefix}/membership"
    for e, m in rec.decoded():
        if e.kind in ("join", "leave"):
            out.setdefault(membership_topic, []).append((e.t, ("membership", e.kind, e.key)))
        elif e.kind == "msg":
            item: Any = e.payload if m is None else m
            out.setdefault("/" + e.key, []).append((e.t, item))
    return out
