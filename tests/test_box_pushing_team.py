"""The box pushing behaviors against the real physics, the whole team in one process.

These check the R-2's change of ends and the choice between the behavior sets for the end
it stands at and the one it must cross to. The same experiments run as separate processes
over Zenoh in tests/test_fleet_e2e.py and tests/test_chaos.py.
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path
from typing import Any

import pytest

from alliance_net.messages import WorldFault
from tests.inproc_team import InProcessTeam


def test_two_r2s_keep_one_end_each_and_push_the_box_home() -> None:
    team = InProcessTeam(seed=1)
    run = team.run(120.0)
    assert run.complete_at is not None and run.complete_at < 90.0, run
    assert run.max_heading_error < 20.0
    sets = {(robot, bs) for _t, robot, bs in run.activations}
    assert sets == {("r2-left", "push-left"), ("r2-right", "push-right")}
    ends = [end for _t, _r, end in run.pushes]
    assert sum(a != b for a, b in itertools.pairwise(ends)) >= 0.8 * (len(ends) - 1)


def test_an_r2_alone_crosses_to_the_other_end_and_pushes_both() -> None:
    team = InProcessTeam(seed=2)

    def seize(t: InProcessTeam) -> None:
        t.kill("r2-right")
        t.world.apply_fault(WorldFault(id="seize", kind="remove_body", robot="r2-right"))

    run = team.run(200.0, at={20.0: seize})
    after = [(t, r, e) for t, r, e in run.pushes if t > 21.0]
    assert {r for _t, r, _e in after} == {"r2-left"}
    ends = [e for _t, _r, e in after]
    assert len(ends) >= 6, after
    assert all(a != b for a, b in itertools.pairwise(ends)), ends  # every push
    crossed = [bs for t, r, bs in run.activations if r == "r2-left" and t > 20.0]
    assert set(crossed) == {"push-left-far", "push-right-far"}
    assert run.displacement > 1.2, run.displacement  # about 0.1 m a push, alone as in pairs
    assert run.max_heading_error < 25.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_team_completes_with_30_percent_of_the_activity_broadcasts_lost(seed: int) -> None:
    team = InProcessTeam(seed=seed)
    team.drop("robot/*/activity", 0.3, seed)
    run = team.run(200.0)
    assert run.complete_at is not None and run.complete_at < 180.0, run
    assert run.max_heading_error < 30.0
    assert team.agents["r2-left"].bus.counters["lost_to_faults"] > 20


@pytest.mark.parametrize("seed", [3, 12])
def test_after_a_partition_heals_the_r2s_go_back_to_one_end_each(seed: int) -> None:
    team = InProcessTeam(seed=seed)
    split = {
        20.0: lambda t: t.partition(("r2-left",), ("r2-right",)),
        70.0: lambda t: t.heal("split"),
    }
    run = team.run(200.0, at=split)
    for robot in ("r2-left", "r2-right"):  # alone, each pushed both ends
        during = {e for t, r, e in run.pushes if r == robot and 25.0 < t < 70.0}
        assert during == {"left", "right"}, (robot, run.pushes)
    assert run.complete_at is not None, run
    after = [(r, e) for t, r, e in run.pushes if t > 90.0]
    changes = [
        sum(a != b for a, b in itertools.pairwise(e for r, e in after if r == robot))
        for robot in ("r2-left", "r2-right")
    ]
    assert sum(changes) <= 0.3 * len(after), after


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_team_completes_with_30_percent_of_activity_and_events_lost(seed: int) -> None:
    """Each pushed event goes out three times (the mission's event_copies): a robot that
    missed one would believe the wrong end was pushed last."""
    team = InProcessTeam(seed=seed)
    team.drop("robot/*/activity", 0.3, seed)
    team.drop("robot/*/event", 0.3, seed + 100, fault_id="drop-events")
    run = team.run(200.0)
    assert run.complete_at is not None and run.complete_at < 180.0, run
    assert team.agents["r2-left"].bus.counters["lost_to_faults"] > 20


def test_after_a_kill_and_a_restart_the_two_r2s_keep_one_end_each() -> None:
    """r2-right's agent killed at 20 s (its body stays at its end) and started again at
    110 s. Both R-2s then stand at the same end with the same parameters; without the
    mission's tie-break (R4) they reached θ in the same tick each time the other end was
    needed and crossed to it together, back and forth (no run of 12 completed)."""
    team = InProcessTeam(seed=1)
    assert team.mission.spec.extensions.tie_break
    faults = {20.0: lambda t: t.kill("r2-right"), 110.0: lambda t: t.start_agent("r2-right")}
    run = team.run(300.0, at=faults)
    assert run.complete_at is not None, run
    for robot in ("r2-left", "r2-right"):
        ends = [e for t, r, e in run.pushes if r == robot and t > 150.0]
        assert len(ends) >= 3 and len(set(ends)) == 1, (robot, ends)


def storm(team: InProcessTeam, seed: int) -> dict[float, Any]:
    """box_storm's faults, in-process: each R-2 killed every 40 s and started again 8 s
    later, a random R-2 frozen for 5 s every 20 ± 8 s, 25 % loss on activity and events,
    and partitions of 10 s every 60 ± 20 s."""
    rng = random.Random(seed)
    at: dict[float, Any] = {}
    k = itertools.count(1)

    def when(t: float) -> float:
        return t + next(k) * 1e-6  # distinct keys, in the order given

    for first, robot in ((10.0, "r2-left"), (30.0, "r2-right")):
        for i in range(14):
            at[when(first + 40 * i)] = lambda t, r=robot: t.kill(r) if r in t.agents else None
            at[when(first + 40 * i + 8)] = lambda t, r=robot: (
                t.start_agent(r) if r not in t.agents else None
            )
    t = 0.0
    for _ in range(29):
        robot = rng.choice(["r2-left", "r2-right"])
        at[when(t)] = lambda tm, r=robot: tm.freeze(r)
        at[when(t + 5)] = lambda tm, r=robot: tm.thaw(r)
        t += rng.uniform(12.0, 28.0)
    at[when(0.0)] = lambda tm: (
        tm.drop("robot/*/activity", 0.25, seed, "la"),
        tm.drop("robot/*/event", 0.25, seed + 1, "le"),
    )
    t = 15.0
    for i in range(9):
        at[when(t)] = lambda tm, i=i: tm.partition(("r2-left",), ("r2-right",), fault_id=f"s{i}")
        at[when(t + 10)] = lambda tm, i=i: tm.heal(f"s{i}")
        t += rng.uniform(40.0, 80.0)
    return at


@pytest.mark.parametrize("seed", [3, 6])
def test_the_team_survives_a_storm_with_its_memory_and_not_without(
    seed: int, tmp_path: Path
) -> None:
    """A restarted R-2 reads back what it knew of the box (its own disk); without that it
    spends each 32 s life finding its end again, and the box does not get home."""
    with_memory = InProcessTeam(seed=seed, knowledge_dir=tmp_path)
    run = with_memory.run(600.0, at=storm(with_memory, seed))
    done = run.complete_at
    assert done is not None and run.max_heading_error < 45.0, run.displacement
    assert all(
        (tmp_path / f"box_pushing-{r}.memory.json").exists() for r in ("r2-left", "r2-right")
    )
    forgetful = InProcessTeam(seed=seed)
    run = forgetful.run(600.0, at=storm(forgetful, seed))
    assert run.complete_at is None
    print(
        f"storm, seed {seed}: with memory done at {done:.1f} s; without, {run.displacement:.2f} m"
    )
