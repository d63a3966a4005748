"""The hazardous waste mission's typed arguments: what its mission file gives each set and
the blackboard, what is refused, and the sets built by hand with dicts as before."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from alliance_net.errors import ConfigError
from alliance_net.messages import Pose, SensorFrame
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES
from missions.hazardous_waste.behaviors import (
    FindLocationsMethodical,
    FindLocationsMethodicalArgs,
    FindLocationsWander,
    FindLocationsWanderArgs,
    MoveSpill,
    MoveSpillArgs,
    ReportProgress,
    ReportProgressArgs,
    Site,
    SiteArgs,
)
from robot_agent.arguments import RobotArgs, robot_args
from robot_agent.behavior import BEHAVIORS, Context, blackboard_for
from robot_agent.mission import Mission, load_mission

SHIPPED = Path(__file__).parent.parent / "missions" / "hazardous_waste" / "mission.toml"


def variant(tmp_path: Path, old: str = "", new: str = "", extra: str = "") -> Mission:
    """The shipped mission file with ``old`` replaced by ``new`` and ``extra`` appended."""
    text = SHIPPED.read_text()
    if old:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "mission.toml"
    path.write_text(text + extra)
    return load_mission(str(path))


def decoded(m: Mission, robot: str) -> RobotArgs:
    classes = {s.name: BEHAVIORS[s.behavior] for s in m.sets_of(robot)}
    return robot_args(m, robot, classes, blackboard_for(classes))


def _context(args: Any) -> Context[Site]:
    frame = SensorFrame(robot="green", seq=1, sim_time=0.1, pose=Pose(2.5, 0.5, 0.0))
    return Context(
        robot="green",
        now=0.1,
        frame=frame,
        ir={},
        body=BUILTIN_BODY_TYPES["R-2"],
        board=Site(),
        args=args,
        emit=lambda _k, _d: None,
        heard=lambda _t, _w: [],
        tick=1,
    )


def test_the_shipped_mission_file_decodes_into_every_sets_args() -> None:
    m = load_mission("hazardous_waste")
    for robot in m.robots:
        a = decoded(m, robot)
        assert a.board == SiteArgs(recheck=150.0)
        assert a.sets == {
            "find-locations-methodical": FindLocationsMethodicalArgs(speed=0.2, max_time=240.0),
            "find-locations-wander": FindLocationsWanderArgs(speed=0.2, max_time=240.0, leg=30.0),
            "move-spill-left": MoveSpillArgs(site="left", speed=0.2),
            "move-spill-right": MoveSpillArgs(site="right", speed=0.2),
            "report-progress": ReportProgressArgs(
                report_lead=40.0, speed=0.2, report_interval=90.0
            ),
        }


def test_recheck_in_the_types_defaults_reaches_the_blackboard(tmp_path: Path) -> None:
    """Site.start read recheck from the robot's robot_args only, and the mission gives it
    in the type's defaults: it never reached the blackboard."""
    m = variant(tmp_path, "recheck = 150.0", "recheck = 42.0")
    board = Site()
    board.start(_context(decoded(m, "green").board))
    assert board.recheck == 42.0


def test_a_robots_own_arguments_beat_the_defaults_and_a_sets_own_beat_both(
    tmp_path: Path,
) -> None:
    m = variant(
        tmp_path, extra="\n[robot_args.blue]\nspeed = 0.3\nmax_time = 100.0\nrecheck = 60\n"
    )
    blue, gold = decoded(m, "blue"), decoded(m, "gold")
    assert blue.board.recheck == 60.0 and gold.board.recheck == 150.0
    assert blue.sets["move-spill-left"].speed == 0.3 and gold.sets["move-spill-left"].speed == 0.2
    assert blue.sets["find-locations-wander"].max_time == 240.0  # the set's own max_time


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("recheck = 150.0", "rechek = 150.0", 'robot_types."R-2".defaults.args.rechek'),
        ("max_time = 240.0, leg", "max_tim = 240.0, leg", ".behavior_sets[1].args.max_tim"),
        ('args = { site = "right" }', 'args = { site = "middle" }', ".behavior_sets[3].args.site"),
        ("report_lead = 40.0", 'report_lead = "soon"', ".defaults.args.report_lead"),
    ],
)
def test_a_misspelled_or_wrong_argument_is_refused_with_its_path(
    tmp_path: Path, old: str, new: str, field: str
) -> None:
    with pytest.raises(ConfigError) as err:
        variant(tmp_path, old, new)
    assert field in str(err.value)


def test_sets_built_with_a_dict_of_arguments_as_before() -> None:
    """A set built by hand with a dict (a test, a tool) decodes it: keys it does not take
    are left alone, and a number may be a string, as float() took it."""
    move = MoveSpill("m", "move-spill-right", {"site": "right", "speed": "0.3", "other": 1})
    assert move.args == MoveSpillArgs(site="right", speed=0.3)
    assert (move.site, move.other, move.half) == ("right", "left", (0.6, 0.5))
    assert MoveSpill("m", "move-spill-left", {}).site == "left"
    with pytest.raises(ValueError, match="site"):
        MoveSpill("m", "t", {"site": "middle"})
    with pytest.raises(ValueError, match="site"):
        MoveSpill("m", "t", MoveSpillArgs(site="middle"))  # type: ignore[arg-type]
    assert FindLocationsMethodical("f", "find-locations", {"gap": 0.2}).args.gap == 0.2
    wander = FindLocationsWander("f", "find-locations", {"leg": 10})
    assert wander.args == FindLocationsWanderArgs(leg=10.0)
    report = ReportProgress("r", "report-progress", {"report_lead": 30.0})
    assert report.args == ReportProgressArgs(report_lead=30.0)
    board = Site()
    board.start(_context({"recheck": 75.0}))
    assert board.recheck == 75.0
    board.start(_context({}))
    assert board.recheck == 150.0
