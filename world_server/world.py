"""The simulated arena: pymunk bodies, drives, grippers, world faults and ground truth.

Top-down physics: no gravity; the floor's friction is modelled by velocity-only pivot
joints to the static body (the usual pymunk top-down technique), at one or more points
of an object, so that a long object shoved at one end pivots about its far end. A robot
is a dynamic body dragged by a kinematic control body through a pivot joint whose
maximum force is the robot's drive force, and a gear joint for turning: a robot cannot
shove harder than its drive, and a blocked robot stops.

This module does no I/O: :class:`World` takes commands and faults and returns frames,
snapshots, truth and fault events; :mod:`world_server.server` moves them over the bus.
Randomness (sensor noise) comes from one generator seeded by the world's seed, so the
same seed and the same command sequence give the same run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import msgspec
import numpy as np
import pymunk

from alliance_net.messages import (
    OBJECT_FAULTS,
    ActuatorCommand,
    BodyState,
    Pose,
    SensorFrame,
    WorldEvent,
    WorldFault,
    WorldState,
    WorldTruth,
)
from alliance_net.worlds.bodies import BodyType
from alliance_net.worlds.parts import ObjectivePart, Part
from alliance_net.worlds.spec import RobotSpec, WorldObject, WorldSpec
from world_server.raycast import make_caster

CAT_STATIC, CAT_OBJECT, CAT_ROBOT = 1, 2, 4
CAT_GRIP, CAT_RAY = 8, 16
"""What the gripper's and the IRs' queries are (an object carried high is seen by grippers,
not by IRs, and touches nothing)."""
BUMP_SECTORS = ("front", "left", "rear", "right")


def _rect(length: float, width: float) -> list[tuple[float, float]]:
    """The corners of a length x width rectangle centred on its body (x along the length)."""
    hl, hw = length / 2, width / 2
    return [(hl, -hw), (hl, hw), (-hl, hw), (-hl, -hw)]  # as pymunk orders a rectangle


def _rect_moment(mass: float, length: float, width: float) -> float:
    """Moment of inertia of a uniform rectangle about its centre."""
    return mass * (length * length + width * width) / 12.0


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass
class ObjectBody:
    spec: WorldObject
    body: pymunk.Body
    shape: pymunk.Shape
    start: tuple[float, float]
    start_angle: float
    holders: list[str] = field(default_factory=list)
    """The robots whose grippers hold it, first grasp first (two during a hand-over)."""
    loose_since: float = 0.0
    """Sim time since when nobody holds it (for a feature that takes dropped objects back)."""

    @property
    def held_by(self) -> str | None:
        return self.holders[0] if self.holders else None

    @property
    def position(self) -> tuple[float, float]:
        p = self.body.position if not self.spec.static else self.spec.position
        return (p[0], p[1])

    @property
    def angle(self) -> float:
        return float(self.body.angle) if not self.spec.static else math.radians(self.spec.heading)


@dataclass
class RobotBody:
    id: str
    type: BodyType
    body: pymunk.Body
    shape: pymunk.Shape
    control: pymunk.Body
    pivot: pymunk.PivotJoint
    gear: pymunk.GearJoint
    group: int
    left: float = 0.0
    right: float = 0.0
    last_cmd: float = -math.inf
    last_cmd_seq: int = -1
    gripper_closed: bool = False
    held: ObjectBody | None = None
    grip_joints: tuple[pymunk.Constraint, ...] = ()
    lift: float = 0.0
    disabled: dict[str, str] = field(default_factory=dict)
    """sensor prefix → fault id that disabled it ("spec" for the world file)."""
    noise: dict[str, float] = field(default_factory=dict)
    weak: float = 1.0
    held_in_place: bool = False
    next_frame: float = 0.0
    frame_seq: int = 0
    moving: bool = False
    drive: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(v, ω, heading) last given to the control body."""
    limits: tuple[float, float] = (0.0, 0.0)
    rays: list[tuple[str, float, float, float, float, float]] = field(default_factory=list)
    """Per IR ray: name, offset x, offset y, angle (rad), range, noise."""
    ray_index: dict[str, int] = field(default_factory=dict)
    _sensor_cache: dict[str, bool] = field(default_factory=dict)

    def sensor_off(self, name: str) -> bool:
        cached = self._sensor_cache.get(name)
        if cached is None:
            cached = any(name == p or name.startswith(p + ":") for p in self.disabled)
            self._sensor_cache[name] = cached
        return cached

    def sensors_changed(self) -> None:
        self._sensor_cache.clear()
        self.live_rays = [ray for ray in self.rays if not self.sensor_off(ray[0])]

    live_rays: list[tuple[str, float, float, float, float, float]] = field(default_factory=list)

    def extra_noise(self, name: str) -> float:
        return sum(v for p, v in self.noise.items() if name == p or name.startswith(p + ":"))


class World:
    """One arena, stepped at a fixed physics step; it runs the world's parts (objectives
    and features: :mod:`alliance_net.worlds.parts`) and is the
    :class:`~alliance_net.worlds.parts.WorldView` they act through."""

    def __init__(self, spec: WorldSpec, seed: int | None = None) -> None:
        self.spec = spec
        self.rng = np.random.default_rng(spec.seed if seed is None else seed)
        self.dt = spec.physics.step
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self._cast = make_caster(self.space)
        self.sim_time = 0.0
        self.steps = 0
        self.robots: dict[str, RobotBody] = {}
        self._frame_seqs: dict[str, int] = {}
        """The last frame number of each robot that left the world: a body that comes back
        numbers its frames on from there, so no frame number is ever used twice."""
        self.objects: dict[str, ObjectBody] = {}
        self._groups = 0
        self._faults: dict[str, tuple[WorldFault, object]] = {}
        self._zones = {z.name: z for z in spec.zones}
        self.offstage: list[WorldObject] = [o for o in spec.objects if o.pending]
        """Objects not in the world (see :class:`~alliance_net.worlds.parts.WorldView`)."""
        self.parts: list[Part] = [p.part() for p in spec.parts()]
        """The objectives' parts (in the file's order), then the features'."""
        self.objective_parts = [
            (ob, part) for ob, part in zip(spec.objectives, self.parts, strict=False)
        ]
        self.hears_events = any(p.hears_events for p in self.parts)
        """Some part acts on the robots' mission events (a report, an ask)."""
        self._build_static()
        for o in spec.objects:
            if not o.pending:
                self._add_object(o)
        for r in spec.robots:
            if not r.spare:
                self.add_robot(r.id, r.body, r.position, r.heading, r.disabled_sensors)

    # -- building ---------------------------------------------------------------------

    def _segment(self, a: tuple[float, float], b: tuple[float, float], thickness: float) -> None:
        seg = pymunk.Segment(self.space.static_body, a, b, thickness / 2)
        seg.friction = 0.5
        seg.filter = pymunk.ShapeFilter(categories=CAT_STATIC)
        self.space.add(seg)

    def _build_static(self) -> None:
        w, h, t = self.spec.arena.width, self.spec.arena.height, self.spec.arena.wall
        for a, b in (((0, 0), (w, 0)), ((w, 0), (w, h)), ((w, h), (0, h)), ((0, h), (0, 0))):
            self._segment(a, b, t)
        for bar in self.spec.barriers:
            length = math.dist(bar.start, bar.end)
            ux, uy = (bar.end[0] - bar.start[0]) / length, (bar.end[1] - bar.start[1]) / length
            cuts = sorted((op.at - op.width / 2, op.at + op.width / 2) for op in bar.openings)
            pos = 0.0
            for lo, hi in [*cuts, (length, length)]:
                if lo > pos:
                    a = (bar.start[0] + ux * pos, bar.start[1] + uy * pos)
                    b = (bar.start[0] + ux * lo, bar.start[1] + uy * lo)
                    self._segment(a, b, bar.thickness)
                pos = max(pos, hi)

    def _add_object(self, o: WorldObject) -> None:
        length, width = o.size
        if o.static:
            body = self.space.static_body
            a = math.radians(o.heading)
            ca, sa = math.cos(a), math.sin(a)
            corners = [
                (o.position[0] + x * ca - y * sa, o.position[1] + x * sa + y * ca)
                for x, y in (
                    (-length / 2, -width / 2),
                    (length / 2, -width / 2),
                    (length / 2, width / 2),
                    (-length / 2, width / 2),
                )
            ]
            shape = pymunk.Poly(body, corners)
        else:
            moment = _rect_moment(o.mass, length, width)
            body = pymunk.Body(o.mass, moment)
            body.position = o.position
            body.angle = math.radians(o.heading)
            shape = pymunk.Poly(body, _rect(length, width))
        shape.friction = 0.6
        shape.filter = pymunk.ShapeFilter(categories=CAT_OBJECT)
        self.space.add(*(() if o.static else (body,)), shape)
        if not o.static:
            self._floor_friction(body, o)
        start = (body.position.x, body.position.y) if not o.static else o.position
        self.objects[o.name] = ObjectBody(o, body, shape, start, body.angle)
        self.objects[o.name].loose_since = self.sim_time

    def _floor_friction(self, body: pymunk.Body, o: WorldObject) -> None:
        g = self.spec.physics.gravity
        n = o.friction_points
        total = o.friction * o.mass * g
        half = o.size[0] / 2
        points = (
            [(0.0, 0.0)] if n == 1 else [(-half + 2 * half * i / (n - 1), 0.0) for i in range(n)]
        )
        for local in points:
            world = body.local_to_world(local)
            joint = pymunk.PivotJoint(self.space.static_body, body, world, local)
            joint.max_bias = 0.0
            joint.max_force = total / n
            self.space.add(joint)
        if n == 1:
            gear = pymunk.GearJoint(self.space.static_body, body, 0.0, 1.0)
            gear.max_bias = 0.0
            gear.max_force = total * max(o.size) / 4
            self.space.add(gear)

    def add_robot(
        self,
        robot_id: str,
        body_type: str,
        position: tuple[float, float],
        heading_deg: float = 0.0,
        disabled: list[str] | tuple[str, ...] = (),
    ) -> RobotBody:
        if robot_id in self.robots:
            raise ValueError(f"robot {robot_id!r} is already in the world")
        bt = self.spec.body_type(body_type)
        self._groups += 1
        group = self._groups
        moment = _rect_moment(bt.mass, bt.length, bt.width)
        body = pymunk.Body(bt.mass, moment)
        body.position = position
        body.angle = math.radians(heading_deg)
        shape = pymunk.Poly(body, _rect(bt.length, bt.width), radius=0.01)
        shape.friction = 0.7
        shape.filter = pymunk.ShapeFilter(group=group, categories=CAT_ROBOT)
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = position
        control.angle = body.angle
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = bt.drive_force
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = bt.turn_torque
        self.space.add(body, shape, control, pivot, gear)
        robot = RobotBody(robot_id, bt, body, shape, control, pivot, gear, group)
        robot.frame_seq = self._frame_seqs.get(robot_id, 0)
        robot.rays = [
            (
                f"ir:{ray.name}",
                ray.offset[0],
                ray.offset[1],
                math.radians(ray.angle),
                ray.range,
                ray.noise,
            )
            for ray in bt.sensors.ir
        ]
        robot.ray_index = {ray[0]: i for i, ray in enumerate(robot.rays)}
        robot.disabled = {s: "spec" for s in disabled}
        robot.sensors_changed()
        robot.next_frame = self.sim_time
        self.robots[robot_id] = robot
        return robot

    def remove_robot(self, robot_id: str) -> RobotBody:
        r = self.robots.pop(robot_id)
        self._frame_seqs[robot_id] = r.frame_seq
        self._release(r)
        self.space.remove(r.body, r.shape, r.control, r.pivot, r.gear)
        return r

    # -- commands and stepping -----------------------------------------------------------

    def command(self, cmd: ActuatorCommand) -> bool:
        """Take a robot's latest command; False when no such robot is in the world."""
        r = self.robots.get(cmd.robot)
        if r is None:
            return False
        limit = r.type.max_speed
        r.left = max(-limit, min(limit, cmd.left))
        r.right = max(-limit, min(limit, cmd.right))
        r.last_cmd = self.sim_time
        r.last_cmd_seq = max(r.last_cmd_seq, cmd.seq)
        r.lift = cmd.lift
        if cmd.gripper == "close" and r.type.gripper and not r.gripper_closed:
            r.gripper_closed = True
            self._grasp(r)
        elif cmd.gripper == "open" and r.gripper_closed:
            r.gripper_closed = False
            self._release(r)
        return True

    def step(self) -> None:
        timeout = self.spec.physics.command_timeout
        now = self.sim_time
        for r in self.robots.values():
            if now - r.last_cmd <= timeout:
                left, right = r.left, r.right
            else:
                left = right = 0.0
            weak = 0.0 if r.held_in_place else r.weak
            v = (left + right) * 0.5 * weak
            omega = (right - left) / r.type.track * weak
            if r.held_in_place:
                limits = (1e7, 1e7)
            elif now - r.last_cmd > timeout:
                # no commands: the drive is off and the robot only rolls against the floor,
                # so a dead robot stays where it is but can be shoved, as on a real floor
                idle = self.spec.physics.idle_brake * r.type.mass * self.spec.physics.gravity
                limits = (idle, idle * r.type.width)
            else:
                limits = (r.type.drive_force * r.weak, r.type.turn_torque * r.weak)
            if limits != r.limits:
                r.pivot.max_force, r.gear.max_force = limits
                r.limits = limits
            if v == 0.0 and omega == 0.0:
                if r.moving:
                    r.control.velocity = (0.0, 0.0)
                    r.control.angular_velocity = 0.0
                    r.moving = False
                    r.drive = (0.0, 0.0, 0.0)
                continue
            heading = r.body.angle
            last = r.drive
            if last[0] == v and last[1] == omega and abs(last[2] - heading) < 2e-3:
                continue  # the control body already moves so
            r.control.velocity = (v * math.cos(heading), v * math.sin(heading))
            r.control.angular_velocity = omega
            r.drive = (v, omega, heading)
            r.moving = True
        self.space.step(self.dt)
        self.sim_time = round(self.sim_time + self.dt, 9)
        self.steps += 1
        for part in self.parts:
            part.step(self)

    # -- gripper ---------------------------------------------------------------------------

    def _grip_point(self, r: RobotBody) -> pymunk.Vec2d:
        return r.body.local_to_world((r.type.length / 2 + r.type.grip_reach, 0.0))

    def _in_gripper(self, r: RobotBody) -> ObjectBody | None:
        point = self._grip_point(r)
        hits = self.space.point_query(
            (point.x, point.y),
            r.type.grip_span,
            pymunk.ShapeFilter(categories=CAT_GRIP, mask=CAT_OBJECT),
        )
        for h in hits:
            for o in self.objects.values():
                if o.shape is not h.shape or not o.spec.graspable:
                    continue
                if not o.holders or r.id in o.holders or o.spec.handover:
                    return o
        return None

    def _grasp(self, r: RobotBody) -> None:
        o = self._in_gripper(r)
        if o is None:
            return
        anchor = o.body.position
        pin = pymunk.PivotJoint(r.body, o.body, anchor)
        keep = pymunk.GearJoint(r.body, o.body, o.body.angle - r.body.angle, 1.0)
        self.space.add(pin, keep)
        if o.spec.handover:
            # carried high: clear of barriers, bodies and the other objects
            o.shape.filter = pymunk.ShapeFilter(categories=CAT_OBJECT, mask=CAT_GRIP)
        else:
            o.shape.filter = pymunk.ShapeFilter(group=r.group, categories=CAT_OBJECT)
        o.holders.append(r.id)
        r.held = o
        r.grip_joints = (pin, keep)

    def _release(self, r: RobotBody) -> None:
        o = r.held
        if o is None:
            return
        self.space.remove(*r.grip_joints)
        if r.id in o.holders:
            o.holders.remove(r.id)
        if not o.holders:
            o.shape.filter = pymunk.ShapeFilter(categories=CAT_OBJECT)
            o.loose_since = self.sim_time
        r.held = None
        r.grip_joints = ()

    # -- sensors -----------------------------------------------------------------------------

    def frames_due(self) -> list[SensorFrame]:
        """Frames of the robots whose sensor period has come round."""
        out = []
        for r in self.robots.values():
            if self.sim_time + 1e-9 >= r.next_frame:
                out.append(self.frame(r.id))
                r.next_frame = self.sim_time + 1.0 / r.type.sensors.rate
        return out

    def frame(self, robot_id: str) -> SensorFrame:
        r = self.robots[robot_id]
        body = r.body
        s = r.type.sensors
        px, py = body.position
        heading = body.angle
        ch, sh_ = math.cos(heading), math.sin(heading)
        noise = self.rng.standard_normal(len(r.rays) + 3)
        cast = self._cast
        own = pymunk.ShapeFilter(group=r.group, categories=CAT_RAY)
        readings = [math.inf] * len(r.rays)
        extra = bool(r.noise)
        for k, (name, ox, oy, angle, rng_max, sigma0) in enumerate(r.live_rays):
            x0, y0 = px + ox * ch - oy * sh_, py + ox * sh_ + oy * ch
            a = heading + angle
            alpha = cast((x0, y0), (x0 + rng_max * math.cos(a), y0 + rng_max * math.sin(a)), own)
            if alpha is None:
                continue
            d = alpha * rng_max
            sigma = sigma0 + r.extra_noise(name) if extra else sigma0
            if sigma > 0:
                d *= 1.0 + sigma * float(noise[k])
            readings[r.ray_index[name]] = min(rng_max, max(0.0, d))
        nx, ny, nh = noise[-3:].tolist()
        pose = None
        if not r.sensor_off("pose"):
            sp = s.position_noise + r.extra_noise("pose")
            sh = math.radians(s.heading_noise) + r.extra_noise("heading")
            seen = heading if r.sensor_off("heading") else heading + sh * nh
            pose = Pose(px + sp * nx, py + sp * ny, _wrap(seen))
        bump: tuple[bool, ...] = ()
        if s.bump:
            contacts = self._contacts(r) if not r.sensor_off("bump") else set()
            bump = tuple(sector in contacts for sector in BUMP_SECTORS)
        beam = False
        if s.beam and not r.sensor_off("beam"):
            beam = r.held is not None or self._in_gripper(r) is not None
        zones = tuple(z.name for z in self.spec.zones if _in_rect((px, py), z.center, z.size))
        r.frame_seq += 1
        return SensorFrame(
            robot=r.id,
            seq=r.frame_seq,
            sim_time=self.sim_time,
            pose=pose,
            ir=tuple(readings),  # math.inf for rays that are off or see nothing
            bump=bump,
            beam=beam,
            gripper="closed" if r.gripper_closed else "open",
            zones=zones,
            extra={"held": r.held.spec.name} if r.held is not None else {},
        )

    def _contacts(self, r: RobotBody) -> set[str]:
        sectors: set[str] = set()
        body = r.body

        def on_arbiter(arbiter: pymunk.Arbiter) -> None:
            for point in arbiter.contact_point_set.points:
                local = body.world_to_local(point.point_a)
                a = math.degrees(math.atan2(local.y, local.x))
                if -45 <= a <= 45:
                    sectors.add("front")
                elif 45 < a < 135:
                    sectors.add("left")
                elif -135 < a < -45:
                    sectors.add("right")
                else:
                    sectors.add("rear")

        body.each_arbiter(on_arbiter)
        return sectors

    # -- state and truth ------------------------------------------------------------------

    def state(self) -> WorldState:
        bodies = [
            BodyState(r.id, r.type.name, r.body.position.x, r.body.position.y, _wrap(r.body.angle))
            for r in self.robots.values()
        ]
        bodies += [
            BodyState(
                o.spec.name, o.spec.kind, o.body.position.x, o.body.position.y, _wrap(o.body.angle)
            )
            for o in self.objects.values()
            if not o.spec.static
        ]
        return WorldState(sim_time=self.sim_time, bodies=tuple(bodies))

    # -- what the world's parts see and do (WorldView) -----------------------------------

    def robot_positions(self) -> list[tuple[str, tuple[float, float]]]:
        return [(rid, (r.body.position.x, r.body.position.y)) for rid, r in self.robots.items()]

    def robot_position(self, robot: str) -> tuple[float, float] | None:
        r = self.robots.get(robot)
        return None if r is None else (r.body.position.x, r.body.position.y)

    def in_zone(self, p: tuple[float, float] | pymunk.Vec2d, zone: str) -> bool:
        z = self._zones[zone]
        return _in_rect(p, z.center, z.size)

    def object_views(self) -> list[ObjectBody]:
        return list(self.objects.values())

    def gripper_free(self, robot: str) -> bool:
        r = self.robots[robot]
        return not r.gripper_closed and r.held is None and self._in_gripper(r) is None

    def put_in_gripper(self, robot: str, obj: WorldObject) -> None:
        r = self.robots[robot]
        at = self._grip_point(r)
        heading = math.degrees(r.body.angle)
        self._add_object(msgspec.structs.replace(obj, position=(at.x, at.y), heading=heading))

    def take_out(self, name: str) -> WorldObject:
        o = self.objects[name]
        for r in self.robots.values():
            if r.held is o:
                self._release(r)
        where = msgspec.structs.replace(o.spec, position=o.position, heading=math.degrees(o.angle))
        self._remove_object(name)
        return where

    def hear_event(self, robot: str, kind: str, sim_time: float) -> str | None:
        """A robot's mission event (sent at ``sim_time``), as the referees and the people of
        the world hear it: the first part that acts on it says what it met or started."""
        for part in self.parts:
            if part.hears_events:
                met = part.hear(self, robot, kind, sim_time)
                if met is not None:
                    return met
        return None

    def truth(self) -> WorldTruth:
        progress: dict[str, float] = {}
        done: list[bool] = []
        for ob, part in self.objective_parts:
            assert isinstance(part, ObjectivePart)
            values, met = part.truth(self)
            for k, v in values.items():
                progress[f"{ob.name}.{k}"] = v
            if ob.required:  # (else a measure only)
                done.append(met)
        return WorldTruth(
            sim_time=self.sim_time, progress=progress, complete=bool(done) and all(done)
        )

    # -- world faults ---------------------------------------------------------------------

    def apply_fault(self, f: WorldFault) -> WorldEvent:
        def event(kind: str, detail: str = "") -> WorldEvent:
            return WorldEvent(
                sim_time=self.sim_time,
                event=kind,  # type: ignore[arg-type]
                fault=f.id,
                kind=f.kind,
                robot=f.robot,
                detail=detail,
            )

        if f.id in self._faults:
            return event("rejected", "a fault with this id is in force")
        if f.kind in OBJECT_FAULTS:
            return self._object_fault(f, event)
        if f.kind == "add_body":
            if f.robot in self.robots:
                return event("rejected", "that body is already in the world")
            try:
                spare = self._spare(f.robot)
                body_type = f.body_type or (spare.body if spare else "")
                position = f.position or (spare.position if spare else None)
                heading = f.heading if f.position else (spare.heading if spare else f.heading)
                if not body_type or position is None:
                    return event("rejected", "needs body_type and position (or a spare robot)")
                disabled = spare.disabled_sensors if spare else []
                self.add_robot(f.robot, body_type, position, heading, disabled)
            except (KeyError, ValueError) as exc:
                return event("rejected", str(exc))
            self._faults[f.id] = (f, None)
            return event("applied", f"{body_type} at {position}")
        r = self.robots.get(f.robot)
        if r is None:
            return event("rejected", f"no robot {f.robot!r} in the world")
        undo: object = None
        if f.kind == "sensor_off":
            if not f.sensor:
                return event("rejected", "sensor_off needs a sensor")
            r.disabled[f.sensor] = f.id
            r.sensors_changed()
        elif f.kind == "sensor_noise":
            r.noise[f.sensor] = r.noise.get(f.sensor, 0.0) + f.amount
        elif f.kind == "weaken":
            if not 0.0 <= f.amount <= 1.0:
                return event("rejected", "weaken needs an amount in [0, 1]")
            undo = r.weak
            r.weak = f.amount
        elif f.kind == "hold":
            r.held_in_place = True
        elif f.kind == "remove_body":
            undo = (
                r.type.name,
                tuple(r.body.position),
                math.degrees(r.body.angle),
                dict(r.disabled),
            )
            self.remove_robot(f.robot)
        self._faults[f.id] = (f, undo)
        return event("applied")

    def _object_fault(self, f: WorldFault, event: Callable[[str, str], WorldEvent]) -> WorldEvent:
        if f.kind == "add_object":
            like = self.objects.get(f.like)
            if like is None or not f.object or f.position is None:
                return event("rejected", "add_object needs object, position and like (an object)")
            if f.object in self.objects:
                return event("rejected", f"there is an object {f.object!r} already")
            x, y = f.position
            if not (0.0 <= x <= self.spec.arena.width and 0.0 <= y <= self.spec.arena.height):
                return event("rejected", "position outside the arena")
            spec = msgspec.structs.replace(
                like.spec, name=f.object, position=(x, y), heading=f.heading
            )
            self._add_object(spec)
            self._faults[f.id] = (f, None)
            return event("applied", f"{f.object} like {f.like} at {f.position}")
        o = self.objects.get(f.object)
        if o is None or o.spec.static:
            return event("rejected", f"no movable object {f.object!r} in the world")
        for r in self.robots.values():
            if r.held is o:
                self._release(r)
        self._remove_object(f.object)
        pos = (o.body.position.x, o.body.position.y)
        undo = msgspec.structs.replace(o.spec, position=pos, heading=math.degrees(o.body.angle))
        self._faults[f.id] = (f, undo)
        return event("applied", f"{f.object} removed")

    def _remove_object(self, name: str) -> None:
        o = self.objects.pop(name)
        extra = [c for c in self.space.constraints if o.body in (c.a, c.b)]
        self.space.remove(*extra, o.shape, *(() if o.spec.static else (o.body,)))

    def heal(self, ids: tuple[str, ...] = ()) -> list[WorldEvent]:
        names = list(ids) or list(self._faults)
        events = []
        for fid in names:
            entry = self._faults.pop(fid, None)
            if entry is None:
                continue
            f, undo = entry
            r = self.robots.get(f.robot)
            if f.kind == "add_object" and f.object in self.objects:
                for holder in self.robots.values():
                    if holder.held is self.objects[f.object]:
                        self._release(holder)
                self._remove_object(f.object)
            elif f.kind == "remove_object" and isinstance(undo, WorldObject):
                if undo.name not in self.objects:
                    self._add_object(undo)
            elif f.kind == "add_body" and r is not None:
                self.remove_robot(f.robot)
            elif f.kind == "remove_body" and r is None and isinstance(undo, tuple):
                body_type, pos, heading, disabled = undo
                back = self.add_robot(f.robot, body_type, pos, heading)
                back.disabled = disabled
                back.sensors_changed()
            elif r is not None:
                if f.kind == "sensor_off":
                    r.disabled = {k: v for k, v in r.disabled.items() if v != fid}
                    r.sensors_changed()
                elif f.kind == "sensor_noise":
                    r.noise[f.sensor] = r.noise.get(f.sensor, 0.0) - f.amount
                    if abs(r.noise[f.sensor]) < 1e-12:
                        del r.noise[f.sensor]
                elif f.kind == "weaken" and isinstance(undo, float):
                    r.weak = undo
                elif f.kind == "hold":
                    r.held_in_place = any(
                        g.kind == "hold" and g.robot == f.robot for g, _ in self._faults.values()
                    )
            events.append(
                WorldEvent(
                    sim_time=self.sim_time, event="healed", fault=fid, kind=f.kind, robot=f.robot
                )
            )
        return events

    def _spare(self, robot_id: str) -> RobotSpec | None:
        try:
            return self.spec.robot(robot_id)
        except KeyError:
            return None


def _in_rect(
    p: pymunk.Vec2d | tuple[float, float], center: tuple[float, float], size: tuple[float, float]
) -> bool:
    return abs(p[0] - center[0]) <= size[0] / 2 and abs(p[1] - center[1]) <= size[1] / 2
