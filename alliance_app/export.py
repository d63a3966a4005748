"""A run's record as an MCAP file that Foxglove and the other MCAP tools open.

Every entry of the record goes in, in the record's order:

- each message on the channel of its key (topic ``/`` + the key), JSON-encoded, with a
  JSON schema per message type (``alliance.<Type>``) made from the message definitions
  (JSON has no infinity: an IR ray that sees nothing, inf in the record, reads null);
- a payload that does not decode as its key's type (a malformed message, or a key this
  version does not know) goes in unchanged on a channel of the same topic with the
  ``msgpack`` encoding and no schema, so nothing of the record is lost;
- each membership change (a liveliness token appearing or going) on
  ``/<prefix>/membership``.

A message's log time is its sim time: the message's own (``sim_time``, a trace's ``now``)
or, for one without, that of the last world clock message before it. Its publish time is
the wall time at which the recorder received it.

Two channels are derived for Foxglove's 3D panel, from the world's snapshots:
``/foxglove/scene`` (``foxglove.SceneUpdate``: walls, objects and robots, each robot
coloured by the task of its active set and labelled with it) and ``/foxglove/tf``
(``foxglove.FrameTransforms``: a frame per body under ``arena``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from mcap.writer import CompressionType, Writer

from alliance_app.colours import IDLE_COLOUR
from alliance_app.scene import Scene, layout, load_scene
from alliance_net.messages import Clock, MotivationTrace
from alliance_net.record import Record

MEMBERSHIP_SCHEMA = {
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


def _sim_of(m: Any, clock: float) -> float:
    if isinstance(m, MotivationTrace):
        return float(m.trace.now)
    t = getattr(m, "sim_time", None)
    return float(t) if isinstance(t, int | float) else clock


class _Channels:
    def __init__(self, writer: Writer) -> None:
        self.w = writer
        self.schemas: dict[str, int] = {}
        self.channels: dict[tuple[str, str], int] = {}

    def schema(self, name: str, encoding: str, data: bytes) -> int:
        if name not in self.schemas:
            self.schemas[name] = self.w.register_schema(name=name, encoding=encoding, data=data)
        return self.schemas[name]

    def channel(self, topic: str, encoding: str, schema_id: int) -> int:
        key = (topic, encoding)
        if key not in self.channels:
            self.channels[key] = self.w.register_channel(
                topic=topic, message_encoding=encoding, schema_id=schema_id
            )
        return self.channels[key]


def export(directory: str | Path, out: str | Path) -> Exported:
    """Write the record of the run in ``directory`` to the MCAP file ``out``."""
    d = Path(directory)
    rec = Record(d)
    result = Exported()
    with open(out, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="", library="alliance-net")
        ch = _Channels(writer)
        seq: dict[int, int] = {}

        def put(channel: int, sim: float, wall: float, data: bytes) -> None:
            seq[channel] = seq.get(channel, 0) + 1
            writer.add_message(
                channel_id=channel,
                log_time=_ns(sim),
                publish_time=_ns(wall),
                data=data,
                sequence=seq[channel],
            )
            result.messages += 1

        clock = 0.0
        membership_topic = f"/{rec.keys.prefix}/membership"
        for e, m in rec.decoded():
            if e.kind in ("join", "leave"):
                sid = ch.schema(
                    "alliance.Membership", "jsonschema", msgspec.json.encode(MEMBERSHIP_SCHEMA)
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
            name = f"alliance.{type(m).__name__}"
            type_ = rec.type_of(e.key)
            sid = ch.schema(name, "jsonschema", msgspec.json.encode(msgspec.json.schema(type_)))
            cid = ch.channel(topic, "json", sid)
            put(cid, _sim_of(m, clock), e.t, msgspec.json.encode(m))
            result.from_record += 1
        result.derived = _foxglove(load_scene(d), ch, put)
        writer.finish()  # type: ignore[no-untyped-call]
        result.channels = len(ch.channels)
    return result


def _quat(heading: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2))


def _color(hex_colour: str, a: float = 1.0) -> Color:
    h = hex_colour.lstrip("#")
    return Color(r=int(h[0:2], 16) / 255, g=int(h[2:4], 16) / 255, b=int(h[4:6], 16) / 255, a=a)


def _stamp(t: float) -> Timestamp:
    sec = math.floor(t)
    return Timestamp(sec=sec, nsec=round((t - sec) * 1e9))


def _foxglove(scene: Scene, ch: _Channels, put: Any) -> int:
    """The scene and transform channels, one message each per world snapshot."""
    if not scene.frames:
        return 0
    s = SceneUpdate.get_schema()
    scene_cid = ch.channel("/foxglove/scene", s.encoding, ch.schema(s.name, s.encoding, s.data))
    tf = FrameTransforms.get_schema()
    tf_cid = ch.channel("/foxglove/tf", tf.encoding, ch.schema(tf.name, tf.encoding, tf.data))
    lay = layout(scene.world)
    walls = [
        LinePrimitive(
            type=LinePrimitiveLineType.LineList,
            thickness=w["thickness"],
            points=[Point3(x=w["from"][0], y=w["from"][1]), Point3(x=w["to"][0], y=w["to"][1])],
            color=_color("#000000"),
        )
        for w in lay["walls"]
    ]
    if lay["arena"]:
        aw, ah = lay["arena"]["width"], lay["arena"]["height"]
        corners = [(0.0, 0.0), (aw, 0.0), (aw, ah), (0.0, ah)]
        walls.append(
            LinePrimitive(
                type=LinePrimitiveLineType.LineLoop,
                thickness=0.05,
                points=[Point3(x=x, y=y) for x, y in corners],
                color=_color("#000000"),
            )
        )
    n = 0
    for i, (t, frame) in enumerate(zip(scene.times, scene.frames, strict=True)):
        stamp = _stamp(t)
        entities = []
        if i == 0:
            entities.append(SceneEntity(timestamp=stamp, frame_id="arena", id="walls", lines=walls))
        transforms = []
        for b in frame.values():
            length, width = scene.size_of(b)
            robot = scene.is_robot(b)
            active = scene.active_at(b.id, t) if robot else None
            task = scene.task_of(b.id, active) if active else None
            colour = scene.colour_of_task(task) if task else (IDLE_COLOUR if robot else "#c8a165")
            pose = Pose(position=Vector3(x=b.x, y=b.y, z=0.1), orientation=_quat(b.heading))
            texts = []
            if robot:
                label = f"{b.id}: {active or '-'}"
                texts.append(
                    TextPrimitive(
                        pose=Pose(position=Vector3(x=b.x, y=b.y, z=0.45), orientation=_quat(0.0)),
                        billboard=True,
                        font_size=14.0,
                        scale_invariant=True,
                        color=_color("#000000"),
                        text=label,
                    )
                )
            entities.append(
                SceneEntity(
                    timestamp=stamp,
                    frame_id="arena",
                    id=b.id,
                    cubes=[
                        CubePrimitive(
                            pose=pose,
                            size=Vector3(x=length, y=width, z=0.2),
                            color=_color(colour),
                        )
                    ],
                    texts=texts,
                )
            )
            transforms.append(
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id="arena",
                    child_frame_id=b.id,
                    translation=Vector3(x=b.x, y=b.y, z=0.0),
                    rotation=_quat(b.heading),
                )
            )
        put(scene_cid, t, 0.0, SceneUpdate(entities=entities).encode())
        put(tf_cid, t, 0.0, FrameTransforms(transforms=transforms).encode())
        n += 2
    return n


def read_back(path: str | Path) -> dict[str, list[tuple[int, str, bytes]]]:
    """Every message of an MCAP file by topic: (log time ns, message encoding, data)."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, str, bytes]]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(
                (message.log_time, channel.message_encoding, message.data)
            )
    return out


def expected_payloads(directory: str | Path) -> dict[str, list[Any]]:
    """What :func:`export` must have written for the record's own entries, by topic: the
    decoded message (its JSON must decode back to an equal one), raw bytes for the
    undecodable, ``("membership", kind, key)`` for a membership change."""
    rec = Record(directory)
    out: dict[str, list[Any]] = {}
    membership_topic = f"/{rec.keys.prefix}/membership"
    for e, m in rec.decoded():
        if e.kind in ("join", "leave"):
            out.setdefault(membership_topic, []).append(("membership", e.kind, e.key))
        elif e.kind == "msg":
            item: Any = e.payload if m is None else m
            out.setdefault("/" + e.key, []).append(item)
    return out
