"""A run's arena over time, read from its record: what the snapshots, the animation, the
MCAP scene channel and the browser view draw.

The world's layout comes from ``world.json`` in the run directory (written by the
launcher); a record made before that file existed falls back to the world of the mission
named in ``fleet.json``. Poses come from the world's low-rate :class:`WorldState`
snapshots, each robot's active behavior set from its decision traces, faults from
``fleet.json``. Every time here is sim time; membership changes, stamped with wall time by
the recorder, are placed on the sim clock by the nearest earlier world clock message.
"""

from __future__ import annotations

import bisect
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from alliance_app.colours import IDLE_COLOUR, UNKNOWN_COLOUR, set_colours, task_colours
from alliance_net.keys import Keys
from alliance_net.messages import (
    BodyState,
    Clock,
    Message,
    MissionEvent,
    MotivationTrace,
    SensorFrame,
    WorldState,
    WorldTruth,
)
from alliance_net.record import KeyDecoder, Record
from alliance_net.worlds.spec import WorldSpec, world_from_data

WORLD_FILE = "world.json"


def load_run_world(directory: Path) -> WorldSpec | None:
    """The world a run was in: its ``world.json``, else the world of its mission."""
    path = directory / WORLD_FILE
    if path.exists():
        return world_from_data(json.loads(path.read_text()), str(path))
    meta = directory / "fleet.json"
    if not meta.exists():
        return None
    mission_name = json.loads(meta.read_text()).get("mission")
    if not isinstance(mission_name, str):
        return None
    try:
        from alliance_net.mission import load_mission_file

        return load_mission_file(mission_name).world
    except Exception:  # an uninstalled mission: draw without the layout
        return None


def mission_sets(directory: Path) -> list[tuple[str, str]]:
    """Every (behavior set, task) the mission of a run gives its robots, spares included
    (``fleet.json`` names the mission); empty when that is not known."""
    meta = directory / "fleet.json"
    try:
        name = json.loads(meta.read_text()).get("mission") if meta.exists() else None
        if not isinstance(name, str) or not name:
            return []
        from alliance_net.mission import load_mission_file

        mission = load_mission_file(name)
        return [
            (s.name, mission.task_of(s, robot))
            for robot in mission.robots
            for s in mission.sets_of(robot)
        ]
    except Exception:  # an uninstalled or changed mission: the run's own sets only
        return []


def faults_of(directory: Path) -> list[dict[str, Any]]:
    """The faults the controller recorded, in order (``fleet.json``)."""
    meta = directory / "fleet.json"
    if not meta.exists():
        return []
    data = json.loads(meta.read_text())
    out: list[dict[str, Any]] = data.get("injections") or data.get("faults") or []
    return out


@dataclass
class Scene:
    directory: Path
    world: WorldSpec | None
    times: list[float] = field(default_factory=list)
    """Sim time of each world snapshot."""
    frames: list[dict[str, BodyState]] = field(default_factory=list)
    sets: dict[str, list[tuple[str, str]]] = field(default_factory=dict)
    """Each robot's behavior sets, (name, task), in the mission's order."""
    active: dict[str, list[tuple[float, str | None]]] = field(default_factory=dict)
    """Each robot's active behavior set, at every change (sim time, set or None)."""
    motivation: dict[str, list[tuple[float, float, dict[str, float]]]] = field(default_factory=dict)
    """Each robot's (sim time, θ, motivation by set) at every decision tick."""
    truth: list[tuple[float, dict[str, float]]] = field(default_factory=list)
    faults: list[dict[str, Any]] = field(default_factory=list)
    membership: list[tuple[float, str, str, str]] = field(default_factory=list)
    """(sim time, "join"/"leave", role, id)."""
    mission_events: list[tuple[float, str, str, dict[str, Any]]] = field(default_factory=list)
    """(sim time, robot, kind, data) of every mission event, each once (copies dropped)."""
    _mission_sets: list[tuple[str, str]] = field(default_factory=list, repr=False)

    @property
    def palette_sets(self) -> list[tuple[str, str]]:
        """The (set, task) pairs the colours are chosen from: the mission's (so that a set
        has the same colour in every run of the mission, and from a live run's start),
        then any other set a robot of the run decided with."""
        if not self._mission_sets:
            self._mission_sets = mission_sets(self.directory)
        seen = {p for ps in self.sets.values() for p in ps}
        return [*self._mission_sets, *sorted(seen - set(self._mission_sets))]

    @property
    def tasks(self) -> list[str]:
        return sorted({task for sets in self.sets.values() for _, task in sets})

    @property
    def robot_names(self) -> list[str]:
        """Every robot the run knows of: those that decided, and the world's (spares too)."""
        world = [r.id for r in self.world.robots] if self.world is not None else []
        return sorted(set(self.sets) | set(world))

    def colour_of_task(self, task: str) -> str:
        """The task's base colour (:mod:`alliance_app.colours`)."""
        tasks = {t for _s, t in self.palette_sets}
        return task_colours(tasks, self.robot_names).get(task, UNKNOWN_COLOUR)

    @property
    def set_colours(self) -> dict[str, str]:
        """Every behavior set's colour, the same in every figure and in the view (no robot
        of the world, spares included, is named after one of them)."""
        return set_colours(self.palette_sets, self.robot_names)

    def colour_of_set(self, behavior_set: str | None) -> str:
        """The colour of a behavior set, or the idle colour for none."""
        if behavior_set is None:
            return IDLE_COLOUR
        return self.set_colours.get(behavior_set, UNKNOWN_COLOUR)

    def task_of(self, robot: str, behavior_set: str | None) -> str | None:
        for name, task in self.sets.get(robot, []):
            if name == behavior_set:
                return task
        return None

    def frame_index(self, t: float) -> int:
        """The last snapshot at or before ``t`` (the first if ``t`` precedes them all)."""
        return max(0, bisect.bisect_right(self.times, t) - 1)

    def active_at(self, robot: str, t: float) -> str | None:
        changes = self.active.get(robot, [])
        i = bisect.bisect_right([c[0] for c in changes], t) - 1
        return changes[i][1] if i >= 0 else None

    def size_of(self, body: BodyState) -> tuple[float, float]:
        """(length, width) of a body, metres."""
        w = self.world
        if w is not None:
            for o in w.objects:
                if o.name == body.id:
                    return o.size
            try:
                bt = w.body_type(body.kind)
                return bt.length, bt.width
            except KeyError:
                pass
        return 0.35, 0.25

    def is_robot(self, body: BodyState) -> bool:
        if self.world is None:
            return body.id in self.active
        return all(o.name != body.id for o in self.world.objects)

    @property
    def end(self) -> float:
        return self.times[-1] if self.times else 0.0

    def moments(
        self, describe: Callable[[dict[str, Any]], str] | None = None
    ) -> list[tuple[float, str]]:
        """The moments that matter: the start, each fault (in the words of ``describe``,
        else its kind and robot), each takeover (a robot activating a set of a task a
        teammate had active before), the end."""
        out: list[tuple[float, str]] = []
        if not self.times:
            return out
        out.append((self.times[0], "start"))
        for f in self.faults:
            label = describe(f) if describe else f"{f.get('kind')} {f.get('robot', '')}".strip()
            out.append((float(f.get("sim_time", 0.0)), label))
        holder: dict[str, tuple[str, float]] = {}  # task → (robot, since) that last had it
        for t, robot, new in sorted(
            (t, robot, s) for robot, ch in self.active.items() for t, s in ch if s is not None
        ):
            task = self.task_of(robot, new)
            if task is None:
                continue
            before = holder.get(task)
            # two robots that take a task up within a second of each other tie (the tie
            # break settles it): neither takes it over from the other
            if before is not None and before[0] != robot and t - before[1] >= TIE:
                out.append((t, f"{robot} takes over {task}"))
            if before is None or before[0] != robot:
                holder[task] = (robot, t)
        out.append((self.end, "end"))
        out.sort(key=lambda m: m[0])
        return out


TIE = 1.0
"""Sim seconds within which two robots that activate sets of one task tie (no takeover)."""


class SceneBuilder:
    """Builds a :class:`Scene` entry by entry, as the record or a live bus gives them, and
    keeps every change as an append-only list of small events (what the browser view
    polls; see :mod:`alliance_app.view`)."""

    def __init__(self, scene: Scene, keys: Keys) -> None:
        self.scene = scene
        self.keys = keys
        self.decoder = KeyDecoder(keys)
        self.events: list[dict[str, Any]] = []
        self._clock_wall: list[float] = []
        self._clock_sim: list[float] = []
        self._ir: dict[str, tuple[float, ...]] = {}
        self._bodies: set[str] = set()
        self._faults_seen = 0
        self._events_seen: set[tuple[str, int, float]] = set()
        if scene.world is not None:
            self.events.append({"k": "layout", **layout(scene.world)})

    @property
    def clock(self) -> float:
        return self._clock_sim[-1] if self._clock_sim else 0.0

    def sim_at(self, wall: float) -> float:
        i = bisect.bisect_right(self._clock_wall, wall) - 1
        return self._clock_sim[i] if i >= 0 else 0.0

    def feed(
        self, kind: str, key: str, payload: bytes, wall: float, decoded: Message | None = None
    ) -> None:
        """Take one entry (a message as received, or a membership change) into the scene;
        ``decoded``: the message, already decoded from ``payload``."""
        scene = self.scene
        if kind in ("join", "leave"):
            try:
                role, member = self.keys.member_of(key)
            except ValueError:
                return
            sim = self.sim_at(wall)
            scene.membership.append((sim, kind, role, member))
            self.events.append({"k": "member", "t": sim, "kind": kind, "role": role, "id": member})
            changes = scene.active.get(member)
            if kind == "leave" and role == "agent" and changes and changes[-1][1] is not None:
                # a robot whose agent is gone has nothing active (until it decides again)
                at = max(sim, changes[-1][0])
                changes.append((at, None))
                self.events.append({"k": "active", "robot": member, "t": at, "set": None})
            return
        if kind != "msg":
            return
        type_ = self.decoder.type_of(key)
        if type_ not in (WorldState, MotivationTrace, WorldTruth, Clock, SensorFrame, MissionEvent):
            return
        m = decoded if decoded is not None else self.decoder.decode(key, payload)
        if isinstance(m, Clock):
            if not self._clock_sim or m.sim_time >= self._clock_sim[-1]:
                self._clock_wall.append(wall)
                self._clock_sim.append(m.sim_time)
        elif isinstance(m, SensorFrame):
            self._ir[m.robot] = m.ir
        elif isinstance(m, WorldState):
            self._state(m)
        elif isinstance(m, WorldTruth):
            scene.truth.append((m.sim_time, dict(m.progress)))
            self.events.append({"k": "truth", "t": m.sim_time, "progress": dict(m.progress)})
        elif isinstance(m, MotivationTrace):
            self._trace(m)
        elif isinstance(m, MissionEvent):
            self._mission_event(m)

    def _mission_event(self, m: MissionEvent) -> None:
        ident = (m.robot, m.seq, m.sim_time)  # a copy (event_copies) is the same event
        if ident in self._events_seen:
            return
        self._events_seen.add(ident)
        data = dict(m.data)
        self.scene.mission_events.append((m.sim_time, m.robot, m.kind, data))
        self.events.append(
            {"k": "mission", "t": m.sim_time, "robot": m.robot, "kind": m.kind, "data": data}
        )

    def _state(self, m: WorldState) -> None:
        scene = self.scene
        if scene.times and m.sim_time < scene.times[-1]:
            return  # a late copy: snapshots stay in time order
        scene.times.append(m.sim_time)
        frame = {b.id: b for b in m.bodies}
        scene.frames.append(frame)
        for b in m.bodies:
            if b.id not in self._bodies:
                self._bodies.add(b.id)
                length, width = scene.size_of(b)
                self.events.append(
                    {
                        "k": "body",
                        "id": b.id,
                        "kind": b.kind,
                        "length": length,
                        "width": width,
                        "robot": scene.is_robot(b),
                        "rays": _rays(scene.world, b.kind) if scene.is_robot(b) else [],
                    }
                )
        self.events.append(
            {
                "k": "frame",
                "t": m.sim_time,
                "bodies": {
                    b.id: [round(b.x, 4), round(b.y, 4), round(b.heading, 4)] for b in m.bodies
                },
                "ir": {
                    r: [None if not math.isfinite(v) else round(v, 3) for v in ir]
                    for r, ir in self._ir.items()
                    if r in frame
                },
            }
        )

    def _trace(self, m: MotivationTrace) -> None:
        scene, t = self.scene, m.trace
        if m.robot not in scene.sets:
            scene.sets[m.robot] = [(s.name, s.task) for s in t.sets]
            self.events.append(
                {"k": "sets", "robot": m.robot, "sets": [[s.name, s.task] for s in t.sets]}
            )
        changes = scene.active.setdefault(m.robot, [])
        if not changes or changes[-1][1] != t.active:
            changes.append((t.now, t.active))
            self.events.append({"k": "active", "robot": m.robot, "t": t.now, "set": t.active})
        ms = {s.name: s.motivation for s in t.sets}
        scene.motivation.setdefault(m.robot, []).append((t.now, t.theta, ms))
        self.events.append(
            {
                "k": "mot",
                "robot": m.robot,
                "t": round(t.now, 3),
                "theta": round(t.theta, 4),
                "m": {k: round(v, 4) for k, v in ms.items()},
            }
        )

    def faults(self, faults: list[dict[str, Any]]) -> None:
        """The controller's fault log as it stands (``fleet.json``): new ones become events."""
        self.scene.faults = list(faults)
        for f in faults[self._faults_seen :]:
            self.events.append(
                {
                    "k": "fault",
                    "t": float(f.get("sim_time", 0.0)),
                    "label": fault_label(f),
                    "id": str(f.get("id", "")),
                }
            )
        self._faults_seen = max(self._faults_seen, len(faults))


def _rays(world: WorldSpec | None, kind: str) -> list[list[float]]:
    """A body type's IR rays as [angle (rad), offset x, offset y, range]."""
    if world is None:
        return []
    try:
        bt = world.body_type(kind)
    except KeyError:
        return []
    return [[math.radians(r.angle), r.offset[0], r.offset[1], r.range] for r in bt.sensors.ir]


def load_scene(directory: str | Path) -> Scene:
    """Read a run directory's record into a :class:`Scene` (one pass over the record)."""
    return build_scene(directory).scene


def build_scene(directory: str | Path) -> SceneBuilder:
    """A builder fed with the whole record of a run directory (its scene and its events)."""
    d = Path(directory)
    rec = Record(d)
    builder = SceneBuilder(Scene(d, load_run_world(d)), rec.keys)
    builder.faults(faults_of(d))
    for e, m in rec.decoded():
        builder.feed(e.kind, e.key, e.payload, e.t, m)
    return builder


def corners(x: float, y: float, heading: float, length: float, width: float) -> list[Pt]:
    """The four corners of a body's rectangle (front left first, counter-clockwise)."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = length / 2, width / 2
    return [
        (x + c * dx - s * dy, y + s * dx + c * dy)
        for dx, dy in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))
    ]


Pt = tuple[float, float]


def layout(world: WorldSpec | None) -> dict[str, Any]:
    """The static layout as plain data: arena, walls with their openings cut out, zones,
    and the objects that never move (crates: their corners)."""
    if world is None:
        return {"arena": None, "walls": [], "zones": [], "fixed": []}
    walls: list[dict[str, Any]] = []
    for b in world.barriers:
        (x0, y0), (x1, y1) = b.start, b.end
        length = math.hypot(x1 - x0, y1 - y0) or 1e-9
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        cuts = sorted((o.at - o.width / 2, o.at + o.width / 2) for o in b.openings)
        at = 0.0
        for lo, hi in [*cuts, (length, length)]:
            if lo > at:
                walls.append(
                    {
                        "from": [x0 + ux * at, y0 + uy * at],
                        "to": [x0 + ux * lo, y0 + uy * lo],
                        "thickness": b.thickness,
                    }
                )
            at = max(at, hi)
    zones = [
        {"name": z.name, "kind": z.kind, "center": list(z.center), "size": list(z.size)}
        for z in world.zones
    ]
    fixed = [
        {
            "name": o.name,
            "corners": [list(p) for p in corners(*o.position, math.radians(o.heading), *o.size)],
        }
        for o in world.objects
        if o.static
    ]
    return {
        "arena": {"width": world.arena.width, "height": world.arena.height},
        "walls": walls,
        "zones": zones,
        "fixed": fixed,
    }


def fault_label(f: dict[str, Any]) -> str:
    """A fault of the controller's log in words, without its id: ``seize r1``,
    ``replace r1 by r5``, ``partition on the bus``, ``heal split``."""
    kind = str(f.get("kind", "fault"))
    robot = str(f.get("robot") or "")
    if kind == "replace":
        text = f"replace {robot} by {f.get('by', '?')}"
    elif kind == "transport":
        directive = f.get("directive") or {}
        text = f"{directive.get('kind', 'transport fault')} on the bus"
    elif kind == "world":
        world = f.get("world") or {}
        text = " ".join(str(w) for w in ("world", world.get("kind"), world.get("robot")) if w)
    elif kind == "heal":
        heals = [str(h) for h in f.get("heals") or ()]
        text = "heal " + (", ".join(heals) if heals else "all")
    else:
        text = f"{kind} {robot}".strip()
    if f.get("effect"):
        text += f" ({f['effect']})"
    return text
