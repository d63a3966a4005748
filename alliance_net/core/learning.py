"""L-ALLIANCE: learning the ALLIANCE parameters from observed performance (docs/model.md §5).

Robot r_i keeps, for every task one of its behavior sets serves, a monitor of the
trials of any robot r_k (r_i included) that performs it: the time from the start of
r_k's work on the task to the task's observed completion. From the last N trials:

    task_time_i(k, j) = mean + one (population) standard deviation
    φ_ij(k)      = task_time_i(k, j)
    δ_slow_ij(k) = θ / φ_ij(k)
    ψ_ij         = task_time_i(i, j)
    δ_fast_ij    = θ / (min_delay + (task_time_i(i, j) − low)·scale)   category 2
                 = θ / (max_delay − (task_time_i(i, j) − low)·scale)   category 1
    scale        = (max_delay − min_delay) / (high − low)

with high and low the largest and smallest task_time_i(k, j) over every robot and task
r_i knows of (scale is 0 when they are equal). Category 1 is a task r_i expects to do
better than every teammate it has seen do it, while nobody is heard on it; the core
decides the "nobody is heard" part each tick (:class:`~alliance_net.core.motivation.LearnedRates`).
With no knowledge every value keeps its configured setting and every task is category 2.

A trial is recorded only when one robot alone worked on the task from its start to its
observed completion; efforts shared with, or handed over to, teammates are dropped, since
what changed cannot be attributed to one robot.

A robot also keeps its own trials per behavior set, for a task that two of its sets serve
(find-locations by wall following or by wandering): ψ and δ_fast of a set come from that
set's own trials when it has any, else from the task's. One of its own attempts that ends
without the task done (the set failed, or was given up through ψ or λ) is recorded as a
trial of ``failure_factor`` times the time spent on it, so that a set that keeps failing
for this robot (BLUE's wall following with dead side IRs) is learned to be slow for it
(``failure_factor = 0``: failures are not recorded, as in the paper's monitors, which
record completions only).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from typing import Annotated

import msgspec

from alliance_net.core.motivation import LearnedRates
from alliance_net.core.params import RobotParams

KNOWLEDGE_SCHEMA = 1


class LearningParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Settings of L-ALLIANCE for one robot."""

    trials: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 5
    """N: how many recent trials per (robot, task) make a task time."""
    min_delay: Annotated[float, msgspec.Meta(gt=0.0)] = 1.0
    """Shortest time to reach θ at the fast rate (s)."""
    max_delay: Annotated[float, msgspec.Meta(gt=0.0)] = 30.0
    """Longest time to reach θ at the fast rate (s)."""
    failure_factor: Annotated[float, msgspec.Meta(ge=0.0, le=100.0)] = 2.0
    """A failed or given-up attempt of one of the robot's own sets counts as a trial of this
    many times the time spent on it (0: not recorded)."""
    floor_at_configured: bool = False
    """Extension: a learned φ and ψ is never shorter, and a learned δ_slow never faster, than
    the mission configures, so that a teammate measured a few times on a short task is not
    taken over (or given up on) as soon as it is a little slower than usual. Off: the
    paper's values."""
    strict_categories: bool = False
    """Extension: give category-1 tasks the delays [min_delay, mid] (longest first) and
    category-2 tasks [mid, max_delay] (shortest first), mid halfway, so that a robot
    takes every task it is best at before any other, as the selection algorithm of
    section 5 says; tasks of unknown own time keep their configured rate. Off: the
    paper's formulas, in which both categories share [min_delay, max_delay]."""


class Knowledge(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What one robot has learned, as saved between missions."""

    schema: int
    robot: str
    trials: dict[str, dict[str, list[float]]]
    """robot → task → completion times of its most recent trials, oldest first."""
    sets: dict[str, list[float]] = msgspec.field(default_factory=dict)
    """The robot's own behavior set → times of its own most recent trials with that set
    (failures counted with ``failure_factor``), oldest first."""


def task_time(durations: Iterable[float]) -> float:
    """Mean of the trials plus one population standard deviation."""
    values = list(durations)
    if not values:
        raise ValueError("task_time needs at least one trial")
    mean = sum(values) / len(values)
    var = sum((v - mean) ** 2 for v in values) / len(values)
    return mean + math.sqrt(var)


class Learner:
    """The monitors of one robot and the parameter updates they imply."""

    def __init__(
        self,
        params: RobotParams,
        settings: LearningParams | None = None,
        knowledge: Knowledge | None = None,
    ) -> None:
        self._params = params
        self._settings = settings or LearningParams()
        if self._settings.max_delay <= self._settings.min_delay:
            raise ValueError("max_delay must be greater than min_delay")
        self._tasks = {bs.task for bs in params.behavior_sets}
        self._trials: dict[tuple[str, str], deque[float]] = {}
        self._running: dict[str, dict[str, float]] = {}  # task → robot → start
        self._set_names = {bs.name for bs in params.behavior_sets}
        self._set_trials: dict[str, deque[float]] = {}
        if knowledge is not None:
            for robot, per_task in knowledge.trials.items():
                for task, durations in per_task.items():
                    for d in durations:
                        self.record(robot, task, d)
            for name, durations in knowledge.sets.items():
                for d in durations:
                    self.record_set(name, d)

    @property
    def robot(self) -> str:
        return self._params.robot

    # -- monitors -----------------------------------------------------------------

    def record(self, robot: str, task: str, duration: float) -> None:
        """One completed trial of ``task`` by ``robot`` that took ``duration`` seconds."""
        if task not in self._tasks:
            return
        if not (duration > 0.0 and math.isfinite(duration)):
            return
        q = self._trials.get((robot, task))
        if q is None:
            q = self._trials[(robot, task)] = deque(maxlen=self._settings.trials)
        q.append(duration)

    def record_set(self, name: str, duration: float) -> None:
        """One trial of the robot's own behavior set ``name`` that took ``duration`` s."""
        if name not in self._set_names or not (duration > 0.0 and math.isfinite(duration)):
            return
        q = self._set_trials.get(name)
        if q is None:
            q = self._set_trials[name] = deque(maxlen=self._settings.trials)
        q.append(duration)

    def own_attempt(self, name: str, duration: float, done: bool) -> None:
        """One of the robot's own activations of set ``name`` ended after ``duration`` s,
        with the task done or not (failed, given up): a trial of the set."""
        if done:
            self.record_set(name, duration)
        elif self._settings.failure_factor > 0.0:
            self.record_set(name, duration * self._settings.failure_factor)

    def set_time(self, name: str) -> float | None:
        q = self._set_trials.get(name)
        return task_time(q) if q else None

    def started(self, robot: str, task: str, at: float) -> None:
        """``robot`` began work on ``task`` (its first claim, or r_i's own activation)."""
        if task in self._tasks:
            self._running.setdefault(task, {}).setdefault(robot, at)

    def completed(self, task: str, at: float) -> tuple[str, float] | None:
        """The task was observed done at ``at``.

        A trial is recorded only when exactly one robot worked on the task since it was
        last completed: the completion is then attributable to that robot alone (the
        second assumption of L-ALLIANCE in Parker 1998). Shared or interrupted efforts say
        nothing about any one robot's ability and are dropped.
        """
        workers = self._running.pop(task, {})
        if len(workers) != 1:
            return None
        ((robot, t0),) = workers.items()
        self.record(robot, task, at - t0)
        return robot, at - t0

    def task_time(self, robot: str, task: str) -> float | None:
        q = self._trials.get((robot, task))
        return task_time(q) if q else None

    # -- the parameter updates ------------------------------------------------------

    def rates(self) -> dict[str, LearnedRates]:
        """L-ALLIANCE parameters of every behavior set, from what is known now."""
        theta = self._params.theta
        me = self._params.robot
        times = {key: task_time(q) for key, q in self._trials.items() if q}
        set_times = {name: task_time(q) for name, q in self._set_trials.items() if q}
        s = self._settings
        every = [*times.values(), *set_times.values()]
        if every:
            high = max(every)
            low = min(every)
            scale = (s.max_delay - s.min_delay) / (high - low) if high > low else 0.0
        else:
            low = scale = 0.0
        # "No learned knowledge about team member capabilities": all tasks category 2.
        knows_team = any(robot != me for robot, _ in times)
        out: dict[str, LearnedRates] = {}
        for bs in self._params.behavior_sets:
            task = bs.task
            mine = set_times.get(bs.name, times.get((me, task)))
            others = {r: t for (r, tk), t in times.items() if tk == task and r != me}
            if s.floor_at_configured:
                phi = {r: max(t, bs.phi) for r, t in others.items()}
                slow = {r: min(theta / t, bs.delta_slow) for r, t in others.items()}
            else:
                phi = dict(others)
                slow = {r: theta / t for r, t in others.items()}
            if mine is None:
                unknown = None
                out[bs.name] = LearnedRates(delta_fast_cat2=unknown, phi=phi, delta_slow=slow)
                continue
            # better than every teammate seen at the task, and at least one was seen: with
            # none seen, nothing says the robot is better (a robot whose own attempts all
            # failed would otherwise be "best", and its longest task first)
            best = (
                knows_team
                and bool(others)
                and all(mine < t * (1.0 - 1e-9) for t in others.values())
            )
            psi = max(mine, bs.psi) if s.floor_at_configured else mine
            if s.strict_categories:
                mid = (s.min_delay + s.max_delay) / 2.0
                cat2_delay = mid + (mine - low) * scale / 2.0
                cat1_delay = mid - (mine - low) * scale / 2.0
            else:
                cat2_delay = s.min_delay + (mine - low) * scale
                cat1_delay = s.max_delay - (mine - low) * scale
            out[bs.name] = LearnedRates(
                best=best,
                delta_fast_cat1=theta / cat1_delay,
                delta_fast_cat2=theta / cat2_delay,
                psi=psi,
                phi=phi,
                delta_slow=slow,
            )
        return out

    # -- persistence ------------------------------------------------------------------

    def knowledge(self) -> Knowledge:
        trials: dict[str, dict[str, list[float]]] = {}
        for (robot, task), q in sorted(self._trials.items()):
            if q:
                trials.setdefault(robot, {})[task] = list(q)
        sets = {name: list(q) for name, q in sorted(self._set_trials.items()) if q}
        return Knowledge(
            schema=KNOWLEDGE_SCHEMA, robot=self._params.robot, trials=trials, sets=sets
        )
