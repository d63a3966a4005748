"""A mission as the robot agent needs it: the file (:mod:`alliance_net.mission`), with every
behavior set and competence it names registered.

The behavior sets and competences of every installed mission package are registered
first (:func:`alliance_net.missions.import_all`), so a mission file of one's own may use
any of them.
"""

from __future__ import annotations

from alliance_net.errors import ConfigError
from alliance_net.mission import Mission, load_mission_file, type_field
from alliance_net.missions import import_all
from robot_agent.arguments import robot_args
from robot_agent.behavior import BEHAVIORS, COMPETENCES, blackboard_for

__all__ = ["Mission", "check_names", "load_mission"]


def check_names(mission: Mission) -> Mission:
    """Every behavior and competence the mission names must be registered, and every
    robot's arguments must decode into the types its behaviors declare."""
    source = mission.source
    for tname, t in mission.types.items():
        where = type_field(tname)
        for i, s in enumerate(t.behavior_sets):
            if s.behavior not in BEHAVIORS:
                raise ConfigError(
                    source,
                    f"{where}.behavior_sets[{i}].behavior",
                    f"one of the registered behaviors {sorted(BEHAVIORS)}, not {s.behavior!r}",
                )
        for i, c in enumerate(t.competences):
            if c not in COMPETENCES:
                raise ConfigError(
                    source,
                    f"{where}.competences[{i}]",
                    f"one of the registered competences {sorted(COMPETENCES)}, not {c!r}",
                )
    for robot in mission.robots:
        classes = {s.name: BEHAVIORS[s.behavior] for s in mission.sets_of(robot)}
        try:
            board = blackboard_for(classes)
        except ValueError as exc:
            raise ConfigError(source, type_field(mission.bodies[robot]), str(exc)) from None
        robot_args(mission, robot, classes, board)
    return mission


def load_mission(name_or_path: str, world: str | None = None) -> Mission:
    """A mission file, or the name of an installed mission, ready for an agent (``world``:
    another world than the file's own)."""
    import_all()
    return check_names(load_mission_file(name_or_path, world))
