"""Crashes are outcomes: an agent that dies with no fault to kill it (here: a behavior
that raises) is reported at once, in the record, the status line, the summary and the
verdict, and the run ends in an error unless the scenario expects crashes.

The crashing behavior is a plug-in mission of its own (tests/plugin_mission/
crashing_mission), installed as a user's would be (tests/plugin_site.py)."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from alliance_app.up import EXIT_CRASHED, crash_cause, log_tail
from alliance_net.messages import AgentCrash
from alliance_net.record import Record
from alliance_net.watch import FleetWatch
from tests.fleet_helpers import assert_no_fleet_process_left
from tests.plugin_site import alliance, install


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return install(tmp_path_factory.mktemp("crash") / "site")


def test_a_log_tail_keeps_the_last_traceback_without_its_pointer_lines(tmp_path: Path) -> None:
    log = tmp_path / "agent.log"
    log.write_text(
        "2026 agent r1 started\n"
        "Traceback (most recent call last):\n  File 'a.py', line 1\nOld: first\n"
        "more output\n"
        "Traceback (most recent call last):\n"
        '  File "b.py", line 9, in step\n'
        "    raise KeyError(x)\n"
        "          ^^^^^^^^^^^\n"
        "KeyError: 'goal'\n"
    )
    tail = log_tail(log)
    assert tail[0].startswith("Traceback") and tail[-1] == "KeyError: 'goal'"
    assert not any(set(line.strip()) <= {"^", "~"} for line in tail)
    assert log_tail(tmp_path / "missing.log") == ()


def test_a_crash_says_what_ended_the_agent() -> None:
    assert crash_cause(EXIT_CRASHED, ()) == "exception"
    assert crash_cause(-signal.SIGSEGV, ()) == "signal SIGSEGV"
    assert crash_cause(3, ("done",)) == "exit status 3"
    assert crash_cause(1, ("Traceback (most recent call last):", "ValueError: x")) == "exception"


def test_the_status_line_shows_a_crashed_robot() -> None:
    watch = FleetWatch()
    watch.on_crash(AgentCrash(robot="r1", sim_time=10.0, code=70, cause="exception"))
    watch.on_crash(AgentCrash(robot="r1", sim_time=10.0, code=70, cause="exception"))
    assert len(watch.crashes) == 1
    assert "r1: CRASHED" in watch.status()


@pytest.mark.slow
def test_a_behavior_that_raises_ends_the_run_in_an_error_at_once(
    site: Path, tmp_path: Path
) -> None:
    out = tmp_path / "bug"
    run = alliance(site, "chaos", "crash_bug", "--out", str(out), "--no-report")
    try:
        assert run.returncode == 5, run.stdout + run.stderr
    finally:
        assert_no_fleet_process_left(out)
    assert "agent scout CRASHED (exception): ZeroDivisionError: a bug in the toy" in run.stdout
    assert "verdict of crash_bug: ERROR" in run.stdout
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["verdict"] == "error" and verdict["passed"] is False
    [crash] = verdict["crashed"]
    assert crash["robot"] == "scout" and crash["cause"] == "exception"
    assert crash["last_line"].startswith("ZeroDivisionError: a bug in the toy behavior")
    # the scenario lasts 600 sim seconds; the run ended soon after the crash at sim 10 s
    assert verdict["stopped"] == "agent scout crashed; stopping"
    truths = [m.sim_time for _e, m in Record(out).messages() if type(m).__name__ == "WorldTruth"]
    assert 10.0 <= max(truths) < 60.0
    summary = (out / "summary.txt").read_text()
    assert "CRASHED at sim" in summary and "agent scout, exception" in summary
    [recorded] = [m for _e, m in Record(out).messages(AgentCrash)]
    assert isinstance(recorded, AgentCrash) and recorded.traceback[-1] == crash["last_line"]
    # why the robot's activation ended, as alliance log --spans shows it
    spans = alliance(site, "log", str(out), "--spans")
    assert spans.returncode == 0, spans.stderr
    header, *rows = spans.stdout.splitlines()
    assert header.split()[:3] == ["robot", "behavior", "set"] and header.endswith("ended by")
    assert len(rows) == 1 and rows[0].split()[:3] == ["scout", "wander", "wander"]
    assert rows[0].split()[-1] == "crashed" and float(rows[0].split()[3]) < 10.0


@pytest.mark.slow
def test_expected_crashes_let_the_run_go_on_and_restarts_are_asked_for(
    site: Path, tmp_path: Path
) -> None:
    out = tmp_path / "expected"
    run = alliance(site, "chaos", "crash_expected", "--out", str(out), "--no-report")
    try:
        assert run.returncode == 0, run.stdout + run.stderr
    finally:
        assert_no_fleet_process_left(out)
    verdict = json.loads((out / "verdict.json").read_text())
    assert verdict["verdict"] == "passed" and len(verdict["crashed"]) == 1
    assert verdict["stopped"] == ""  # it ran to its duration
    again = tmp_path / "again"
    run = alliance(
        site, "chaos", "crash_expected", "--restart-crashed", "--out", str(again), "--no-report"
    )
    try:
        assert run.returncode == 0, run.stdout + run.stderr
    finally:
        assert_no_fleet_process_left(again)
    verdict = json.loads((again / "verdict.json").read_text())
    # started again after each crash, it raises again (its bug is still there)
    assert len(verdict["crashed"]) >= 2 and all(c["restarted"] for c in verdict["crashed"])
    assert "agent scout restarted" in run.stdout
