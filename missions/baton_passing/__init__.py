"""Cooperative baton passing (the baton passing paper).

Batons go from a start, where a human hands them out one at a time, to a bin, across
barriers that divide the area into bays. A robot in each bay takes a baton from the robot
of the bay before, across the barrier at its docking station, and hands it on across the
next: the message language of the baton passing paper (``D dock height``, ``G dock``, ``R dock``,
``A bay``) as mission events. A robot that heard no recent ``A`` for the next bay carries
its baton round the barrier instead; a robot beyond the number of bays moves into a bay
nobody has announced for a while. The package ships the mission file, its worlds (three
robots and a spare; two robots), the behavior sets (:mod:`.behaviors`), the scenario
checks (:mod:`.checks`), the world feature that hands batons out (:mod:`.world_parts`)
and three experiments as scenarios.
"""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="baton_passing",
    root=Path(__file__).parent,
    description=(
        "a relay of robots hands batons over barriers from the start to a bin"
        " (the baton passing paper)"
    ),
    worlds={"baton_passing": "world.toml", "baton_pair": "world_pair.toml"},
    modules=("missions.baton_passing.behaviors",),
    world_parts=("missions.baton_passing.world_parts",),
    checks="missions.baton_passing.checks",
    status_keys=("bin.delivered", "bin.total"),
    default_scenario="baton_relay",
    labels={"bay-1": "B1", "bay-2": "B2", "bay-3": "B3"},
)
