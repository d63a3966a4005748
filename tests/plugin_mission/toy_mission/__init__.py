"""A toy mission: every robot drives to a goal zone and stays there."""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="toy_goal",
    root=Path(__file__).parent,
    description="robots drive to a goal zone",
    worlds={"toy_arena": "world.toml"},
    modules=("toy_mission.behaviors",),
    checks="toy_mission.checks",
    status_keys=("goal.progress",),
)
