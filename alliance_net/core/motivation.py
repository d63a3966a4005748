"""The motivational behaviors of one robot: docs/model.md sections 3 and 4.

:class:`MotivationCore` holds the motivation m_ij of every behavior set of robot r_i
and decides, tick by tick, which set (at most one) is active. It does no I/O and
knows time only from its arguments: the caller reports what it heard from
teammates (:meth:`MotivationCore.hear`), optionally which teammates the transport
saw leave (:meth:`MotivationCore.depart`, used only with extension R5), and then
calls :meth:`MotivationCore.tick` with the current time and the sensory feedback
of each behavior set.

Per tick, for every behavior set j (the active one first)::

    m_ij(t) = [m_ij(t-dt) + impatience_ij(t)·dt] × sensory_feedback × activity_suppression
              × impatience_reset × acquiescence

with the readings R1 (a claim's age counts from the teammate's first broadcast in the
current need cycle; a claim ends after τ of silence), R2 (a reset fires at most once
per teammate, task and need cycle) and R3 (the reset never touches the active set).
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping

import msgspec

from alliance_net.core.params import BehaviorSetParams, RobotParams, validate
from alliance_net.core.trace import EndReason, RateKind, SetTrace, TickTrace


class LearnedRates(msgspec.Struct, frozen=True):
    """Parameters of one behavior set derived by L-ALLIANCE (docs/model.md section 5).

    ``None`` (or a missing teammate) keeps the configured value.
    """

    best: bool = False
    """r_i expects to perform the task better than every teammate (category 1 when,
    in addition, no teammate is heard on it)."""
    delta_fast_cat1: float | None = None
    delta_fast_cat2: float | None = None
    psi: float | None = None
    phi: dict[str, float] = msgspec.field(default_factory=dict)
    delta_slow: dict[str, float] = msgspec.field(default_factory=dict)


class _Claim:
    """What r_i knows of one teammate's claim on one behavior set's task."""

    __slots__ = ("first_heard", "last_heard", "since", "start", "via")

    def __init__(self, at: float, since: float | None, via: str | None = None) -> None:
        self.first_heard: float | None = at  # first broadcast in the current need cycle
        self.last_heard = at
        self.start = at  # first broadcast of this claim, across need cycles
        self.since = since  # the teammate's own activation time, when it says
        self.via = via  # the teammate's behavior set, when it says


def _draw(robot: str, task: str, at: float) -> tuple[int, str]:
    """Who keeps a task that several robots activated at the same instant (extension R4):
    the smallest of these, which every one of them works out alike. A draw on the task
    and the instant, not the ids alone: always the same robot would win every such tie,
    and a robot that loses each one never works at all (a restarted robot lost eight such
    races in a row in one mission's scenario, and never worked again)."""
    return zlib.crc32(f"{task}|{at:.6f}|{robot}".encode()), robot


class _SetState:
    """Mutable bookkeeping of one motivational behavior."""

    __slots__ = (
        "active_since",
        "claims",
        "cycle",
        "feedback",
        "index",
        "learned",
        "m",
        "params",
        "reset_by",
        "reset_done",
    )

    def __init__(self, index: int, params: BehaviorSetParams) -> None:
        self.index = index
        self.params = params
        self.learned: LearnedRates | None = None
        self.m = 0.0
        self.active_since: float | None = None
        self.feedback = False
        self.cycle = 0
        self.claims: dict[str, _Claim] = {}
        self.reset_done: set[str] = set()  # teammates whose reset fired in this need cycle
        self.reset_by: list[str] = []  # resets waiting for the next tick

    def phi(self, mate: str, via: str | None = None) -> float:
        learned = self.learned
        if learned is not None and mate in learned.phi:
            return learned.phi[mate]
        return self.params.phi_for(mate, via)

    def delta_slow(self, mate: str, via: str | None = None) -> float:
        learned = self.learned
        if learned is not None and mate in learned.delta_slow:
            return learned.delta_slow[mate]
        return self.params.delta_slow_for(mate, via)

    def psi(self) -> float:
        learned = self.learned
        if learned is not None and learned.psi is not None:
            return learned.psi
        return self.params.psi


class MotivationCore:
    """The decision core of one robot: all its motivational behaviors and cross-inhibition."""

    def __init__(self, params: RobotParams) -> None:
        self._params = validate(params)
        self._sets = [_SetState(i, bs) for i, bs in enumerate(params.behavior_sets)]
        self._by_name = {s.params.name: s for s in self._sets}
        self._by_task: dict[str, list[_SetState]] = {}
        for s in self._sets:
            self._by_task.setdefault(s.params.task, []).append(s)
        self._active: _SetState | None = None
        self._last_now: float | None = None
        self._last_trace: TickTrace | None = None

    # -- inspection ---------------------------------------------------------------

    @property
    def params(self) -> RobotParams:
        return self._params

    @property
    def robot(self) -> str:
        return self._params.robot

    @property
    def active(self) -> str | None:
        """Name of the active behavior set, if any."""
        return None if self._active is None else self._active.params.name

    @property
    def active_task(self) -> str | None:
        return None if self._active is None else self._active.params.task

    @property
    def active_since(self) -> float | None:
        return None if self._active is None else self._active.active_since

    def motivation(self, behavior_set: str) -> float:
        return self._by_name[behavior_set].m

    def claim_count(self) -> int:
        """How many teammate claims are held, over all behavior sets (for memory checks)."""
        return sum(len(s.claims) + len(s.reset_done) for s in self._sets)

    # -- inputs -------------------------------------------------------------------

    def set_params(self, params: RobotParams) -> None:
        """Replace the parameters (same behavior sets, same order); state is kept."""
        validate(params)
        old = [(b.name, b.task) for b in self._params.behavior_sets]
        new = [(b.name, b.task) for b in params.behavior_sets]
        if old != new:
            raise ValueError("set_params cannot add, remove, rename or retask behavior sets")
        self._params = params
        for s, bs in zip(self._sets, params.behavior_sets, strict=True):
            s.params = bs

    def apply_learned(self, learned: Mapping[str, LearnedRates]) -> None:
        """Overlay L-ALLIANCE parameters on the named behavior sets (see :mod:`.learning`)."""
        for name, rates in learned.items():
            self._by_name[name].learned = rates

    def hear(
        self,
        teammate: str,
        task: str,
        at: float,
        since: float | None = None,
        via: str | None = None,
    ) -> None:
        """r_i received, at time ``at``, r_k's broadcast that it works on ``task``.

        ``since`` is r_k's activation time if its broadcast says so (used by R4 only);
        ``via`` the behavior set r_k works through (for ``claims_via`` parameters).
        Broadcasts about tasks this robot has no behavior set for are ignored.
        """
        if teammate == self._params.robot:
            return
        tau = self._params.tau
        for s in self._by_task.get(task, ()):
            claim = s.claims.get(teammate)
            if claim is None or at - claim.last_heard > tau:
                s.claims[teammate] = _Claim(at, since, via)
                claim = s.claims[teammate]
            else:
                if via is not None:
                    claim.via = via
                if at > claim.last_heard:
                    claim.last_heard = at
                if claim.first_heard is None:
                    claim.first_heard = at
                if since is not None:
                    claim.since = since
            if teammate not in s.reset_done:
                # R2: the first claim by this teammate in the current need cycle.
                s.reset_done.add(teammate)
                s.reset_by.append(teammate)

    def depart(self, teammate: str, at: float) -> None:
        """The transport says r_k is gone. Acted on only with extension R5."""
        del at  # the notice takes effect at the next tick
        if not self._params.extensions.fast_death_notice:
            return
        for s in self._sets:
            s.claims.pop(teammate, None)

    # -- the tick -----------------------------------------------------------------

    def tick(self, now: float, feedback: Mapping[str, bool]) -> TickTrace:
        """Advance every motivational behavior to time ``now``.

        ``feedback`` maps each behavior set name to its sensory feedback; a set that is
        missing counts as 0 (not applicable). Time must not go backwards.
        """
        last = self._last_now
        if last is not None and now < last:
            raise ValueError(f"time went backwards: {now} < {last}")
        dt = 0.0 if last is None else now - last
        self._last_now = now
        p = self._params
        theta = p.theta
        tau = p.tau

        previous = self._active
        ended: EndReason | None = None
        order = self._sets
        if previous is not None and previous.index != 0:
            order = [previous, *(s for s in self._sets if s is not previous)]

        traces: list[SetTrace | None] = [None] * len(self._sets)
        for s in order:
            fb = bool(feedback.get(s.params.name, False))
            if fb and not s.feedback:
                self._start_need_cycle(s)
            s.feedback = fb
            self._prune(s, now, tau)
            is_active = s is self._active
            suppressed = self._active is not None and not is_active

            rate = 0.0
            kind = RateKind.NONE
            rate_from: str | None = None
            qualifying: tuple[str, ...] = ()
            category = 2
            if fb and not suppressed:
                rate, kind, rate_from, qualifying, category = self._impatience(s, now)

            reset_by: tuple[str, ...] = ()
            if s.reset_by:
                if not is_active:  # R3: the reset never touches the active set
                    reset_by = tuple(s.reset_by)
                s.reset_by.clear()

            acquiesce: EndReason | None = None
            active_for = 0.0
            if is_active and s.active_since is not None:
                active_for = now - s.active_since
                acquiesce = self._acquiescence(s, now, active_for)

            m = s.m + rate * dt
            if not fb or suppressed or reset_by or acquiesce is not None:
                m = 0.0
            s.m = m

            if is_active and m == 0.0:
                ended = EndReason.FEEDBACK if acquiesce is None else acquiesce
                self._active = None
                s.active_since = None
                is_active = False

            traces[s.index] = SetTrace(
                name=s.params.name,
                task=s.params.task,
                motivation=m,
                feedback=fb,
                suppressed=suppressed,
                rate=rate,
                rate_kind=kind,
                rate_from=rate_from,
                qualifying=qualifying,
                reset_by=reset_by,
                acquiescence=acquiesce,
                active=is_active,
                active_for=active_for if is_active else 0.0,
                need_cycle=s.cycle,
                category=category,
            )

        activated: _SetState | None = None
        if self._active is None:
            best: _SetState | None = None
            for s in self._sets:
                if s.m >= theta and (best is None or s.m > best.m):
                    best = s
            if best is not None:
                activated = best
                self._active = best
                best.active_since = now
                for s in self._sets:  # cross-inhibition takes effect at once
                    if s is not best:
                        s.m = 0.0
                traces = [
                    self._after_activation(t, s, best)
                    for t, s in zip(traces, self._sets, strict=False)
                ]

        active = self._active
        self._last_trace = TickTrace(
            robot=p.robot,
            now=now,
            dt=dt,
            theta=theta,
            active=None if active is None else active.params.name,
            active_task=None if active is None else active.params.task,
            activated=None if activated is None else activated.params.name,
            deactivated=None if previous is None or ended is None else previous.params.name,
            end_reason=ended,
            sets=tuple(t for t in traces if t is not None),
        )
        return self._last_trace

    def finish(self, reason: EndReason) -> TickTrace:
        """End the active behavior set in the tick just computed, because it said so (its
        step returned done or failed): its motivation drops to 0 as if its feedback had
        fallen, so it may activate again only from zero, in a new need cycle. Returns that
        tick's trace amended."""
        s, last = self._active, self._last_trace
        if s is None or last is None:
            raise ValueError("finish() needs an active behavior set and a tick before it")
        if reason not in (EndReason.DONE, EndReason.FAILED):
            raise ValueError(f"finish() takes done or failed, not {reason}")
        s.m = 0.0
        s.active_since = None
        s.feedback = False
        self._active = None
        sets = tuple(
            msgspec.structs.replace(t, motivation=0.0, active=False, active_for=0.0)
            if t.name == s.params.name
            else t
            for t in last.sets
        )
        self._last_trace = msgspec.structs.replace(
            last,
            active=None,
            active_task=None,
            deactivated=s.params.name,
            end_reason=reason,
            sets=sets,
        )
        return self._last_trace

    # -- the inputs of section 3 ----------------------------------------------------

    @staticmethod
    def _start_need_cycle(s: _SetState) -> None:
        # R1 and R2: claim ages and resets count afresh in each need cycle.
        s.cycle += 1
        s.reset_done.clear()
        s.reset_by.clear()
        for claim in s.claims.values():
            claim.first_heard = None

    @staticmethod
    def _prune(s: _SetState, now: float, tau: float) -> None:
        # A claim ends after τ of silence (R1); nothing older than τ is kept.
        if s.claims:
            stale = [k for k, c in s.claims.items() if now - c.last_heard > tau]
            for k in stale:
                del s.claims[k]

    def _impatience(
        self, s: _SetState, now: float
    ) -> tuple[float, RateKind, str | None, tuple[str, ...], int]:
        slowest = 0.0
        slow_from: str | None = None
        qualifying: list[str] = []
        for mate, claim in s.claims.items():
            age = 0.0 if claim.first_heard is None else now - claim.first_heard
            if age < s.phi(mate, claim.via):
                rate = s.delta_slow(mate, claim.via)
                qualifying.append(mate)
                if slow_from is None or rate < slowest:
                    slowest = rate
                    slow_from = mate
        if slow_from is not None:
            return slowest, RateKind.SLOW, slow_from, tuple(qualifying), 2
        learned = s.learned
        if learned is not None:
            # Category 1: best at the task and nobody is heard on it (claims are all fresh).
            if learned.best and not s.claims and learned.delta_fast_cat1 is not None:
                return learned.delta_fast_cat1, RateKind.FAST, None, (), 1
            if learned.delta_fast_cat2 is not None:
                return learned.delta_fast_cat2, RateKind.FAST, None, (), 2
        return s.params.delta_fast, RateKind.FAST, None, (), 2

    def _acquiescence(self, s: _SetState, now: float, active_for: float) -> EndReason | None:
        if active_for > s.params.lambda_:
            return EndReason.ACQUIESCE_LAMBDA
        if s.claims and active_for > s.psi():
            return EndReason.ACQUIESCE_PSI
        if self._params.extensions.tie_break and s.claims and s.active_since is not None:
            mine = s.active_since
            me = self._params.robot
            holding = 3.0 / self._params.rho  # a claim still being broadcast, not just remembered
            together = 2.0 / self._params.rho  # activations this close count as simultaneous
            for mate, claim in s.claims.items():
                if now - claim.last_heard > holding:
                    continue
                theirs = claim.since if claim.since is not None else claim.start
                if abs(theirs - mine) > together:
                    continue  # not a simultaneous claim: the paper's ψ settles it
                task = s.params.task
                if self._params.extensions.tie_draw:
                    drawn = theirs == mine and _draw(mate, task, mine) < _draw(me, task, mine)
                else:
                    drawn = theirs == mine and mate < me
                if theirs < mine or drawn:
                    return EndReason.TIE_BREAK
        return None

    @staticmethod
    def _after_activation(t: SetTrace | None, s: _SetState, winner: _SetState) -> SetTrace | None:
        if t is None:
            return None
        if s is winner:
            return msgspec.structs.replace(t, active=True, active_for=0.0)
        if t.motivation != 0.0:
            return msgspec.structs.replace(t, motivation=0.0, suppressed=True)
        return t
