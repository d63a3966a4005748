"""Box pushing decisions against the model's prediction (Parker, ORNL, experiment 1).

The real mission, agents and physics in one process: r2-right is seized, and r2-left's
takeover of the right end must come when the impatience arithmetic of ALLIANCE says it
does, from the mission's own θ, δ_fast, δ_slow, τ and φ and from what r2-left heard.
"""

from __future__ import annotations

import pytest

from alliance_net.messages import WorldFault
from tests.inproc_team import InProcessTeam, TeamRun


def predicted_activation(
    theta: float,
    delta_fast: float,
    delta_slow: float,
    tau: float,
    phi: float,
    cycle_start: float,
    last_heard: float | None,
    first_heard: float | None,
) -> float:
    """When a behavior set reaches θ, from the start of its need cycle, if nothing else happens.

    ``last_heard`` is the teammate's last broadcast on the task (it is silent after it);
    ``first_heard`` its first broadcast in this need cycle, which reset the motivation
    (None if it sent none). The motivation grows at δ_slow while the claim is fresh
    (younger than τ and, counted from ``first_heard``, than φ), then at δ_fast.
    """
    start = cycle_start if first_heard is None else max(cycle_start, first_heard)
    if last_heard is None:
        return start + theta / delta_fast
    slow_until = last_heard + tau
    if first_heard is not None:
        slow_until = min(slow_until, first_heard + phi)
    if slow_until <= start:
        return start + theta / delta_fast
    if delta_slow * (slow_until - start) >= theta:
        return start + theta / delta_slow
    return slow_until + (theta - delta_slow * (slow_until - start)) / delta_fast


def test_prediction_formula_cases() -> None:
    # nobody heard: fast from the cycle start
    assert predicted_activation(10, 10, 1, 5, 8, 0.0, None, None) == 1.0
    # claim still fresh for long: θ/δ_slow
    assert predicted_activation(10, 10, 1, 50, 80, 0.0, 0.0, None) == 10.0
    # fresh for 4 s (τ), then fast: 4 + 6/10
    assert predicted_activation(10, 10, 1, 5, 80, 1.0, 0.0, None) == pytest.approx(5.6)
    # φ from the first claim in the cycle ends the slow growth first
    assert predicted_activation(10, 10, 1, 50, 3, 0.0, 9.0, 2.0) == pytest.approx(5.7)


def seized_run(seize_at: float, seed: int) -> tuple[InProcessTeam, TeamRun]:
    team = InProcessTeam(seed=seed)

    def seize(t: InProcessTeam) -> None:
        t.kill("r2-right")
        t.world.apply_fault(WorldFault(id="seize", kind="remove_body", robot="r2-right"))

    return team, team.run(seize_at + 40.0, at={seize_at: seize}, stop_on_complete=False)


@pytest.mark.parametrize(("seize_at", "seed"), [(20.0, 1), (31.3, 2), (44.0, 3)])
def test_the_survivor_takes_the_other_end_when_the_prediction_says(
    seize_at: float, seed: int
) -> None:
    team, run = seized_run(seize_at, seed)
    ticks = run.traces["r2-left"]
    takeover = next(
        t for t in ticks if t.now > seize_at and t.activated and t.active_task == "push-right"
    )
    name = takeover.activated
    assert name is not None
    # the need cycle it came from: the last tick before it where that set's feedback rose
    history = [(t.now, next(s for s in t.sets if s.name == name)) for t in ticks]
    at = next(i for i, (now, _s) in enumerate(history) if now == takeover.now)
    rise = max(
        i for i in range(1, at + 1) if history[i][1].feedback and not history[i - 1][1].feedback
    )
    cycle_start = history[rise - 1][0]  # motivation grows from the tick before (m += rate·dt)
    heard = [t for t, r, task, _bs in run.broadcasts if r == "r2-right" and task == "push-right"]
    last_heard = max((t for t in heard if t <= seize_at), default=None)
    first_heard = min((t for t in heard if cycle_start < t <= seize_at), default=None)
    params = team.agents["r2-left"].params
    bs = next(b for b in params.behavior_sets if b.name == name)
    via = next(b for t, r, _task, b in reversed(run.broadcasts) if r == "r2-right")
    expected = predicted_activation(
        params.theta,
        bs.delta_fast,
        bs.delta_slow_for("r2-right", via),
        params.tau,
        bs.phi_for("r2-right", via),
        cycle_start,
        last_heard,
        first_heard,
    )
    dt = 0.1  # a frame period
    assert takeover.now == pytest.approx(expected, abs=2 * dt), (cycle_start, last_heard)
    # the pause from the need is never shorter than θ/δ_fast nor longer than θ/δ_slow
    pause = takeover.now - max(cycle_start, first_heard or cycle_start)
    slow = bs.delta_slow_for("r2-right", via)
    assert params.theta / bs.delta_fast - 2 * dt <= pause <= params.theta / slow + 2 * dt
