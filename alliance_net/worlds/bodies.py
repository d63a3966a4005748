"""Robot body types: footprint, drive, gripper and sensor suite.

The built-in types, the robots of the papers, are data: ``bodies.toml`` beside this
module. A world file adds its own in its ``body_types`` table.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from typing import Annotated

import msgspec

Positive = Annotated[float, msgspec.Meta(gt=0.0)]
NonNegative = Annotated[float, msgspec.Meta(ge=0.0)]


class IrRay(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One IR proximity sensor: a ray from ``offset`` (body frame: x forward, y left)."""

    name: str
    angle: float
    """Direction relative to the heading, degrees, counter-clockwise."""
    offset: tuple[float, float] = (0.0, 0.0)
    range: Positive = 0.5
    noise: NonNegative = 0.02
    """Standard deviation of the reading as a fraction of the distance (IR gets worse
    with distance: the response curve)."""


class Sensors(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    rate: Positive = 10.0
    """Sensor frames per sim second."""
    ir: tuple[IrRay, ...] = ()
    bump: bool = True
    beam: bool = False
    position_noise: NonNegative = 0.03
    """Positioning system, standard deviation (m)."""
    heading_noise: NonNegative = 2.0
    """Standard deviation (degrees)."""


class BodyType(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    name: str
    length: Positive
    width: Positive
    mass: Positive
    max_speed: Positive
    """Wheel (or leg) speed limit, m/s."""
    drive_force: Positive
    """Largest force the drive exerts, N (what the robot can shove against)."""
    turn_torque: Positive = 5.0
    gripper: bool = False
    grip_reach: NonNegative = 0.04
    """How far ahead of the body's front the gripper holds an object, m (the break-beam
    sits there)."""
    grip_span: Positive = 0.03
    """How close to that point an object must be for the beam to see it and the gripper
    to close on it, m."""
    sensors: Sensors = msgspec.field(default_factory=Sensors)

    @property
    def track(self) -> float:
        """Distance between the wheels (for differential drive)."""
        return self.width * 0.9

    def sensor_names(self) -> set[str]:
        names = {f"ir:{r.name}" for r in self.sensors.ir}
        names |= {"pose", "heading"}
        if self.sensors.bump:
            names.add("bump")
        if self.sensors.beam:
            names.add("beam")
        return names


def _catalog() -> dict[str, BodyType]:
    text = resources.files("alliance_net.worlds").joinpath("bodies.toml").read_text("utf-8")
    data = tomllib.loads(text)
    try:
        return {name: msgspec.convert({"name": name, **d}, BodyType) for name, d in data.items()}
    except msgspec.ValidationError as exc:  # a broken install, not a user's error
        raise RuntimeError(f"alliance_net/worlds/bodies.toml: {exc}") from None


BUILTIN_BODY_TYPES: dict[str, BodyType] = _catalog()
"""The body types every world knows (``bodies.toml`` beside this module)."""
