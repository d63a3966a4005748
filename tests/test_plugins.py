"""Missions are plug-ins: a package this repository has never heard of, installed onto a
temporary path with its own entry point, is listed and runs like a shipped one.

The package (tests/plugin_mission/toy_mission) is copied to a temporary directory beside a
``.dist-info`` that declares its ``alliance.missions`` entry point, which is how pip lays
out an installed distribution; every process of the fleet finds it through PYTHONPATH.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fleet_helpers import assert_no_fleet_process_left, fleet_name

HERE = Path(__file__).parent / "plugin_mission"


@pytest.fixture
def site(tmp_path: Path) -> Path:
    root = tmp_path / "site"
    shutil.copytree(HERE / "toy_mission", root / "toy_mission")
    info = root / "toy_mission-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-mission\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[alliance.missions]\ntoy_goal = toy_mission:MISSION\n")
    return root


def alliance(site: Path, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run(
        [sys.executable, "-m", "alliance_app", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        env=env,
    )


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
