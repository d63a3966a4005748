"""A toy mission: every robot drives to a goal zone and stays there."""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="toy_legacy",
    root=Path(__file__).parent,
    description="the toy mission as written before typed arguments",
    worlds={"legacy_arena": "world.toml"},
    modules=("legacy_toy.behaviors",),
    checks="legacy_toy.checks",
    status_keys=("goal.progress",),
)
