"""World parts: the objectives and features a world file may name, registered by kind.

The world knows no mission. Everything in a world beyond its arena, barriers, zones,
objects and robots is a part of a kind some module registered:

- an **objective** (``[[objectives]]``, by its ``kind``) measures the mission's progress
  and says when the mission is complete (the ground truth); the generic ones (displace,
  deliver, coverage, travel, report) are in :mod:`alliance_net.worlds.objectives`;
- a **feature** (a top-level table of the world file named by the feature) is anything
  else the world does: the people at a relay's start who hand objects out are one
  mission's feature, in that mission's own package.

A kind is a msgspec Struct of the fields the world file gives it, decorated with
:func:`objective` or :func:`feature`; its :meth:`PartSpec.part` makes the part the world
server runs, which acts on the world only through :class:`WorldView` (no physics engine
in sight). A mission package names the modules that register its kinds in its
``world_parts`` (:class:`~alliance_net.missions.MissionPackage`): they are imported
before any world file is read, in every process.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar

import msgspec

from alliance_net.worlds.spec import Name

if TYPE_CHECKING:
    from alliance_net.worlds.spec import WorldObject, WorldSpec

Point = tuple[float, float]


class ObjectView(Protocol):
    """An object in the world, as a part sees it."""

    @property
    def spec(self) -> WorldObject: ...

    @property
    def position(self) -> Point: ...

    @property
    def angle(self) -> float:
        """Its heading, radians."""
        ...

    @property
    def start(self) -> Point:
        """Where it was when it came into the world."""
        ...

    @property
    def start_angle(self) -> float: ...

    @property
    def holders(self) -> list[str]:
        """The robots whose grippers hold it, first grasp first."""
        ...

    @property
    def loose_since(self) -> float:
        """The sim time since when nobody holds it."""
        ...


class WorldView(Protocol):
    """What a part may read of the world and do to it."""

    @property
    def sim_time(self) -> float: ...

    @property
    def spec(self) -> WorldSpec: ...

    offstage: list[WorldObject]
    """Objects not in the world: those the file marks ``pending`` (not yet brought in) and
    those a part took out to bring in again, next first."""

    def robot_positions(self) -> Iterable[tuple[str, Point]]:
        """(robot, position) of every robot in the world, in the order they came."""
        ...

    def robot_position(self, robot: str) -> Point | None:
        """Where a robot is (None: not in the world)."""
        ...

    def in_zone(self, point: Point, zone: str) -> bool: ...

    def object_views(self) -> Iterable[ObjectView]:
        """The objects in the world."""
        ...

    def gripper_free(self, robot: str) -> bool:
        """The robot's gripper is open, holds nothing and has nothing between its fingers."""
        ...

    def put_in_gripper(self, robot: str, obj: WorldObject) -> None:
        """Bring ``obj`` into the world between the robot's gripper fingers, along its
        heading."""
        ...

    def take_out(self, name: str) -> WorldObject:
        """Take an object out of the world; returns its spec where it lay."""
        ...


class Part:
    """What the world server runs of one objective or feature."""

    hears_events: ClassVar[bool] = False
    """Whether it acts on the robots' mission events (then the world subscribes to them,
    and :meth:`hear` gets each)."""

    def step(self, world: WorldView) -> None:
        """After each physics step."""

    def hear(self, world: WorldView, robot: str, kind: str, sim_time: float) -> str | None:
        """A robot's mission event, as the people and referees of the world hear it (sent at
        ``sim_time``); what it met or started, in words, for the log (None: nothing)."""
        return None


class ObjectivePart(Part):
    """An objective's part: it also gives its ground truth."""

    def truth(self, world: WorldView) -> tuple[dict[str, float], bool]:
        """Its progress values (by key, without the objective's name) and whether it is met."""
        raise NotImplementedError


class PartSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of a part kind's fields, as the world file gives them."""

    def part(self) -> Part:
        """The part the world server runs."""
        raise NotImplementedError

    def check(self, world: WorldSpec, fail: Callable[[str, str], None]) -> None:
        """Refuse a part that does not fit the world: ``fail(field, expected)`` (the field
        relative to this part)."""

    def brings(self, obj: WorldObject) -> bool:
        """Whether this part brings the ``pending`` object ``obj`` into the world."""
        return False


class ObjectiveSpec(PartSpec, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of an objective kind: every one has a kind, a name and whether it is required."""

    kind: str
    name: Name = "objective"
    required: bool = True
    """Whether the mission is complete only once this objective is met (false: a measure
    of progress only, drawn and recorded)."""
    keys: ClassVar[tuple[str, ...]] = ("progress",)
    """The ground-truth values it reports, each as ``<name>.<key>``."""
    units: ClassVar[dict[str, str]] = {"progress": "%"}
    """The unit of each of its values (``m``, ``°``; ``%``: a fraction from 0 to 1, shown as
    a percentage; none: a count or a flag), for the report's axes and sentences."""

    def part(self) -> ObjectivePart:
        raise NotImplementedError


S = TypeVar("S", bound=type[PartSpec])

OBJECTIVES: dict[str, type[ObjectiveSpec]] = {}
"""Objective kind → its fields' Struct."""
FEATURES: dict[str, type[PartSpec]] = {}
"""Feature (the world file's table for it) → the Struct of one entry."""


def _register(table: dict[str, Any], what: str, name: str) -> Callable[[S], S]:
    def register(cls: S) -> S:
        known = table.get(name)
        if known is not None and known.__qualname__ != cls.__qualname__:
            raise ValueError(f"{what} {name!r} is registered twice")
        table[name] = cls
        return cls

    return register


def objective(kind: str) -> Callable[[S], S]:
    """Register an objective kind: ``@objective("displace") class Displace(ObjectiveSpec)``."""
    return _register(OBJECTIVES, "objective kind", kind)


def feature(table: str) -> Callable[[S], S]:
    """Register a feature under the name of its world file table (``[[hand_outs]]``, say)."""
    return _register(FEATURES, "world feature", table)
