"""The relay's world feature: the human at the start who hands out batons.

A world file names it as a top-level table, ``[[dispensers]]``: someone at a zone who
hands the next pending object to a robot that asks. A robot standing in ``zone`` with its
gripper open and empty broadcasts a mission event of kind ``event``; ``delay`` sim
seconds after the ask (as the robot stamped it), if it is still there with its gripper
free, the object is put between its gripper's fingers. An object that lies dropped
outside the zone and outside every deliver objective's zone for ``return_after`` sim
seconds is picked up and handed out again (0: never).
"""

from __future__ import annotations

from typing import Any

import msgspec

from alliance_net.worlds.parts import Part, PartSpec, WorldView, feature
from alliance_net.worlds.spec import NonNegative, WorldObject, WorldSpec

RETURN_EVERY = 0.5
"""Sim seconds between two looks for dropped objects to take back."""


@feature("dispensers")
class Dispenser(PartSpec, frozen=True, forbid_unknown_fields=True, kw_only=True):
    zone: str
    objects: str
    """The object kind or name prefix handed out, in the order the objects are listed."""
    event: str = "ask"
    delay: NonNegative = 1.0
    return_after: NonNegative = 0.0

    def brings(self, obj: WorldObject) -> bool:
        return obj.kind == self.objects or obj.name.startswith(self.objects)

    def check(self, world: WorldSpec, fail: Any) -> None:
        zones = sorted(z.name for z in world.zones)
        if self.zone not in zones:
            fail("zone", f"one of the zones {zones}")
        mine = [o for o in world.objects if o.pending and self.brings(o)]
        if not mine:
            fail("objects", "an object kind or name prefix of pending objects")
        loose = [o.name for o in mine if not o.graspable]
        if loose:
            fail("objects", f"graspable objects (a robot is handed them): not {loose}")

    def part(self) -> Part:
        return HandOut(self)


class HandOut(Part):
    """One dispenser at work."""

    hears_events = True

    def __init__(self, spec: Dispenser) -> None:
        self.spec = spec
        self.asks: list[tuple[float, str]] = []
        """(due sim time, robot) of the asks heard and not yet answered."""
        self.handed: list[tuple[float, str, str]] = []
        """(sim time, robot, object) of every object handed out."""
        self.next_return = 0.0

    def _next(self, world: WorldView) -> WorldObject | None:
        return next((o for o in world.offstage if self.spec.brings(o)), None)

    def hear(self, world: WorldView, robot: str, kind: str, sim_time: float) -> str | None:
        d = self.spec
        p = world.robot_position(robot)
        if kind != d.event or p is None or self._next(world) is None:
            return None
        if not world.in_zone(p, d.zone):
            return None
        if not any(r == robot for _due, r in self.asks):
            # answered ``delay`` after the ask as the robot stamped it, not as it was heard:
            # the world hears an event a step or two late, and how late depends on the
            # machine (an ask heard later than that is answered at once)
            self.asks.append((sim_time + d.delay, robot))
        return f"ask at {d.zone}"

    def step(self, world: WorldView) -> None:
        if self.asks:
            self._answer(world)
        if self.spec.return_after > 0 and world.sim_time >= self.next_return:
            self._take_back(world)
            self.next_return = world.sim_time + RETURN_EVERY

    def _answer(self, world: WorldView) -> None:
        now = world.sim_time
        due = [a for a in self.asks if a[0] <= now + 1e-9]
        if not due:
            return
        self.asks = [a for a in self.asks if a not in due]
        for _, robot in due:
            p = world.robot_position(robot)
            obj = self._next(world)
            if p is None or obj is None or not world.in_zone(p, self.spec.zone):
                continue
            if not world.gripper_free(robot):
                continue
            world.offstage.remove(obj)
            world.put_in_gripper(robot, msgspec.structs.replace(obj, pending=False))
            self.handed.append((now, robot, obj.name))

    def _take_back(self, world: WorldView) -> None:
        """Objects dropped on the way (a robot died holding one, a hand-over failed) that
        have lain loose long enough go back, to be handed out again."""
        d = self.spec
        goals = [ob.zone for ob in world.spec.objectives if ob.kind == "deliver"]
        for o in list(world.object_views()):
            if o.holders or o.spec.static or not d.brings(o.spec):
                continue
            p = o.position
            if world.in_zone(p, d.zone) or any(world.in_zone(p, z) for z in goals):
                continue
            if world.sim_time - o.loose_since >= d.return_after:
                back = world.take_out(o.spec.name)
                world.offstage.insert(0, msgspec.structs.replace(back, pending=True))
