"""Fault semantics that cannot surprise, with real fleets: no stopped process outlives the
launcher, an interrupted run says so, fleet.json tells the truth, a restart never runs two
agents for one body, and the recorder's death is its own outcome."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from alliance_net.launcher import read_meta
from alliance_net.waiting import wait_until
from tests.fleet_helpers import assert_no_fleet_process_left, meta, running

HEAD = 'name = "t"\nmission = "box_pushing"\ntime_scale = 0.0\nseed = 4\n'


def start_chaos(scenario: Path, out: Path, *extra: str) -> subprocess.Popen[bytes]:
    """The controller as a process, its output in ``<out>.txt`` (see :func:`finished`)."""
    argv = [sys.executable, "-m", "alliance_app", "chaos", str(scenario), "--out", str(out)]
    with open(f"{out}.txt", "wb") as log:
        return subprocess.Popen(
            [*argv, *extra],
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def finished(proc: subprocess.Popen[bytes], out: Path, timeout: float = 300.0) -> str:
    proc.wait(timeout=timeout)
    return Path(f"{out}.txt").read_text()


def injected(out: Path, kind: str) -> bool:
    return any(f.get("kind") == kind for f in meta(out).get("faults", []))


def pid_of(out: Path, role: str, member: str) -> int:
    return int(
        next(
            p["pid"]
            for p in reversed(meta(out)["processes"])
            if (p["role"], p["id"]) == (role, member)
        )
    )


@pytest.mark.slow
def test_a_frozen_agent_dies_with_a_killed_launcher_and_fleet_json_says_dead(
    tmp_path: Path,
) -> None:
    scenario = tmp_path / "freeze.toml"
    scenario.write_text(
        HEAD + "duration = 3000.0\n"
        '[[faults]]\nid = "f"\nkind = "freeze"\nrobot = "r2-left"\nat = 5.0\n'
    )
    out = tmp_path / "run"
    proc = start_chaos(scenario, out)
    try:
        assert wait_until(lambda: injected(out, "sigstop"), 120.0)
        frozen = pid_of(out, "agent", "r2-left")
        with open(f"/proc/{frozen}/stat") as f:
            assert f.read().rsplit(")", 1)[1].split()[0] == "T"  # stopped
        os.killpg(proc.pid, signal.SIGKILL)  # the launcher and nothing else of the fleet
        proc.wait(timeout=30)
        assert_no_fleet_process_left(out)  # the stopped agent too
        assert meta(out)["state"] == "running"  # what the file last said ...
        assert read_meta(out)["state"] == "dead"  # ... and the truth
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.mark.slow
def test_an_interrupted_run_says_so_with_its_own_exit_status(tmp_path: Path) -> None:
    scenario = tmp_path / "long.toml"
    scenario.write_text(
        HEAD + "duration = 3000.0\n"
        '[[faults]]\nid = "k"\nkind = "kill"\nrobot = "r2-left"\nat = 5.0\n'
        '[[expect]]\nkind = "mission_complete"\n'
    )
    out = tmp_path / "run"
    proc = start_chaos(scenario, out)
    assert wait_until(lambda: injected(out, "kill"), 120.0)
    proc.send_signal(signal.SIGTERM)
    text = finished(proc, out, 120.0)
    assert proc.returncode == 3, text
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["interrupted"] is True and verdict["passed"] is False
    assert "interrupted" in text
    assert read_meta(out)["state"] == "stopped"
    assert_no_fleet_process_left(out)


@pytest.mark.slow
def test_a_restart_of_a_running_agent_kills_it_first(tmp_path: Path) -> None:
    """A drawn robot (not refused at load time) whose agent still runs: killed, logged,
    then started again; never two agents for one body."""
    scenario = tmp_path / "restart.toml"
    scenario.write_text(
        HEAD + "duration = 20.0\n"
        '[[faults]]\nid = "r"\nkind = "restart"\nat = 2.0\n'
        'repeat = { every = 5.0, count = 1, robots = ["r2-left"] }\n'
    )
    out = tmp_path / "run"
    proc = start_chaos(scenario, out)
    text = finished(proc, out)
    assert proc.returncode == 0, text
    assert "whose agent still ran: killed it first" in text
    lefts = [p for p in meta(out)["processes"] if p["id"] == "r2-left"]
    assert len(lefts) == 2
    assert lefts[0]["exit"] is not None  # the first one was ended ...
    assert any(f.get("reason") == "restart of a running agent" for f in meta(out)["faults"])
    assert_no_fleet_process_left(out)


@pytest.mark.slow
@pytest.mark.parametrize("restart", [False, True])
def test_the_recorders_death_is_its_own_outcome(tmp_path: Path, restart: bool) -> None:
    scenario = tmp_path / "rec.toml"
    scenario.write_text(
        HEAD + 'duration = 60.0\n[[faults]]\nid = "k"\nkind = "kill"\nrobot = "r2-left"\nat = 5.0\n'
    )
    out = tmp_path / "run"
    proc = start_chaos(scenario, out, *(["--restart-recorder"] if restart else []))
    assert wait_until(lambda: injected(out, "kill"), 120.0)
    before = (out / "record.bin").stat().st_size
    os.kill(pid_of(out, "recorder", "recorder"), signal.SIGKILL)
    text = finished(proc, out)
    verdict = json.loads((out / "verdict.json").read_text())
    if restart:
        assert proc.returncode == 0, text
        assert "started it again" in text
        assert (out / "record.bin").stat().st_size > before  # it went on in the same file
        assert verdict["recorder_died"] is False
    else:
        assert proc.returncode == 4, text
        assert verdict["recorder_died"] is True
    assert (out / "record.bin").stat().st_size >= before  # nothing written before is lost
    assert not running(pid_of(out, "world", "world"))
    assert_no_fleet_process_left(out)


@pytest.mark.slow
def test_world_faults_and_their_heals_take_effect_at_their_sim_times(tmp_path: Path) -> None:
    """At a world fault's time the controller holds the world until the world says it has
    applied it, and at a heal's time until it says it has healed it: not a step late (a
    heal taken at 300.02 s, not 300.0 s, made one of five runs of a scenario differ)."""
    scenario = tmp_path / "world.toml"
    scenario.write_text(
        HEAD + "duration = 12.0\n"
        '[[faults]]\nid = "held"\nkind = "world"\nrobot = "r2-right"\nat = 2.0\n'
        'world = { kind = "hold", robot = "r2-right" }\n'
        '[[faults]]\nid = "noisy"\nkind = "world"\nrobot = "r2-left"\nat = 3.3\n'
        'world = { kind = "sensor_noise", robot = "r2-left", sensor = "pose", amount = 0.01 }\n'
        '[[faults]]\nid = "let-go"\nkind = "heal"\nat = 4.5\nheals = ["held"]\n'
        '[[faults]]\nid = "quiet"\nkind = "heal"\nat = 7.7\nheals = ["noisy"]\n'
    )
    out = tmp_path / "run"
    proc = start_chaos(scenario, out, "--no-report")
    text = finished(proc, out)
    assert proc.returncode == 0, text
    from alliance_net.messages import WorldEvent
    from alliance_net.record import Record

    events = [
        (m.event, m.fault, m.sim_time)
        for _e, m in Record(out).messages(WorldEvent)
        if isinstance(m, WorldEvent)
    ]
    assert events == [
        ("applied", "held", 2.0),
        ("applied", "noisy", 3.3),
        ("healed", "held", 4.5),
        ("healed", "noisy", 7.7),
    ], events
    assert_no_fleet_process_left(out)
