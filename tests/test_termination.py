"""The mission-termination guarantee (appendix of Parker 1998; docs/model.md §6) as a property.

Random teams on random missions of abstract tasks: every task has a capable robot
(task coverage), parameters satisfy δ_fast > δ_slow > 0 and finite θ (an active
team), and an active robot that has not failed works at a positive rate (progress).
Robots fail at random times, silently (crash) or while still broadcasting (stuck).
Then every task left undone must be one that only failed robots could do, or one
that depends on such a task; every other task is done.
"""

from __future__ import annotations

import hypothesis.strategies as st
from hypothesis import given, settings

from alliance_net.core.params import Extensions
from alliance_net.testing.abstract_team import AbstractTeam, Robot, Settings, Task


@st.composite
def missions(draw: st.DrawFn) -> tuple[list[Task], list[Robot], Settings, float]:
    n_tasks = draw(st.integers(1, 5))
    n_robots = draw(st.integers(1, 4))
    names = [f"t{i}" for i in range(n_tasks)]
    tasks = []
    for i, name in enumerate(names):
        after = tuple(draw(st.sets(st.sampled_from(names[:i]), max_size=2))) if i else ()
        tasks.append(Task(name, draw(st.floats(0.5, 6.0)), tuple(sorted(after))))
    robots = []
    for r in range(n_robots):
        can = draw(st.sets(st.sampled_from(names), min_size=1))
        rates = {t: draw(st.floats(0.2, 2.0)) for t in sorted(can)}
        fails = draw(st.booleans())
        robots.append(
            Robot(
                f"r{r}",
                rates,
                fail_at=draw(st.floats(0.0, 60.0)) if fails else None,
                failure=draw(st.sampled_from(["crash", "stuck"])),
            )
        )
    for name in names:  # task coverage: somebody can do every task
        if not any(name in r.rates for r in robots):
            pick = draw(st.integers(0, n_robots - 1))
            robots[pick] = Robot(
                robots[pick].name,
                {**robots[pick].rates, name: 1.0},
                robots[pick].fail_at,
                robots[pick].failure,
            )
    delta_slow = draw(st.floats(0.1, 1.0))
    s = Settings(
        theta=10.0,
        rho=1.0,
        tau=draw(st.floats(1.5, 5.0)),
        delta_fast=delta_slow * draw(st.floats(1.5, 8.0)),
        delta_slow=delta_slow,
        phi=draw(st.floats(2.0, 30.0)),
        psi=draw(st.floats(2.0, 20.0)),
        lambda_=draw(st.floats(20.0, 60.0)),
        extensions=Extensions(tie_break=draw(st.booleans())),
        jitter=0.2,
    )
    loss = draw(st.sampled_from([0.0, 0.0, 0.3]))
    return tasks, robots, s, loss


def only_failed_could_do(tasks: list[Task], robots: list[Robot]) -> set[str]:
    """AF: tasks that only failed robots can do, closed under 'depends on'."""
    live = [r for r in robots if r.fail_at is None]
    af = {t.name for t in tasks if not any(t.name in r.rates for r in live)}
    changed = True
    while changed:
        changed = False
        for t in tasks:
            if t.name not in af and any(d in af for d in t.after):
                af.add(t.name)
                changed = True
    return af


@settings(max_examples=60, deadline=None)
@given(missions(), st.integers(0, 2**16))
def test_every_task_outside_af_completes(
    mission: tuple[list[Task], list[Robot], Settings, float], seed: int
) -> None:
    tasks, robots, s, loss = mission
    af = only_failed_could_do(tasks, robots)
    res = AbstractTeam(tasks, robots, s, dt=0.2, seed=seed, loss=loss).run(4000.0)
    assert res.undone <= af, f"undone {res.undone} but AF is {af} (seed {seed})"
    assert set(res.done_at) >= {t.name for t in tasks} - af
