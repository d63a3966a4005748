"""The decisions of the box pushing mission (seed 001), in one process, with no physics.

Two (or more) R-2 robots, each with the behavior sets push-left and push-right. The
sensory feedback of push-left is "the right end was pushed last" and of push-right
"the left end was pushed last", from the robot's own pushes and the "pushed at
<end>" events its teammates broadcast after each push. At the start each robot
believes that the end opposite to it was just pushed, as in the paper. An active
push set first moves to its end (``travel_time``) if the robot is not there, then
pushes for ``push_time``, then announces the push; its feedback then falls and the
set ends.

A robot can be killed (it stops deciding and broadcasting) and added back (a fresh
process: new core, initial beliefs) at given times. Every broadcast and every push is
logged, so a test can compare the measured takeover delay with the one predicted
from θ, δ_slow, δ_fast, τ and φ (:func:`predicted_activation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from alliance_net.core.broadcast import BroadcastSchedule
from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import BehaviorSetParams, Extensions, RobotParams
from alliance_net.core.trace import TickTrace

LEFT, RIGHT = "left", "right"
TASKS = ("push-left", "push-right")


def other(end: str) -> str:
    return RIGHT if end == LEFT else LEFT


@dataclass(frozen=True)
class BoxPushSettings:
    theta: float = 10.0
    rho: float = 2.0
    tau: float = 10.0
    delta_fast: float = 10.0
    """θ/δ_fast = 1 s: the short gap between alternating pushes."""
    delta_slow: float = 10.0 / 6.0
    """θ/δ_slow = 6 s: the pause before a survivor takes over the other end."""
    phi: float = 8.0
    psi: float = 12.0
    lambda_: float = 30.0
    push_time: float = 4.0
    travel_time: float = 3.0
    dt: float = 0.05
    extensions: Extensions = field(default_factory=Extensions)


@dataclass
class Push:
    robot: str
    end: str
    activated: float
    pushed: float | None = None
    """When the push itself began (after any travel)."""
    done: float | None = None


@dataclass
class _Body:
    name: str
    at: str
    belief: str
    core: MotivationCore
    schedule: BroadcastSchedule
    push: Push | None = None
    travel_left: float = 0.0
    push_left: float = 0.0
    finished: str | None = None
    """A push set whose push just completed: its feedback is 0 for one tick (task done)."""


class BoxPushDecisions:
    """R-2 robots deciding box pushes with the ALLIANCE core, robot failures on a timeline."""

    def __init__(
        self,
        robots: dict[str, str],
        settings: BoxPushSettings | None = None,
        start_at: dict[str, float] | None = None,
    ) -> None:
        """``robots`` maps each robot name to the end of the box it starts at; ``start_at``
        delays a robot's first tick (processes never start at the same instant)."""
        self.settings = settings or BoxPushSettings()
        self.start_ends = dict(robots)
        self.bodies: dict[str, _Body] = {}
        self.pushes: list[Push] = []
        self.broadcasts: list[tuple[float, str, str]] = []
        """(time, robot, task) of every activity broadcast."""
        self.events: list[tuple[float, str, str]] = []
        """(time, robot, end) of every "pushed at <end>" announcement."""
        self.traces: dict[str, list[TickTrace]] = {name: [] for name in robots}
        self.now = 0.0
        self._pending = dict(start_at or {})
        for name in robots:
            if name not in self._pending:
                self._spawn(name)

    def params(self, name: str) -> RobotParams:
        s = self.settings
        mates = [n for n in self.start_ends if n != name]
        sets = [
            BehaviorSetParams(
                name=task,
                task=task,
                delta_fast=s.delta_fast,
                delta_slow=s.delta_slow,
                phi=s.phi,
                psi=s.psi,
                lambda_=s.lambda_,
            )
            for task in TASKS
        ]
        return RobotParams(
            robot=name,
            theta=s.theta,
            rho=s.rho,
            tau=s.tau,
            tasks=list(TASKS),
            teammates=mates,
            behavior_sets=sets,
            extensions=s.extensions,
        )

    def _spawn(self, name: str) -> None:
        end = self.start_ends[name]
        params = self.params(name)
        self.bodies[name] = _Body(
            name=name,
            at=end,
            belief=other(end),  # "thinks the opposite end has just been pushed"
            core=MotivationCore(params),
            schedule=BroadcastSchedule(params.rho),
        )

    def kill(self, name: str) -> None:
        body = self.bodies.pop(name)
        if body.push is not None and body.push.done is None:
            self.pushes.remove(body.push)

    def add_back(self, name: str) -> None:
        self._spawn(name)

    def run(
        self,
        until: float,
        kill: dict[str, float] | None = None,
        revive: dict[str, float] | None = None,
    ) -> None:
        timeline = sorted(
            [(t, "start", n) for n, t in self._pending.items()]
            + [(t, "kill", n) for n, t in (kill or {}).items()]
            + [(t, "start", n) for n, t in (revive or {}).items()]
        )
        self._pending.clear()
        dt = self.settings.dt
        while self.now <= until + 1e-9:
            while timeline and self.now >= timeline[0][0] - 1e-9:
                _, what, name = timeline.pop(0)
                if what == "kill":
                    self.kill(name)
                else:
                    self.add_back(name)
            self._step(self.now)
            self.now = round(self.now + dt, 9)

    def _step(self, now: float) -> None:
        s = self.settings
        out_activity: list[tuple[str, str, float | None]] = []
        out_events: list[tuple[str, str]] = []
        for body in list(self.bodies.values()):
            feedback = {"push-left": body.belief == RIGHT, "push-right": body.belief == LEFT}
            if body.finished is not None:
                feedback[body.finished] = False
                body.finished = None
            trace = body.core.tick(now, feedback)
            self.traces[body.name].append(trace)
            if trace.activated is not None:
                end = LEFT if trace.activated == "push-left" else RIGHT
                body.push = Push(body.name, end, now)
                self.pushes.append(body.push)
                body.travel_left = 0.0 if body.at == end else s.travel_time
                body.push_left = s.push_time
            elif trace.deactivated is not None and body.push is not None and body.push.done is None:
                self.pushes.remove(body.push)  # acquiesced before the push was done
                body.push = None
            task = trace.active_task
            if body.schedule.due(now, task) and task is not None:
                out_activity.append((body.name, task, body.core.active_since))
            push = body.push
            if task is not None and push is not None and push.done is None:
                if body.travel_left > 1e-9:
                    body.travel_left -= s.dt
                    if body.travel_left <= 1e-9:
                        body.at = push.end
                else:
                    if push.pushed is None:
                        body.at = push.end
                        push.pushed = now
                    body.push_left -= s.dt
                    if body.push_left <= 1e-9:
                        push.done = now
                        body.belief = push.end
                        body.finished = trace.active
                        out_events.append((body.name, push.end))
        for sender, task, since in out_activity:
            self.broadcasts.append((now, sender, task))
            for name, body in self.bodies.items():
                if name != sender:
                    body.core.hear(sender, task, now, since)
        for sender, end in out_events:
            self.events.append((now, sender, end))
            for name, body in self.bodies.items():
                if name != sender:
                    body.belief = end

    # -- reading the log ---------------------------------------------------------------

    def pushes_by(self, robot: str, after: float = 0.0, before: float = float("inf")) -> list[Push]:
        return [p for p in self.pushes if p.robot == robot and after <= p.activated < before]

    def last_broadcast(self, robot: str, task: str, before: float) -> float | None:
        times = [t for t, r, k in self.broadcasts if r == robot and k == task and t <= before]
        return max(times) if times else None

    def first_broadcast(self, robot: str, task: str, after: float, before: float) -> float | None:
        times = [
            t for t, r, k in self.broadcasts if r == robot and k == task and after < t <= before
        ]
        return min(times) if times else None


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
