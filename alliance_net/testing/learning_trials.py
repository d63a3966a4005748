"""Successive missions of one abstract team with L-ALLIANCE: does the team improve?

Three robots, three tasks; each robot is the fastest at exactly one task (true task
times below). The first trials explore: the robots run with their configured (randomly
spread) parameters and only observe, so that the monitors gather trials of every robot
at several tasks. The following trials exploit: each robot applies the parameters that
its knowledge implies (docs/model.md §5). Knowledge carries over from trial to trial,
as between missions of a real team.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

from alliance_net.core.learning import Knowledge, LearningParams
from alliance_net.testing.abstract_team import AbstractTeam, Robot, Settings, Task

WORK = {"t1": 30.0, "t2": 20.0, "t3": 10.0}
TRUE_TIME = {
    "A": {"t1": 30.0, "t2": 60.0, "t3": 40.0},
    "B": {"t1": 60.0, "t2": 20.0, "t3": 40.0},
    "C": {"t1": 60.0, "t2": 60.0, "t3": 10.0},
}
BEST = {"A": "t1", "B": "t2", "C": "t3"}
SETTINGS = Settings(
    theta=10.0,
    tau=3.0,
    delta_fast=1.0,
    delta_slow=0.2,
    phi=50.0,
    psi=50.0,
    lambda_=200.0,
    jitter=0.6,
    start_spread=2.0,
)


@dataclass(frozen=True)
class TrialStats:
    trial: int
    exploring: bool
    mean: float
    best: float
    worst: float
    specialized: int
    """Runs in which every robot worked only on the task it is fastest at."""
    runs: int


def run_trials(
    *, seeds: int, explore: int, exploit: int, strict_categories: bool
) -> list[TrialStats]:
    tasks = [Task(name, work) for name, work in WORK.items()]
    robots = [
        Robot(name, {t: WORK[t] / tt for t, tt in times.items()})
        for name, times in TRUE_TIME.items()
    ]
    learning = LearningParams(
        trials=5, min_delay=1.0, max_delay=20.0, strict_categories=strict_categories
    )
    times: list[list[float]] = [[] for _ in range(explore + exploit)]
    special = [0] * (explore + exploit)
    for seed in range(seeds):
        knowledge: dict[str, Knowledge] | None = None
        for trial in range(explore + exploit):
            team = AbstractTeam(
                tasks,
                robots,
                SETTINGS,
                seed=seed * 1000 + trial,
                learning=learning,
                knowledge=knowledge,
                explore=trial < explore,
            )
            res = team.run(3000.0)
            knowledge = res.knowledge
            assert res.completion_time is not None
            times[trial].append(res.completion_time)
            special[trial] += all(set(res.work_by(r)) == {t} for r, t in BEST.items())
    return [
        TrialStats(
            trial=i + 1,
            exploring=i < explore,
            mean=statistics.mean(ts),
            best=min(ts),
            worst=max(ts),
            specialized=special[i],
            runs=seeds,
        )
        for i, ts in enumerate(times)
    ]


def format_trials(stats: list[TrialStats]) -> str:
    lines = ["trial  phase    mean s   best s  worst s  specialized"]
    for s in stats:
        phase = "explore" if s.exploring else "exploit"
        lines.append(
            f"{s.trial:5d}  {phase}  {s.mean:7.1f}  {s.best:7.1f}  {s.worst:7.1f}"
            f"  {s.specialized:4d}/{s.runs}"
        )
    return "\n".join(lines)
