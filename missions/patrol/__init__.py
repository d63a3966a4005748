"""Patrol (the ROS implementation of ALLIANCE: the ROS paper, section V).

Three robots share a room's patrol: one follows its walls all the way round
(``boundary-patrol``), one wanders its left half and one its right half, each for a set
distance (``wander-left-side``, ``wander-right-side``). Once all three are done, one robot
goes to the report area and publishes the report (``report``), which completes the
mission. The package ships the mission file, its world, the behavior sets
(:mod:`.behaviors`), the scenario checks (:mod:`.checks`) and the paper's three experiments
as scenarios.
"""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="patrol",
    root=Path(__file__).parent,
    description=(
        "three robots patrol a room's boundary and both halves, then report (the ROS paper)"
    ),
    worlds={"patrol": "world.toml"},
    modules=("missions.patrol.behaviors",),
    checks="missions.patrol.checks",
    status_keys=("left.distance", "right.distance", "report.reported"),
    default_scenario="patrol_nofault",
    labels={
        "boundary-patrol": "BP",
        "wander-left-side": "WL",
        "wander-right-side": "WR",
        "report": "RE",
    },
)
