"""Area watch: a team of thirty keeps watch over ten areas of a hall.

Each area is a task (``watch-a1`` to ``watch-a10``) that any robot can do: drive there,
wander in it for a while, report it watched. Thirty identical R-2s share ten tasks, so
two thirds of the team wait, ready to take an area over from a robot that dies. The
package exists to run ALLIANCE at a team size beyond the papers' (their teams had two to
five robots), with a fault storm that takes out a third of the team. It ships the mission
file, its world, the behavior set (:mod:`.behaviors`), the scenario checks
(:mod:`.checks`) and the scenarios.
"""

from __future__ import annotations

from pathlib import Path

from alliance_net.missions import MissionPackage

MISSION = MissionPackage(
    name="area_watch",
    root=Path(__file__).parent,
    description="thirty robots watch ten areas of a hall; a fault storm takes a third of them",
    worlds={"area_watch": "world.toml"},
    modules=("missions.area_watch.behaviors",),
    checks="missions.area_watch.checks",
    status_keys=tuple(f"a{k}.reported" for k in range(1, 11)),
    default_scenario="watch_nofault",
    labels={f"watch-a{k}": f"A{k}" for k in range(1, 11)},
    trial_duration=600.0,
)
