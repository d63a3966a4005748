"""The baton passing mission's typed arguments: the map (the Relay blackboard's
LayoutArgs) and relay-bay's RelayBayArgs decoded from the mission file, the lists in both
their forms (a TOML list, or as before a string of comma-separated numbers), and a wrong
map refused when the mission is loaded, with the field's path."""

from __future__ import annotations

import copy
import tomllib
import warnings
from pathlib import Path
from typing import Any

import pytest

from alliance_net.errors import ConfigError
from alliance_net.mission import Mission, mission_from_data
from alliance_net.missions import import_all
from missions.baton_passing.behaviors import (
    Layout,
    LayoutArgs,
    Relay,
    RelayBay,
    RelayBayArgs,
)
from robot_agent.arguments import robot_args
from robot_agent.behavior import BEHAVIORS
from robot_agent.mission import check_names

SHIPPED = Path(__file__).parent.parent / "missions" / "baton_passing" / "mission.toml"
DEFAULTS = LayoutArgs()


def shipped() -> dict[str, Any]:
    with SHIPPED.open("rb") as f:
        return tomllib.load(f)


def load(**args: Any) -> Mission:
    """The shipped mission with ``args`` over its type's ``defaults.args``, checked as
    ``load_mission`` checks it (a key None: left out)."""
    import_all()
    data = copy.deepcopy(shipped())
    defaults = data["robot_types"]["Nomad"]["defaults"]["args"]
    for k, v in args.items():
        if v is None:
            defaults.pop(k, None)
        else:
            defaults[k] = v
    return check_names(mission_from_data(data, str(SHIPPED)))


def layout_of(m: Mission, robot: str = "r1") -> Layout:
    classes = {s.name: BEHAVIORS[s.behavior] for s in m.sets_of(robot)}
    decoded = robot_args(m, robot, classes, Relay)
    assert isinstance(decoded.board, LayoutArgs)
    return Layout(decoded.board)


def test_the_shipped_mission_decodes_to_the_maps_and_sets_defaults() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = load()
    assert vars(layout_of(m)) == vars(Layout(DEFAULTS)) == vars(Layout({}))
    classes = {s.name: BEHAVIORS[s.behavior] for s in m.sets_of("r1")}
    sets = robot_args(m, "r1", classes, Relay).sets
    assert sets == {f"bay-{k}": RelayBayArgs(bay=k, near=0.1) for k in (1, 2, 3)}


@pytest.mark.parametrize(
    "barriers",
    ["3.0,6.0", " 3.0 , 6.0 ,", [3.0, 6.0], [3, 6]],
    ids=["string", "string-spaced", "list", "list-of-ints"],
)
def test_the_lists_are_read_in_either_form(barriers: Any) -> None:
    assert layout_of(load(barriers=barriers)).barriers == [3.0, 6.0]


def test_one_barrier_may_be_one_number() -> None:
    lay = layout_of(load(barriers=4.5, openings="3.55", docks=[1.5]))
    assert (lay.barriers, lay.openings, lay.docks, lay.bays) == ([4.5], [3.55], [1.5], 2)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        ({"docks": [1.5]}, "robot_types.Nomad.defaults.args"),
        ({"openings": "3.55,x"}, "robot_types.Nomad.defaults.args"),
        ({"barriers": [3.0, "x"]}, "robot_types.Nomad.defaults.args.barriers[1]"),
        ({"fence": "thin"}, "robot_types.Nomad.defaults.args.fence"),
        ({"barrirs": [3.0, 6.0]}, "robot_types.Nomad.defaults.args.barrirs"),
    ],
    ids=["too-few-docks", "not-a-number", "not-a-number-in-a-list", "wrong-type", "misspelled"],
)
def test_a_wrong_map_is_refused_when_the_mission_loads(args: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as e:
        load(**args)
    assert e.value.field.startswith(field)


def test_a_sets_own_argument_must_be_one_it_takes() -> None:
    import_all()
    data = shipped()
    data["robot_types"]["Nomad"]["behavior_sets"][1]["args"] = {"bay": 2, "annouce": 1.0}
    with pytest.raises(ConfigError) as e:
        check_names(mission_from_data(data, str(SHIPPED)))
    assert e.value.field == "robot_types.Nomad.behavior_sets[1].args.annouce"


def test_near_is_still_taken_though_nothing_reads_it() -> None:
    """avoid-obstacles is started with no arguments, so the file's near has never reached
    it; a file that gives it stays valid, and one that does not is valid too."""
    assert load(near=None).robots == load().robots


def test_the_constructors_still_take_a_plain_dict() -> None:
    s = RelayBay("bay-2", "bay-2", {"bay": 2, "recent": "4", "robot": "r1"})
    assert (s.bay, s.recent, s.spare_after) == (2, 4.0, 30.0)
    assert s.args == RelayBayArgs(bay=2, recent=4.0)
    assert vars(Layout({"barriers": "3.0,6.0", "speed": 0.4})) == vars(Layout(DEFAULTS))
    with pytest.raises(ValueError, match="as many barriers"):
        Layout({"barriers": "3.0"})
