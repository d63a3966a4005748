"""Missions are plug-ins: a package this repository has never heard of, installed onto a
temporary path with its own entry point, is listed and runs like a shipped one; so does
one written against the API before typed arguments (tests/plugin_site.py installs them).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.fleet_helpers import assert_no_fleet_process_left, fleet_name
from tests.plugin_site import alliance, install


@pytest.fixture
def site(tmp_path: Path) -> Path:
    return install(tmp_path / "site")


def test_an_installed_mission_is_listed_with_its_robot_types_and_scenarios(site: Path) -> None:
    out = alliance(site, "missions")
    assert out.returncode == 0, out.stderr
    assert "box_pushing:" in out.stdout
    toy = out.stdout[out.stdout.index("toy_goal:") :]
    assert "robot type Nomad: robots scout; behavior sets go-to-goal" in toy
    assert "scenarios: toy_nofault" in toy
    listed = alliance(site, "chaos", "--list")
    assert "toy_nofault" in listed.stdout and "box_seize" in listed.stdout


def test_an_installed_mission_is_unknown_without_its_entry_point(tmp_path: Path) -> None:
    out = alliance(tmp_path, "up", "toy_goal")
    assert out.returncode == 2
    assert (
        "mission 'toy_goal': $: one of the shipped missions ['area_watch', 'baton_passing', 'box_pushing', 'hazardous_waste', 'patrol']"
        in out.stderr
    )


@pytest.mark.slow
def test_an_installed_mission_runs_with_alliance_up_and_its_scenario_passes(
    site: Path, tmp_path: Path
) -> None:
    out = tmp_path / "up"
    run = alliance(
        site,
        "up",
        "toy_goal",
        "--time-scale",
        "0",
        "--duration",
        "60",
        "--fleet",
        fleet_name("toy"),
        "--out",
        str(out),
        "--knowledge",
        str(tmp_path / "knowledge"),
    )
    try:
        assert run.returncode == 0, run.stdout + run.stderr
        assert "mission toy_goal: complete" in run.stdout
        verdict = json.loads((out / "verdict.json").read_text())
        assert verdict["completed"] is True
        assert sum(verdict["malformed"].values()) == 0
    finally:
        assert_no_fleet_process_left(out)
    scenario_out = tmp_path / "chaos"
    run = alliance(site, "chaos", "toy_nofault", "--out", str(scenario_out))
    try:
        assert run.returncode == 0, run.stdout + run.stderr
        assert "verdict of toy_nofault: PASSED" in run.stdout
    finally:
        assert_no_fleet_process_left(scenario_out)


def test_a_misspelled_argument_is_refused_before_anything_starts(
    site: Path, tmp_path: Path
) -> None:
    text = (site / "toy_mission" / "mission.toml").read_text()
    bad = tmp_path / "misspelled.toml"
    bad.write_text(text.replace("goal = [3.0, 1.5]", "goal = [3.0, 1.5], sped = 0.2"))
    out = tmp_path / "never"
    run = alliance(site, "up", str(bad), "--time-scale", "0", "--out", str(out))
    assert run.returncode == 2, run.stdout + run.stderr
    assert (
        f"{bad}: robot_types.Nomad.behavior_sets[0].args.sped: an argument of behavior 'toy-go-to'"
        in run.stderr
    )
    assert "one of ['goal', 'near', 'speed']" in run.stderr
    assert not out.exists()  # refused before any process (or run directory) was made
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(text.replace("goal = [3.0, 1.5]", 'goal = "the corner"'))
    run = alliance(site, "up", str(wrong), "--time-scale", "0", "--out", str(out))
    assert run.returncode == 2
    assert "behavior_sets[0].args.goal: Expected `array`, got `str`" in run.stderr


@pytest.mark.slow
def test_a_plugin_written_before_typed_arguments_still_passes(site: Path, tmp_path: Path) -> None:
    out = tmp_path / "legacy"
    run = alliance(site, "chaos", "legacy_nofault", "--out", str(out), "--no-report")
    try:
        assert run.returncode == 0, run.stdout + run.stderr
        assert "verdict of legacy_nofault: PASSED" in run.stdout
    finally:
        assert_no_fleet_process_left(out)
    # at most a warning, which says what to change
    assert "ArgsDeprecationWarning: behavior 'legacy-go-to'" in run.stderr
    assert "declare them as a msgspec Struct" in run.stderr
