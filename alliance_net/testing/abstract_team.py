"""An abstract ALLIANCE team in one process, for property tests and learning experiments.

Tasks are units of work; a robot with an active behavior set for a task does its
work at the robot's rate for that task (two robots on one task do not add up: the task
advances at the faster one's rate, so duplicated effort is pure waste). Robots talk
only through broadcasts of their activity, delivered to every live teammate (optionally
lost at random), exactly as the decision core expects. A robot may fail at a set time:
``crash`` (silent, no more ticks) or ``stuck`` (keeps deciding and broadcasting but
makes no progress).

Nothing here is used by the distributed runtime; it exists to check the decision core
against the guarantees of docs/model.md sections 5 and 6 without processes or physics.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Literal

from alliance_net.core.broadcast import BroadcastSchedule
from alliance_net.core.learning import Knowledge, Learner, LearningParams
from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import BehaviorSetParams, Extensions, RobotParams
from alliance_net.core.trace import EndReason


@dataclass(frozen=True)
class Task:
    name: str
    work: float
    after: tuple[str, ...] = ()
    """Tasks that must be done before this one is applicable (ordering preconditions)."""


@dataclass(frozen=True)
class Robot:
    name: str
    rates: dict[str, float]
    """Work per second on each task the robot can do."""
    fail_at: float | None = None
    failure: Literal["crash", "stuck"] = "crash"


@dataclass(frozen=True)
class Settings:
    theta: float = 10.0
    rho: float = 1.0
    tau: float = 3.0
    delta_fast: float = 2.0
    delta_slow: float = 0.5
    phi: float = 20.0
    psi: float = 15.0
    lambda_: float = 60.0
    extensions: Extensions = field(default_factory=Extensions)
    jitter: float = 0.0
    """Relative random spread of each robot's δ_fast, so identical robots differ."""
    start_spread: float = 0.0
    """Each robot starts deciding at a random time in [0, start_spread] s (processes
    never start at the same instant)."""


@dataclass
class Stint:
    """One activation of a behavior set."""

    robot: str
    task: str
    start: float
    end: float | None = None
    reason: EndReason | None = None


@dataclass
class Result:
    time: float
    done_at: dict[str, float]
    undone: set[str]
    failed: set[str]
    stints: list[Stint]
    knowledge: dict[str, Knowledge]

    @property
    def completion_time(self) -> float | None:
        return max(self.done_at.values()) if not self.undone and self.done_at else None

    def work_by(self, robot: str) -> dict[str, float]:
        """Seconds each task was active on ``robot``."""
        out: dict[str, float] = {}
        for s in self.stints:
            if s.robot == robot:
                end = self.time if s.end is None else s.end
                out[s.task] = out.get(s.task, 0.0) + end - s.start
        return out


class AbstractTeam:
    """Run a mission of abstract tasks with one :class:`MotivationCore` per robot."""

    def __init__(
        self,
        tasks: list[Task],
        robots: list[Robot],
        settings: Settings | None = None,
        *,
        dt: float = 0.1,
        seed: int = 0,
        loss: float = 0.0,
        learning: LearningParams | None = None,
        knowledge: dict[str, Knowledge] | None = None,
        explore: bool = False,
    ) -> None:
        """With ``learning``, every robot observes its team and learns; with ``explore``
        it only observes (its parameters stay the configured, jittered ones), as in an
        exploration trial whose purpose is to gather knowledge."""
        self.tasks = {t.name: t for t in tasks}
        self.robots = {r.name: r for r in robots}
        self.settings = settings or Settings()
        self.dt = dt
        self.loss = loss
        self.rng = random.Random(seed)
        self.remaining = {t.name: t.work for t in tasks}
        self.done_at: dict[str, float] = {}
        self.cores: dict[str, MotivationCore] = {}
        self.schedules: dict[str, BroadcastSchedule] = {}
        self.learners: dict[str, Learner] = {}
        self.explore = explore
        self.stints: list[Stint] = []
        self._open: dict[str, Stint] = {}
        self._feedback: dict[str, dict[str, bool]] = {}
        names = [r.name for r in robots]
        self.start_at = {r.name: self.rng.uniform(0.0, self.settings.start_spread) for r in robots}
        for r in robots:
            params = self._params(r, [n for n in names if n != r.name])
            self.cores[r.name] = MotivationCore(params)
            self.schedules[r.name] = BroadcastSchedule(params.rho)
            self._feedback[r.name] = {}
            if learning is not None:
                prior = (knowledge or {}).get(r.name)
                learner = Learner(params, learning, prior)
                self.learners[r.name] = learner
                if not explore:
                    self.cores[r.name].apply_learned(learner.rates())

    def _params(self, r: Robot, mates: list[str]) -> RobotParams:
        s = self.settings
        sets = []
        for task in self.tasks:
            if r.rates.get(task, 0.0) <= 0.0:
                continue
            fast = s.delta_fast * (1.0 + self.rng.uniform(-s.jitter, s.jitter))
            sets.append(
                BehaviorSetParams(
                    name=task,
                    task=task,
                    delta_fast=max(fast, s.delta_slow * 1.01),
                    delta_slow=s.delta_slow,
                    phi=s.phi,
                    psi=s.psi,
                    lambda_=s.lambda_,
                )
            )
        return RobotParams(
            robot=r.name,
            theta=s.theta,
            rho=s.rho,
            tau=s.tau,
            tasks=list(self.tasks),
            teammates=mates,
            behavior_sets=sets,
            extensions=s.extensions,
        )

    # -- the world ------------------------------------------------------------------

    def _applicable(self, task: str) -> bool:
        t = self.tasks[task]
        return task not in self.done_at and all(d in self.done_at for d in t.after)

    def _failed(self, r: Robot, now: float) -> bool:
        return r.fail_at is not None and now >= r.fail_at

    def failed_robots(self, now: float) -> set[str]:
        return {n for n, r in self.robots.items() if self._failed(r, now)}

    def run(self, until: float, stop_when_idle: bool = True) -> Result:
        """Step to ``until`` seconds, or until every task is done."""
        now = 0.0
        steps = round(until / self.dt)
        for step in range(steps + 1):
            now = step * self.dt
            self._step(now)
            if not self.remaining or (stop_when_idle and self._settled(now)):
                break
        for name in self.learners:  # the robots observe the last completions too
            if not self._failed(self.robots[name], now):
                core = self.cores[name]
                fb = {bs.name: self._applicable(bs.task) for bs in core.params.behavior_sets}
                self._observe_feedback(name, fb, now)
        for stint in self._open.values():
            stint.end = now
        self._open.clear()
        return Result(
            time=now,
            done_at=dict(self.done_at),
            undone=set(self.remaining),
            failed=self.failed_robots(now),
            stints=self.stints,
            knowledge={n: lr.knowledge() for n, lr in self.learners.items()},
        )

    def _settled(self, now: float) -> bool:
        """No live robot can still make progress on any applicable task."""
        for _name, r in self.robots.items():
            if self._failed(r, now):
                continue
            for task in self.remaining:
                if r.rates.get(task, 0.0) > 0.0 and self._applicable(task):
                    return False
        return True

    def _step(self, now: float) -> None:
        outbox: list[tuple[str, str]] = []
        progress: dict[str, float] = {}
        for name, robot in self.robots.items():
            if now < self.start_at[name]:
                continue
            if self._failed(robot, now) and robot.failure == "crash":
                self._close(name, now, None)
                continue
            core = self.cores[name]
            feedback = {bs.name: self._applicable(bs.task) for bs in core.params.behavior_sets}
            self._observe_feedback(name, feedback, now)
            trace = core.tick(now, feedback)
            if trace.deactivated is not None:
                self._close(name, now, trace.end_reason)
            if trace.activated is not None and trace.active_task is not None:
                stint = Stint(name, trace.active_task, now)
                self.stints.append(stint)
                self._open[name] = stint
                if name in self.learners:
                    self.learners[name].started(name, trace.active_task, now)
            task = trace.active_task
            if self.schedules[name].due(now, task) and task is not None:
                outbox.append((name, task))
            if task is not None and not self._failed(robot, now) and task in self.remaining:
                # Redundant effort is wasted: a task advances at its fastest worker's rate.
                progress[task] = max(progress.get(task, 0.0), robot.rates[task])
        for task, rate in progress.items():
            self.remaining[task] -= rate * self.dt
        for task in [t for t, w in self.remaining.items() if w <= 1e-9]:
            del self.remaining[task]
            self.done_at[task] = now
        self._deliver(outbox, now)

    def _observe_feedback(self, name: str, feedback: dict[str, bool], now: float) -> None:
        learner = self.learners.get(name)
        previous = self._feedback[name]
        if learner is not None:
            for bs, fb in feedback.items():
                if previous.get(bs) and not fb:
                    # The task's feedback fell: r_i observes it done.
                    task = self.cores[name].params.behavior_set(bs).task
                    if learner.completed(task, now) and not self.explore:
                        self.cores[name].apply_learned(learner.rates())
        self._feedback[name] = feedback

    def _deliver(self, outbox: list[tuple[str, str]], now: float) -> None:
        for sender, task in outbox:
            since = self.cores[sender].active_since
            for name, robot in self.robots.items():
                if name == sender or (self._failed(robot, now) and robot.failure == "crash"):
                    continue
                if self.loss and self.rng.random() < self.loss:
                    continue
                self.cores[name].hear(sender, task, now, since)
                if name in self.learners:
                    self.learners[name].started(sender, task, now)

    def _close(self, name: str, now: float, reason: EndReason | None) -> None:
        stint = self._open.pop(name, None)
        if stint is not None:
            stint.end = now
            stint.reason = reason
