"""Parameter validation: every bad value is named with what was expected."""

from __future__ import annotations

import math
from typing import Any

import msgspec
import pytest

from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import TeammateParams, robot_params
from alliance_net.errors import ConfigError
from tests.helpers import behavior_set, robot


def raw(**changes: Any) -> dict[str, Any]:
    data: dict[str, Any] = msgspec.to_builtins(robot(behavior_set("a"), behavior_set("b")))
    for path, value in changes.items():
        node = data
        keys = path.split("__")
        for key in keys[:-1]:
            node = node[int(key)] if key.isdigit() else node[key]
        node[keys[-1]] = value
    return data


def test_valid_parameters_round_trip() -> None:
    p = robot_params(raw(), "mission.toml")
    assert p.robot == "r1"
    assert p.behavior_set("b").lambda_ == 1000.0
    assert robot_params(p) == p


@pytest.mark.parametrize(
    ("changes", "field", "expected"),
    [
        ({"behavior_sets__0__delta_fast": 0.5}, "behavior_sets[0].delta_fast", "greater than"),
        ({"behavior_sets__1__delta_slow": -1.0}, "behavior_sets[1].delta_slow", "> 0.0"),
        ({"rho": 0.0}, "rho", "> 0.0"),
        ({"tau": -2.0}, "tau", "> 0.0"),
        ({"theta": math.inf}, "theta", "finite"),
        ({"behavior_sets__0__psi": math.inf}, "behavior_sets[0].psi", "finite"),
        ({"behavior_sets__0__task": "nope"}, "behavior_sets[0].task", "mission's tasks"),
        ({"behavior_sets__1__name": "a"}, "behavior_sets[1].name", "duplicate"),
        ({"teammates": ["r2", "r1"]}, "teammates", "itself"),
        ({"behavior_sets__0__lambda": "long"}, "behavior_sets[0].lambda", "Expected `float`"),
        ({"behavior_sets__0__colour": "red"}, "behavior_sets[0].colour", "no such field"),
        ({"behavior_sets": []}, "behavior_sets", "at least one"),
    ],
)
def test_invalid_values_name_the_field(changes: dict[str, Any], field: str, expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        robot_params(raw(**changes), "fleet/mission.toml")
    err = info.value
    assert err.source == "fleet/mission.toml"
    assert err.field == field
    assert expected in err.expected
    assert str(err).startswith(f"fleet/mission.toml: {field}: ")


def test_unknown_teammate_override_is_rejected() -> None:
    data = raw()
    data["behavior_sets"][0]["teammates"] = {"r9": {"phi": 3.0}}
    with pytest.raises(ConfigError, match=r"behavior_sets\[0\]\.teammates\.r9: one of the robot's"):
        robot_params(data)


def test_teammate_delta_slow_must_stay_below_delta_fast() -> None:
    bs = behavior_set("a", teammates={"r2": TeammateParams(delta_slow=5.0)})
    with pytest.raises(ConfigError, match=r"teammates\.r2\.delta_slow"):
        MotivationCore(robot(bs))


def test_missing_field_is_named() -> None:
    data = raw()
    del data["tau"]
    with pytest.raises(ConfigError) as info:
        robot_params(data, "m.toml")
    assert info.value.field == "tau"


def test_core_validates_structs_built_in_code() -> None:
    with pytest.raises(ConfigError, match="delta_fast"):
        MotivationCore(robot(behavior_set(delta_fast=1.0, delta_slow=1.0)))
