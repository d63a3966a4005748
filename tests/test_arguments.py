"""Typed behavior arguments: merged from the mission file, decoded into each behavior's
``Args`` Struct before any process starts, refused with the field's path when wrong."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, Literal

import msgspec
import pytest

from alliance_net.errors import ConfigError
from alliance_net.mission import NEVER, mission_from_data
from robot_agent.arguments import ArgsDeprecationWarning, robot_args
from robot_agent.behavior import BehaviorSet, Blackboard, Context, Step, behavior
from robot_agent.mission import check_names

WORLD = """
name = "args_arena"
[arena]
width = 4.0
height = 3.0
[[robots]]
id = "a"
body = "Nomad"
position = [1.0, 1.0]
[[robots]]
id = "b"
body = "Nomad"
position = [2.0, 1.0]
"""


class SweepArgs(msgspec.Struct, kw_only=True, frozen=True):
    corner: tuple[float, float]
    speed: float = 0.2
    legs: list[float] = msgspec.field(default_factory=list)


class BoardArgs(msgspec.Struct, kw_only=True, frozen=True):
    recheck: float = 150.0
    side: Literal["left", "right"] = "left"


class Board(Blackboard):
    Args = BoardArgs


@behavior("args-test-sweep")
class Sweep(BehaviorSet):
    Args = SweepArgs
    args: SweepArgs
    blackboard = Board

    def applicable(self, ctx: Context[Board]) -> bool:
        return True

    def step(self, ctx: Context[Board]) -> Step:
        return Step.running(ctx.drive(self.args.speed))


@behavior("args-test-untyped")
class Untyped(BehaviorSet):
    def applicable(self, ctx: Context[Any]) -> bool:
        return bool(self.args.get("go", True))


def mission(tmp_path: Path, sets: str, extra: str = "", defaults: str = "") -> Any:
    world = tmp_path / "world.toml"
    world.write_text(WORLD)
    text = f"""
name = "args_test"
world = "{world}"
theta = 10.0
[robot_types.Nomad]
rho = 2.0
tau = 5.0
competences = []
defaults = {{ wait_fast = 1.0, wait_slow = 5.0, phi = 10.0, psi = 60.0, lambda = 120.0{defaults} }}
{sets}
{extra}
"""
    import tomllib

    source = tmp_path / "mission.toml"
    source.write_text(text)
    return mission_from_data(tomllib.loads(text), str(source))


SWEEP = """
[[robot_types.Nomad.behavior_sets]]
name = "sweep"
task = "sweep"
behavior = "args-test-sweep"
args = { corner = [1.0, 2.5], legs = [1.0, 2.0] }
"""


def decoded(m: Any, robot: str) -> Any:
    return robot_args(m, robot, {"sweep": Sweep}, Board)


def test_a_sets_arguments_decode_into_its_struct_with_lists_and_points(tmp_path: Path) -> None:
    sets = SWEEP.replace('task = "sweep"', 'task = "sweep-{side}"')
    extra = '[robot_args.a]\nside = "right"\nrecheck = 90.0\n[robot_args.b]\nside = "left"'
    m = mission(tmp_path, sets, extra)
    assert m.robot_params("a").behavior_sets[0].task == "sweep-right"
    a = decoded(m, "a")
    sweep = a.sets["sweep"]
    assert isinstance(sweep, SweepArgs)
    assert sweep.corner == (1.0, 2.5) and sweep.legs == [1.0, 2.0] and sweep.speed == 0.2
    # the blackboard sees the type's defaults under the robot's own arguments
    assert a.board == BoardArgs(recheck=90.0, side="right")
    assert decoded(m, "b").board == BoardArgs(side="left")


def test_the_types_defaults_reach_the_blackboard(tmp_path: Path) -> None:
    # the hazardous waste mission's bug: recheck in the defaults never reached Site.start
    m = mission(tmp_path, SWEEP, defaults=", args = { recheck = 42.0 }")
    assert decoded(m, "a").board.recheck == 42.0


def test_a_sets_own_value_wins_over_the_robots_and_the_defaults(tmp_path: Path) -> None:
    sets = SWEEP.replace("legs = [1.0, 2.0]", "speed = 0.5")
    m = mission(tmp_path, sets, "[robot_args.a]\nspeed = 0.1", defaults=", args = { speed = 0.3 }")
    assert decoded(m, "a").sets["sweep"].speed == 0.5
    m = mission(tmp_path, SWEEP, "[robot_args.a]\nspeed = 0.1", defaults=", args = { speed = 0.3 }")
    assert decoded(m, "a").sets["sweep"].speed == 0.1
    assert decoded(m, "b").sets["sweep"].speed == 0.3


@pytest.mark.parametrize(
    ("sets", "extra", "field", "expected"),
    [
        (
            SWEEP.replace("legs =", "sped = 0.3, legs ="),
            "",
            "robot_types.Nomad.behavior_sets[0].args.sped",
            "an argument of behavior 'args-test-sweep': one of ['corner', 'legs', 'speed']",
        ),
        (
            SWEEP,
            "[robot_args.a]\nrechek = 3.0",
            "robot_args.a.rechek",
            "an argument some part of robot 'a' takes",
        ),
        (
            SWEEP.replace("[1.0, 2.5]", '"one, two"'),
            "",
            "robot_types.Nomad.behavior_sets[0].args.corner",
            "Expected `array`, got `str`",
        ),
        (
            SWEEP.replace("corner = [1.0, 2.5], ", ""),
            "",
            "robot_types.Nomad.behavior_sets[0].args.corner",
            "a value (the field is required)",
        ),
        (
            SWEEP,
            '[robot_args.a]\nside = "middle"',
            "robot_args.a.side",
            "one of ['left', 'right'], not 'middle'",
        ),
        (
            SWEEP,
            '[robot_args.a]\nrecheck = "soon"',
            "robot_args.a.recheck",
            "Expected `float`, got `str`",
        ),
    ],
)
def test_a_wrong_argument_is_refused_with_its_field_path(
    tmp_path: Path, sets: str, extra: str, field: str, expected: str
) -> None:
    m = mission(tmp_path, sets, extra)
    with pytest.raises(ConfigError) as err:
        check_names(m)
    assert err.value.field == field
    assert expected in err.value.expected
    assert str(tmp_path / "mission.toml") in str(err.value)


def test_an_untyped_set_gets_a_dict_with_a_deprecation_warning(tmp_path: Path) -> None:
    sets = """
[[robot_types.Nomad.behavior_sets]]
name = "loose"
task = "loose"
behavior = "args-test-untyped"
args = { go = true, anything = 3 }
"""
    m = mission(tmp_path, sets)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        a = robot_args(m, "a", {"loose": Untyped}, Blackboard)
    assert a.sets["loose"] == {"robot": "a", "go": True, "anything": 3}
    assert any(issubclass(w.category, ArgsDeprecationWarning) for w in caught)
    assert isinstance(a.board, dict)


def test_inf_says_never_for_a_wait_phi_psi_and_lambda(tmp_path: Path) -> None:
    sets = SWEEP.replace(
        'behavior = "args-test-sweep"',
        'behavior = "args-test-sweep"\nwait_slow = inf\nphi = inf\npsi = inf\nlambda = inf',
    )
    m = mission(tmp_path, sets)
    p = m.robot_params("a").behavior_sets[0]
    assert p.phi == p.psi == p.lambda_ == NEVER
    assert 0.0 < p.delta_slow == 10.0 / NEVER
    assert all(math.isfinite(v) for v in (p.delta_fast, p.delta_slow))
