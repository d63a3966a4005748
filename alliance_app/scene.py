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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from alliance_net.messages import BodyState, Clock, MotivationTrace, WorldState, WorldTruth
from alliance_net.record import Record
from alliance_net.worlds.spec import WorldSpec, world_from_data

WORLD_FILE = "world.json"

PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
"""The colour of the i-th task (matplotlib's default cycle, so figures and view agree)."""
IDLE_COLOUR = "#9a9a9a"
"""A robot with no behavior set active."""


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

    @property
    def tasks(self) -> list[str]:
        return sorted({task for sets in self.sets.values() for _, task in sets})

    def colour_of_task(self, task: str) -> str:
        tasks = self.tasks
        return PALETTE[tasks.index(task) % len(PALETTE)] if task in tasks else "#444444"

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

    def moments(self) -> list[tuple[float, str]]:
        """The moments that matter: the start, each fault, each takeover (a robot activating
        a set of a task a teammate had active before), the end."""
        out: list[tuple[float, str]] = []
        if not self.times:
            return out
        out.append((self.times[0], "start"))
        for f in self.faults:
            label = f"{f.get('kind')} {f.get('robot', '')}".strip()
            out.append((float(f.get("sim_time", 0.0)), label))
        holder: dict[str, str] = {}  # task → robot that last had it active
        for t, robot, new in sorted(
            (t, robot, s) for robot, ch in self.active.items() for t, s in ch if s is not None
        ):
            task = self.task_of(robot, new)
            if task is None:
                continue
            before = holder.get(task)
            if before is not None and before != robot:
                out.append((t, f"{robot} takes over {task}"))
            holder[task] = robot
        out.append((self.end, "end"))
        out.sort(key=lambda m: m[0])
        return out


def load_scene(directory: str | Path) -> Scene:
    """Read a run directory's record into a :class:`Scene` (one pass over the record)."""
    d = Path(directory)
    scene = Scene(d, load_run_world(d), faults=faults_of(d))
    rec = Record(d)
    clock_wall: list[float] = []
    clock_sim: list[float] = []
    for e in rec.entries():
        if e.kind in ("join", "leave"):
            try:
                role, member = rec.keys.member_of(e.key)
            except ValueError:
                continue
            i = bisect.bisect_right(clock_wall, e.t) - 1
            sim = clock_sim[i] if i >= 0 else 0.0
            scene.membership.append((sim, e.kind, role, member))
            continue
        if e.kind != "msg":
            continue
        type_ = rec.type_of(e.key)
        if type_ not in (WorldState, MotivationTrace, WorldTruth, Clock):
            continue
        m = rec.decode(e)
        if isinstance(m, Clock):
            if not clock_sim or m.sim_time >= clock_sim[-1]:
                clock_wall.append(e.t)
                clock_sim.append(m.sim_time)
        elif isinstance(m, WorldState):
            if scene.times and m.sim_time < scene.times[-1]:
                continue  # a late copy: snapshots stay in time order
            scene.times.append(m.sim_time)
            scene.frames.append({b.id: b for b in m.bodies})
        elif isinstance(m, WorldTruth):
            scene.truth.append((m.sim_time, dict(m.progress)))
        elif isinstance(m, MotivationTrace):
            t = m.trace
            if m.robot not in scene.sets:
                scene.sets[m.robot] = [(s.name, s.task) for s in t.sets]
            changes = scene.active.setdefault(m.robot, [])
            if not changes or changes[-1][1] != t.active:
                changes.append((t.now, t.active))
            scene.motivation.setdefault(m.robot, []).append(
                (t.now, t.theta, {s.name: s.motivation for s in t.sets})
            )
    return scene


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
    """The static layout as plain data: arena, walls with their openings cut out, zones."""
    if world is None:
        return {"arena": None, "walls": [], "zones": []}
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
    return {
        "arena": {"width": world.arena.width, "height": world.arena.height},
        "walls": walls,
        "zones": zones,
    }


def to_builtins(scene: Scene) -> dict[str, Any]:
    """The whole scene as JSON-ready data (the browser view's replay)."""
    sizes: dict[str, list[float]] = {}
    robots: set[str] = set()
    for frame in scene.frames:
        for b in frame.values():
            if b.id not in sizes:
                sizes[b.id] = list(scene.size_of(b))
                if scene.is_robot(b):
                    robots.add(b.id)
    return {
        "layout": layout(scene.world),
        "tasks": {t: scene.colour_of_task(t) for t in scene.tasks},
        "sets": {r: [list(p) for p in s] for r, s in scene.sets.items()},
        "sizes": sizes,
        "robots": sorted(robots),
        "times": scene.times,
        "frames": [
            {i: [round(b.x, 4), round(b.y, 4), round(b.heading, 4)] for i, b in f.items()}
            for f in scene.frames
        ],
        "active": {r: [[t, s] for t, s in ch] for r, ch in scene.active.items()},
        "motivation": {
            r: [
                [round(t, 3), round(th, 4), {k: round(v, 4) for k, v in ms.items()}]
                for t, th, ms in rows
            ]
            for r, rows in scene.motivation.items()
        },
        "faults": [
            {"t": float(f.get("sim_time", 0.0)), "label": _fault_label(f)} for f in scene.faults
        ],
        "membership": [
            {"t": t, "kind": k, "role": role, "id": i} for t, k, role, i in scene.membership
        ],
    }


def _fault_label(f: dict[str, Any]) -> str:
    return " ".join(str(f[k]) for k in ("kind", "robot", "id") if f.get(k)).strip()


def encode(scene: Scene) -> bytes:
    return msgspec.json.encode(to_builtins(scene))
