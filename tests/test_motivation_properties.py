"""Invariants of the decision core over random sequences of inputs (Hypothesis)."""

from __future__ import annotations

import hypothesis.strategies as st
from hypothesis import settings
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import Extensions
from alliance_net.core.trace import EndReason, TickTrace
from tests.helpers import behavior_set, robot

MATES = ("r2", "r3", "r4")
SETS = ("a", "b", "c")
TASKS = ("a", "b")  # sets b and c serve the same task


def params(ext: Extensions) -> object:
    return robot(
        behavior_set("a", delta_fast=3.0, delta_slow=0.5, phi=6.0, psi=4.0, lambda_=12.0),
        behavior_set("b", delta_fast=2.0, delta_slow=1.0, phi=3.0, psi=5.0, lambda_=9.0),
        behavior_set("c", "b", delta_fast=5.0, delta_slow=0.25, phi=8.0, psi=2.0, lambda_=6.0),
        teammates=MATES,
        theta=10.0,
        tau=2.5,
        extensions=ext,
    )


class CoreMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.core: MotivationCore | None = None
        self.now = 0.0
        self.feedback = dict.fromkeys(SETS, False)
        self.trace: TickTrace | None = None
        self.prev: TickTrace | None = None

    @rule(tie_break=st.booleans(), death=st.booleans())
    @precondition(lambda self: self.core is None)
    def start(self, tie_break: bool, death: bool) -> None:
        ext = Extensions(tie_break=tie_break, fast_death_notice=death)
        self.core = MotivationCore(params(ext))  # type: ignore[arg-type]
        self._tick(0.0)

    def _tick(self, dt: float) -> None:
        assert self.core is not None
        self.now += dt
        self.prev = self.trace
        self.trace = self.core.tick(self.now, dict(self.feedback))
        self._check_end()

    def _check_end(self) -> None:
        t, prev = self.trace, self.prev
        assert t is not None
        if prev is None or prev.active is None or t.deactivated is None:
            return
        assert t.deactivated == prev.active
        ended = next(s for s in t.sets if s.name == t.deactivated)
        bs = params(Extensions()).behavior_set(ended.name)  # type: ignore[attr-defined]
        active_for = t.now - (prev.now - next(s for s in prev.sets if s.active).active_for)
        if t.end_reason is EndReason.FEEDBACK:
            assert not ended.feedback
        elif t.end_reason is EndReason.ACQUIESCE_LAMBDA:
            assert active_for > bs.lambda_ - 1e-9
        elif t.end_reason is EndReason.ACQUIESCE_PSI:
            assert active_for > bs.psi - 1e-9
        else:
            assert t.end_reason is EndReason.TIE_BREAK
            assert self.core is not None and self.core.params.extensions.tie_break

    @rule(dt=st.floats(0.01, 3.0))
    @precondition(lambda self: self.core is not None)
    def advance(self, dt: float) -> None:
        self._tick(dt)

    @rule(name=st.sampled_from(SETS), value=st.booleans())
    def feedback_changes(self, name: str, value: bool) -> None:
        self.feedback[name] = value

    @rule(mate=st.sampled_from(MATES), task=st.sampled_from(TASKS), lag=st.floats(0.0, 0.5))
    @precondition(lambda self: self.core is not None)
    def hear(self, mate: str, task: str, lag: float) -> None:
        assert self.core is not None
        self.core.hear(mate, task, self.now + lag, since=self.now - lag)

    @rule(mate=st.sampled_from(MATES))
    @precondition(lambda self: self.core is not None)
    def depart(self, mate: str) -> None:
        assert self.core is not None
        self.core.depart(mate, self.now)

    @rule()
    @precondition(
        lambda self: (
            self.core is not None and self.core.active is None and any(self.feedback.values())
        )
    )
    def idle_robot_with_an_applicable_task_activates(self) -> None:
        """With nothing more heard, some set activates within τ + θ/δ_fast (+ one step)."""
        assert self.core is not None
        p = self.core.params
        bound = p.tau + max(p.theta / b.delta_fast for b in p.behavior_sets) + 0.25
        start = self.now
        while self.core.active is None:
            self._tick(0.25)
            assert self.now - start <= bound + 1e-9, "an applicable task was left idle"

    @invariant()
    def motivation_is_never_negative(self) -> None:
        if self.trace is not None:
            assert all(s.motivation >= 0.0 for s in self.trace.sets)

    @invariant()
    def at_most_one_active_set(self) -> None:
        if self.trace is not None:
            active = [s.name for s in self.trace.sets if s.active]
            assert len(active) <= 1
            assert (active[0] if active else None) == self.trace.active

    @invariant()
    def active_set_is_at_or_above_threshold(self) -> None:
        if self.trace is not None:
            for s in self.trace.sets:
                if s.active:
                    assert s.motivation >= self.trace.theta


TestCoreMachine = CoreMachine.TestCase
TestCoreMachine.settings = settings(max_examples=200, stateful_step_count=60, deadline=None)
