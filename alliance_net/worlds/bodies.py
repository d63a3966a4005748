"""Robot body types: footprint, drive, gripper and sensor suite.

The built-in types follow the robots of the papers: the IS Robotics R-2 (differential
drive, parallel-jaw gripper with break-beam, front, finger and side IRs, bump sensors;
seeds 000 and 001), the legged Genghis-II (slow, a weak pusher, whiskers, no gripper;
seed 001) and the Nomad (larger, faster, a ring of IRs; seed 002). Figures not given in
the papers are plausible values, marked as such in the README.
"""

from __future__ import annotations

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
    push_force: Positive
    """Largest force the drive exerts, N (what it can push against)."""
    turn_torque: Positive = 5.0
    gripper: bool = False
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


def _r2() -> BodyType:
    half_l, half_w = 0.175, 0.125
    rays = (
        IrRay("front:left", 15.0, (half_l, 0.06), 0.5),
        IrRay("front:right", -15.0, (half_l, -0.06), 0.5),
        IrRay("finger:left", 0.0, (half_l + 0.05, 0.05), 0.2),
        IrRay("finger:right", 0.0, (half_l + 0.05, -0.05), 0.2),
        IrRay("side:left:front", 90.0, (0.1, half_w), 0.5),
        IrRay("side:left:rear", 90.0, (-0.1, half_w), 0.5),
        IrRay("side:right:front", -90.0, (0.1, -half_w), 0.5),
        IrRay("side:right:rear", -90.0, (-0.1, -half_w), 0.5),
    )
    return BodyType(
        name="R-2",
        length=0.35,
        width=0.25,
        mass=3.0,
        max_speed=0.3,
        push_force=30.0,
        turn_torque=6.0,
        gripper=True,
        sensors=Sensors(rate=10.0, ir=rays, bump=True, beam=True),
    )


def _genghis() -> BodyType:
    rays = (
        IrRay("whisker:left", 20.0, (0.175, 0.08), 0.12, 0.05),
        IrRay("whisker:right", -20.0, (0.175, -0.08), 0.12, 0.05),
    )
    return BodyType(
        name="Genghis-II",
        length=0.35,
        width=0.25,
        mass=1.0,
        max_speed=0.06,
        push_force=26.0,
        turn_torque=2.0,
        gripper=False,
        sensors=Sensors(rate=5.0, ir=rays, bump=True, beam=False, position_noise=0.05),
    )


def _nomad() -> BodyType:
    rays = tuple(IrRay(f"ring:{i}", i * 360.0 / 16, (0.0, 0.0), 0.8) for i in range(16))
    return BodyType(
        name="Nomad",
        length=0.5,
        width=0.5,
        mass=20.0,
        max_speed=0.6,
        push_force=120.0,
        turn_torque=30.0,
        gripper=True,
        sensors=Sensors(rate=10.0, ir=rays, bump=True, beam=True),
    )


BUILTIN_BODY_TYPES: dict[str, BodyType] = {b.name: b for b in (_r2(), _genghis(), _nomad())}
