"""A mission whose one behavior raises mid-run: what a bug in a behavior looks like to
the runtime (tests/test_crashes.py)."""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="toy_crash",
    root=Path(__file__).parent,
    description="a scout whose behavior raises at a set sim time",
    worlds={"crash_arena": "world.toml"},
    modules=("crashing_mission.behaviors",),
)
