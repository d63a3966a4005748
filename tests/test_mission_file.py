"""Mission files: each thing said once (per-type defaults, waits for rates), the earlier
form still valid, and errors that name the field as the user wrote it."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from alliance_net.errors import ConfigError
from alliance_net.mission import load_mission_file, mission_from_data

EARLIER = Path(__file__).parent / "data" / "box_pushing_mission_earlier.toml"


def test_the_earlier_form_of_the_mission_file_gives_the_same_parameters() -> None:
    old, new = load_mission_file(str(EARLIER)), load_mission_file("box_pushing")
    assert old.robots == new.robots
    for robot in old.robots:
        a, b = old.robot_params(robot), new.robot_params(robot)
        assert [s.name for s in a.behavior_sets] == [s.name for s in b.behavior_sets]
        for x, y in zip(a.behavior_sets, b.behavior_sets, strict=True):
            for f in ("delta_fast", "delta_slow", "phi", "psi", "lambda_"):
                assert getattr(x, f) == pytest.approx(getattr(y, f), abs=1e-3), (robot, x.name, f)
            assert x.teammates.keys() == y.teammates.keys()
            assert x.claims_via.keys() == y.claims_via.keys()
            for k, t in x.teammates.items():
                assert t.delta_slow == pytest.approx(y.teammates[k].delta_slow, abs=1e-3)
                assert t.phi == y.teammates[k].phi
            for k, c in x.claims_via.items():
                assert c.delta_slow == pytest.approx(y.claims_via[k].delta_slow, abs=1e-3), k
                assert c.phi == y.claims_via[k].phi
        assert [s.args for s in old.sets_of(robot)] == [s.args for s in new.sets_of(robot)]


def test_a_wait_is_theta_over_the_rate() -> None:
    m = load_mission_file("box_pushing")
    sets = {s.name: s for s in m.robot_params("r2-left").behavior_sets}
    assert sets["push-left"].delta_fast == 10.0  # wait_fast = 1 s, θ = 10
    assert sets["push-left-far"].delta_fast == pytest.approx(10.0 / 3.0)
    assert sets["push-left"].delta_slow == pytest.approx(10.0 / 6.0)  # from the defaults
    assert sets["push-left"].teammates["genghis"].delta_slow == pytest.approx(10.0 / 14.0)


def _data() -> dict[str, Any]:
    return tomllib.loads(EARLIER.read_text())


def _r2_set(data: dict[str, Any], i: int = 0) -> dict[str, Any]:
    s: dict[str, Any] = data["robot_types"]["R-2"]["behavior_sets"][i]
    return s


def test_a_rate_and_its_wait_together_are_refused() -> None:
    data = _data()
    _r2_set(data)["wait_fast"] = 1.0
    with pytest.raises(ConfigError) as info:
        mission_from_data(data, "m.toml")
    assert info.value.field == 'robot_types."R-2".behavior_sets[0].wait_fast'
    assert "either delta_fast or wait_fast" in info.value.expected


def test_a_value_missing_here_and_in_the_defaults_is_named() -> None:
    data = _data()
    del _r2_set(data, 1)["psi"]
    with pytest.raises(ConfigError) as info:
        mission_from_data(data, "m.toml")
    assert info.value.field == 'robot_types."R-2".behavior_sets[1].psi'
    assert "in the type's defaults" in info.value.expected


def test_a_type_default_fills_every_set_and_a_sets_own_value_wins() -> None:
    data = _data()
    for s in data["robot_types"]["R-2"]["behavior_sets"]:
        del s["psi"]
    data["robot_types"]["R-2"]["defaults"] = {"psi": 44.0}
    _r2_set(data, 2)["psi"] = 12.0
    m = mission_from_data(data, "m.toml")
    psi = [s.psi for s in m.robot_params("r2-left").behavior_sets]
    assert psi == [44.0, 44.0, 12.0, 44.0]


@pytest.mark.parametrize(
    ("change", "field", "expected"),
    [
        (lambda d: _r2_set(d).update(psi=-1.0), 'robot_types."R-2".behavior_sets[0].psi', "> 0"),
        (
            lambda d: _r2_set(d).update(colour="red"),
            'robot_types."R-2".behavior_sets[0].colour',
            "no such field",
        ),
        (lambda d: d["robot_types"]["R-2"].pop("rho"), 'robot_types."R-2".rho', "required"),
        (
            lambda d: _r2_set(d)["slow_by_type"].update(Tank=1.0),
            'robot_types."R-2".behavior_sets[0].slow_by_type',
            "'Tank'",
        ),
    ],
)
def test_errors_name_the_field_as_written(change: Any, field: str, expected: str) -> None:
    data = _data()
    change(data)
    with pytest.raises(ConfigError) as info:
        mission_from_data(data, "m.toml")
    assert (info.value.source, info.value.field) == ("m.toml", field)
    assert expected in info.value.expected
