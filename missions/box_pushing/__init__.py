"""Cooperative box pushing (Parker, "Adaptive Heterogeneous Multi-Robot Teams", ORNL).

Two R-2s push a long box across the room, one at each end; a Genghis-II can take an R-2's
place. The package ships the mission file, its world, the behavior sets
(:mod:`.behaviors`), the scenario checks (:mod:`.checks`) and the experiments of the paper
as scenarios.
"""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="box_pushing",
    root=Path(__file__).parent,
    description="two R-2s push a long box across the room, one at each end (Parker, ORNL)",
    worlds={"box_pushing": "world.toml"},
    modules=("missions.box_pushing.behaviors",),
    checks="missions.box_pushing.checks",
    status_keys=("box.displacement", "box.heading_error"),
    default=True,
    default_scenario="box_seize",
)
