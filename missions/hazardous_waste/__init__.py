"""Hazardous waste cleanup (Parker, "ALLIANCE: An Architecture for Fault Tolerant
Multi-Robot Cooperation", IEEE T-RA 1998, section IV).

GREEN, BLUE and GOLD, three R-2s with grippers, start at a room's entrance. They must find
where the two spills and the goal are, carry every spill object to the goal, and report
the team's progress at the entrance every few minutes. BLUE's side IRs are dead. The
package ships the mission file, its world, the behavior sets (:mod:`.behaviors`), the
scenario checks (:mod:`.checks`), the four experiments of the paper as scenarios, and the
L-ALLIANCE knowledge the team learned over earlier trials (``knowledge/``).
"""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="hazardous_waste",
    root=Path(__file__).parent,
    description=(
        "GREEN, BLUE and GOLD find two spills, carry them to the goal, report (Parker 1998)"
    ),
    worlds={"hazardous_waste": "world.toml"},
    modules=("missions.hazardous_waste.behaviors",),
    checks="missions.hazardous_waste.checks",
    status_keys=("spill.delivered", "spill.total"),
    default_scenario="waste_nofault",
    knowledge="knowledge",
    labels={
        "find-locations-methodical": "FLM",
        "find-locations-wander": "FLW",
        "move-spill-left": "MS(L)",
        "move-spill-right": "MS(R)",
        "report-progress": "RP",
    },
)
