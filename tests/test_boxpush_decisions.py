"""Box pushing decisions in one process (seed 001, experiment 1), against predictions."""

from __future__ import annotations

import itertools

import pytest

from alliance_net.testing.boxpush import (
    LEFT,
    RIGHT,
    BoxPushDecisions,
    BoxPushSettings,
    predicted_activation,
)


def team() -> BoxPushDecisions:
    # B's process comes up half a second after A's, as processes do.
    return BoxPushDecisions({"A": LEFT, "B": RIGHT}, start_at={"B": 0.5})


def test_two_r2s_alternate_one_end_each_with_short_gaps() -> None:
    sim = team()
    sim.run(120.0)
    s = sim.settings
    assert {p.end for p in sim.pushes_by("A")} == {LEFT}
    assert {p.end for p in sim.pushes_by("B")} == {RIGHT}
    done = sorted((p for p in sim.pushes if p.done is not None), key=lambda p: p.activated)
    assert len(done) >= 20
    ends = [p.end for p in done[1:]]  # after the first, simultaneous, start
    assert all(a != b for a, b in itertools.pairwise(ends)), "pushes must alternate"
    gaps = [b.activated - a.done for a, b in itertools.pairwise(done) if a.done]
    # the gap is θ/δ_fast of the waiting robot, plus one tick to see the push announced
    assert max(gaps) <= s.theta / s.delta_fast + 2 * s.dt + 1e-9


@pytest.mark.parametrize("kill_at", [40.0, 43.0, 47.7, 52.0])
def test_survivor_takes_the_other_end_after_the_predicted_pause(kill_at: float) -> None:
    sim = team()
    s: BoxPushSettings = sim.settings
    sim.run(160.0, kill={"B": kill_at})
    # A's first push-right after the kill, and the need cycle it came from
    takeover = next(p for p in sim.pushes_by("A", after=kill_at) if p.end == RIGHT)
    before = [p for p in sim.pushes_by("A", before=takeover.activated) if p.end == LEFT and p.done]
    cycle_start = before[-1].done + s.dt  # its push-left completed: push-right is needed
    last_heard = sim.last_broadcast("B", "push-right", before=kill_at)
    first_heard = sim.first_broadcast("B", "push-right", after=cycle_start - 1e-9, before=kill_at)
    expected = predicted_activation(
        s.theta, s.delta_fast, s.delta_slow, s.tau, s.phi, cycle_start, last_heard, first_heard
    )
    assert takeover.activated == pytest.approx(expected, abs=2 * s.dt)
    # "a brief pause set by δ_slow": from the need (or from the reset by B's first claim in
    # it), never longer than θ/δ_slow and never shorter than θ/δ_fast
    pause = takeover.activated - max(cycle_start, first_heard or cycle_start)
    assert s.theta / s.delta_fast - s.dt <= pause <= s.theta / s.delta_slow + s.dt
    # from the kill: at most a push of its own, then τ of silence, then the fast pause
    assert takeover.activated - kill_at <= s.push_time + s.tau + s.theta / s.delta_fast + 3 * s.dt
    # the survivor then pushes both ends, alternately
    later = sim.pushes_by("A", after=takeover.activated)
    assert len(later) >= 6
    assert all(a.end != b.end for a, b in itertools.pairwise(later))


def test_the_survivor_returns_to_one_end_when_its_teammate_is_back() -> None:
    sim = team()
    sim.run(260.0, kill={"B": 40.0}, revive={"B": 120.0})
    assert {p.end for p in sim.pushes_by("A", after=50.0, before=120.0)} == {LEFT, RIGHT}
    settled = 160.0
    assert {p.end for p in sim.pushes_by("A", after=settled)} == {LEFT}
    assert {p.end for p in sim.pushes_by("B", after=settled)} == {RIGHT}
    assert len(sim.pushes_by("B", after=settled)) >= 8


def test_prediction_formula_cases() -> None:
    # nobody heard: fast from the cycle start
    assert predicted_activation(10, 10, 1, 5, 8, 0.0, None, None) == 1.0
    # claim still fresh for long: θ/δ_slow
    assert predicted_activation(10, 10, 1, 50, 80, 0.0, 0.0, None) == 10.0
    # fresh for 4 s (τ), then fast: 4 + 6/10
    assert predicted_activation(10, 10, 1, 5, 80, 1.0, 0.0, None) == pytest.approx(5.6)
    # φ from the first claim in the cycle ends the slow growth first
    assert predicted_activation(10, 10, 1, 50, 3, 0.0, 9.0, 2.0) == pytest.approx(5.7)
