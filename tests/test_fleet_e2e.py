"""Box pushing end to end: a launcher, a world, a recorder and R-2 agents as real processes."""

from __future__ import annotations

import itertools
import json
import os
import signal
from pathlib import Path

import pytest

from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.keys import Keys
from alliance_net.messages import Clock, MissionEvent, MotivationTrace, WorldTruth
from alliance_net.record import Record
from alliance_net.waiting import wait_until
from robot_agent.mission import load_mission
from tests.fleet_helpers import (
    assert_no_fleet_process_left,
    finish,
    meta,
    run_app,
    running,
    start_up,
)

pytestmark = pytest.mark.slow


def truths(rec: Record) -> list[WorldTruth]:
    return [m for _e, m in rec.messages(WorldTruth) if isinstance(m, WorldTruth)]


def pushes(rec: Record) -> list[tuple[float, str, str]]:
    return [
        (m.sim_time, m.robot, str(m.data.get("end")))
        for _e, m in rec.messages(MissionEvent)
        if isinstance(m, MissionEvent) and m.kind == "pushed"
    ]


def test_two_r2s_push_the_box_across_each_keeping_one_end(tmp_path: Path) -> None:
    out = tmp_path / "nofault"
    code, text = finish(start_up(out, "--time-scale", "0", "--duration", "300"))
    try:
        assert code == 0, text
        assert "mission complete" in text
        rec = Record(out)
        ts = truths(rec)
        assert ts[-1].complete
        assert ts[-1].progress["box.displacement"] >= 2.0
        assert max(abs(t.progress["box.heading_error"]) for t in ts) < 30.0
        ends = {
            robot: {end for _t, r, end in pushes(rec) if r == robot}
            for robot in ("r2-left", "r2-right")
        }
        assert ends == {"r2-left": {"left"}, "r2-right": {"right"}}
        sets = {(r, bs) for _t, r, bs, _task in rec.activations()}
        assert sets == {("r2-left", "push-left"), ("r2-right", "push-right")}
        for robot in ("r2-left", "r2-right"):  # learned knowledge saved on the clean exit
            assert (out / "knowledge" / f"box_pushing-{robot}.json").exists()
        seq = [end for _t, _r, end in pushes(rec)][2:]  # after the simultaneous first pushes
        alternations = sum(1 for a, b in itertools.pairwise(seq) if a != b)
        assert alternations >= 0.8 * (len(seq) - 1), seq
    finally:
        assert_no_fleet_process_left(out)


def test_a_killed_r2_is_replaced_by_its_teammate_and_comes_back(tmp_path: Path) -> None:
    """The test kills r2-right's process itself (SIGKILL, pid from fleet.json) at sim 20 s,
    as an operator would by hand (``--expect-crashes``: the launcher records it as a crash
    and the run goes on); the launcher restarts it at sim 110 s."""
    out = tmp_path / "kill"
    proc = start_up(
        out,
        "--time-scale",
        "0",
        "--duration",
        "300",
        "--restart",
        "r2-right@110",
        "--no-report",
        "--expect-crashes",
    )
    try:
        assert wait_until(lambda: meta(out).get("state") == "running", 120.0)
        info = meta(out)
        keys = Keys(info["fleet"])
        bus = ZenohBus(keys, Member("test", "killer"), BusConfig(connect=tuple(info["connect"])))
        sim = [0.0]
        bus.subscribe(
            keys.clock, Clock, lambda _k, c, _s: sim.__setitem__(0, max(sim[0], c.sim_time))
        )
        try:
            assert wait_until(lambda: (bus.dispatch(0.02), sim[0] >= 20.0)[1], 120.0, interval=0.0)
            victim = next(p["pid"] for p in info["processes"] if p["id"] == "r2-right")
            os.kill(victim, signal.SIGKILL)
            seen_at = sim[0]
        finally:
            bus.close()
        code, text = finish(proc)
        assert code in (0, 1), text
        assert f"report: not drawn (alliance report {out} draws it)" in text, text
        assert (out / "summary.txt").exists() and not (out / "report.html").exists()
        crashed = json.loads((out / "verdict.json").read_text())["crashed"]
        assert [(c["robot"], c["cause"]) for c in crashed] == [("r2-right", "signal SIGKILL")]
        rec = Record(out)
        # When it died: its last decision in the record. The clock this test sees can lag
        # the lockstep world on a loaded machine (once by 13 sim s), so not sim[0].
        killed_at = max(
            m.trace.now
            for _e, m in rec.messages(MotivationTrace)
            if isinstance(m, MotivationTrace) and m.robot == "r2-right" and m.trace.now < 110.0
        )
        assert killed_at >= seen_at - 0.5, (killed_at, seen_at)
        acts = rec.activations()
        params = load_mission("box_pushing").robot_params("r2-left")
        # The survivor takes the other end, through the behavior set for pushing an end it
        # must first cross to. Its push-right is needed from the moment its own push at the
        # left completes after the kill; from then the dead teammate's claim can slow it for
        # at most τ (or θ/δ_slow, whichever is less), then the fast rate reaches θ.
        takeover, via = min(
            (t, bs)
            for t, r, bs, task in acts
            if r == "r2-left" and task == "push-right" and t > killed_at
        )
        assert via == "push-right-far"
        pl = params.behavior_set(via)
        need = max(
            t for t, r, end in pushes(rec) if r == "r2-left" and end == "left" and t < takeover
        )
        need = max(need, killed_at)
        bound = min(params.tau, params.theta / pl.delta_slow) + params.theta / pl.delta_fast + 0.3
        assert takeover - need <= bound, (takeover, need, killed_at)
        assert takeover - killed_at >= params.theta / pl.delta_fast - 0.2
        alone = [(t, end) for t, r, end in pushes(rec) if killed_at < t < 110.0]
        assert {end for _t, end in alone} == {"left", "right"}  # it pushes both ends
        assert all(r == "r2-left" for t, r, _e in pushes(rec) if killed_at + 1 < t < 110.0)
        ts = truths(rec)
        at = lambda time: next(t.progress["box.displacement"] for t in ts if t.sim_time >= time)  # noqa: E731
        # the box keeps advancing, if slowly: one robot changing ends takes about 20 s a push
        assert at(105.0) > at(killed_at) + 0.03
        # The restarted agent rejoins the team and pushes again.
        all_pushes = pushes(rec)
        assert len([1 for t, r, _e in all_pushes if r == "r2-right" and t > 110.0]) >= 2

        def alternation(robot: str, lo: float, hi: float) -> float | None:
            ends = [e for t, r, e in all_pushes if r == robot and lo < t < hi]
            if len(ends) < 4:
                return None
            return sum(1 for a, b in itertools.pairwise(ends) if a != b) / (len(ends) - 1)

        alone = alternation("r2-left", killed_at, 110.0)
        assert alone is not None and alone >= 0.75  # while alone it alternates ends
        # Then each keeps to one end (mostly: a robot still takes the other end now and then
        # when its teammate is slow to find the box and its own impatience reaches θ first),
        # unless the box reached the goal first and the run ended.
        after = {r: alternation(r, 150.0, 300.0) for r in ("r2-left", "r2-right")}
        print(f"end alternation: alone {alone:.2f}; after the restart {after}")
        shares = [v for v in after.values() if v is not None]
        if len(shares) == 2:
            assert sum(shares) / 2 <= 0.7, after  # alone it is 1.0: a change at every push
        else:
            assert truths(rec)[-1].complete, after
        print(
            f"kill seen at {seen_at:.2f}, took effect at {killed_at:.2f},"
            f" need at {need:.2f}, takeover at {takeover:.2f}"
            f" (delay {takeover - need:.2f} s from the need, bound {bound:.2f} s)"
        )
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        assert_no_fleet_process_left(out)


def test_the_launcher_stops_every_child_on_sigterm(tmp_path: Path) -> None:
    out = tmp_path / "term"
    proc = start_up(out, "--time-scale", "1")
    try:
        assert wait_until(lambda: meta(out).get("state") == "running", 120.0)
        pids = [p["pid"] for p in meta(out)["processes"]]
        assert all(running(p) for p in pids)
        proc.send_signal(signal.SIGTERM)
        code, text = finish(proc, 120.0)
        assert code == 1, text  # stopped before the mission completed
        assert "stopping on SIGTERM" in text
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert_no_fleet_process_left(out)


def test_children_die_with_a_launcher_killed_by_sigkill(tmp_path: Path) -> None:
    out = tmp_path / "orphans"
    proc = start_up(out, "--time-scale", "1")
    try:
        assert wait_until(lambda: meta(out).get("state") == "running", 120.0)
        pids = [p["pid"] for p in meta(out)["processes"]]
        assert all(running(p) for p in pids)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        assert proc.stdout is not None
        proc.stdout.close()
    assert wait_until(lambda: not any(running(p) for p in pids), 60.0), [
        p for p in pids if running(p)
    ]


def test_alliance_down_stops_a_running_fleet_frozen_members_too(tmp_path: Path) -> None:
    out = tmp_path / "down"
    proc = start_up(out, "--time-scale", "1")
    try:
        assert wait_until(lambda: meta(out).get("state") == "running", 120.0)
        procs = meta(out)["processes"]
        agent = next(p["pid"] for p in procs if p["role"] == "agent")
        os.kill(agent, signal.SIGSTOP)  # a frozen member must not outlive the fleet
        done = run_app("down", str(out), timeout=120)
        assert done.returncode == 0, done.stderr
        assert "none left" in done.stdout
        assert proc.wait(timeout=60) is not None
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        assert proc.stdout is not None
        proc.stdout.close()
    assert_no_fleet_process_left(out)
    assert meta(out).get("state") == "stopped"
    again = run_app("down", str(tmp_path / "nothing"), timeout=60)
    assert again.returncode == 2 and "no fleet.json" in again.stderr
