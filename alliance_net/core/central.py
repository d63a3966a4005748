"""A central dispatcher (as Open-RMF's task dispatcher, or an optimal assignment solver):
a baseline to compare ALLIANCE against, pure (no I/O).

- Every robot sends its ``state`` every ``period`` (and at once when it changes): the
  tasks it could do now (a set's sensory
  feedback on), each with its expected time (L-ALLIANCE's learned time for the set where
  known, else the set's λ), and the task it runs.
- The dispatcher (:class:`Dispatcher`, one process: ``alliance dispatcher``) keeps each
  robot's latest state; a robot silent for ``forget_after`` is gone. Every ``period`` it
  solves the assignment problem over the robots and the tasks some robot could do, the
  cost a robot's expected time (a robot that cannot do a task: not assigned it), each
  task to one robot at most, and sends every robot its ``order``: a task, or none (idle).
  A robot keeps its task unless another assignment saves more than ``keep`` of the cost
  (no flapping between equal robots).
- A robot that failed a task does not offer it for ``retry_after`` (30 sim s): the
  dispatcher then gives it to another robot.
- A robot runs what it was last ordered, while that set's feedback holds
  (:class:`DispatchedAllocator`). With no order for ``order_timeout`` (the dispatcher
  dead, frozen or cut off) it keeps its last task (``without_dispatcher = "keep"``, the
  default) or stops (``"stop"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Annotated, Literal

import msgspec

from alliance_net.core.allocation import TaskAllocator
from alliance_net.core.params import RobotParams
from alliance_net.core.trace import EndReason, TickTrace
from alliance_net.messages import Allocation, Broadcast

DISPATCHER = "dispatcher"
"""The dispatcher's member id, and the sender of its orders."""
Pos = Annotated[float, msgspec.Meta(gt=0.0)]


class CentralParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """The dispatcher's parameters (a mission file's ``[allocation.central]``)."""

    period: Pos = 1.0
    """Sim seconds between two assignments (and two orders to each robot)."""
    order_timeout: Pos = 3.0
    """Sim seconds without an order after which a robot acts on its own (see below)."""
    without_dispatcher: Literal["keep", "stop"] = "keep"
    """What a robot does with no dispatcher heard: keep its last task, or stop."""
    forget_after: Pos = 3.0
    """Sim seconds of a robot's silence after which the dispatcher counts it gone."""
    keep: Annotated[float, msgspec.Meta(ge=0.0, lt=1.0)] = 0.2
    """The share of its cost a robot's current task is let off in the assignment."""
    cost: Literal["learned", "configured"] = "learned"
    """A robot's cost for a task: its expected time from L-ALLIANCE's knowledge where it has
    the trials, else the set's λ (``learned``); or always the set's λ (``configured``)."""


class DispatchedAllocator(TaskAllocator):
    """A robot under a central dispatcher: it reports, and runs what it is told."""

    name = "central"

    def __init__(
        self,
        params: RobotParams,
        next_seq: Callable[[], int],
        spec: CentralParams | None = None,
        expected_time: Callable[[str], float | None] = lambda _name: None,
    ) -> None:
        super().__init__(params, next_seq)
        self.spec = spec or CentralParams()
        self._expected = expected_time if self.spec.cost == "learned" else lambda _n: None
        self.order: tuple[str, float] | None = None
        """(task, sim time) of the last order heard ("" for none)."""
        self._next_state = -math.inf
        self._reported: tuple[tuple[str, ...], str] | None = None
        self._feedback: Mapping[str, bool] = {}

    def cost(self, name: str) -> float:
        t = self._expected(name)
        return t if t is not None else self.sets[name].lambda_

    def on_message(self, m: Allocation, at: float) -> None:
        if m.kind == "order" and m.robot == DISPATCHER and m.to == self.robot:
            self.order = (m.task, at)

    def choose(
        self, now: float, feedback: Mapping[str, bool]
    ) -> tuple[str | None, EndReason | None]:
        self._feedback = feedback
        if self.order is None or now - self.order[1] > self.spec.order_timeout:
            if self.spec.without_dispatcher == "keep":
                return self._active, None  # (None: idle, as it was)
            return None, EndReason.REASSIGNED
        task = self.order[0]
        for name, t in self.task_of.items():
            if t == task and (self.offers(name, feedback, now) or name == self._active):
                return name, None
        return None, EndReason.REASSIGNED

    def outbox(self, now: float, trace: TickTrace) -> list[Broadcast]:
        able = tuple(n for n in self._feedback if self.offers(n, self._feedback, now))
        state = (able, self.active_task or "")
        if now >= self._next_state or state != self._reported:
            costs = {self.task_of[n]: self.cost(n) for n in able}
            self.message("state", now, task=state[1], costs=costs)
            self._reported = state
            self._next_state = now + self.spec.period
        return super().outbox(now, trace)


@dataclass
class _State:
    heard: float
    costs: dict[str, float]
    task: str


class Dispatcher:
    """The dispatcher's decisions: robots' states in, orders out."""

    def __init__(self, spec: CentralParams | None = None) -> None:
        self.spec = spec or CentralParams()
        self.states: dict[str, _State] = {}
        self.assigned: dict[str, str] = {}
        """Robot → the task it was last ordered ("" none)."""
        self._next = 0.0
        self._seq = 0
        self.counters = {"assignments": 0, "reassigned": 0}

    def hear(self, m: Allocation, at: float) -> None:
        if m.kind == "state" and m.robot != DISPATCHER:
            self.states[m.robot] = _State(at, dict(m.costs), m.task)

    def depart(self, robot: str) -> None:
        """A robot gone (its agent left the bus, or the world no longer counts it)."""
        self.states.pop(robot, None)
        self.assigned.pop(robot, None)

    def tick(self, now: float) -> list[Allocation]:
        """Every ``period``: the assignment, and an order to every robot heard."""
        if now + 1e-9 < self._next:
            return []
        self._next = now + self.spec.period
        for r, st in list(self.states.items()):
            if now - st.heard > self.spec.forget_after:
                self.depart(r)
        robots = sorted(self.states)
        plan = assign(
            {r: self.states[r].costs for r in robots},
            {r: self.assigned.get(r) or self.states[r].task for r in robots},
            self.spec.keep,
        )
        self.counters["assignments"] += 1
        out = []
        for r in robots:
            task = plan.get(r, "")
            if self.assigned.get(r, "") not in ("", task):
                self.counters["reassigned"] += 1
            self.assigned[r] = task
            self._seq += 1
            order = Allocation(
                robot=DISPATCHER, kind="order", seq=self._seq, sim_time=now, task=task, to=r
            )
            out.append(order)
        return out


BIG = 1e9
"""The cost of an assignment that cannot be (a robot that cannot do the task)."""


def assign(
    costs: Mapping[str, Mapping[str, float]], current: Mapping[str, str], keep: float = 0.0
) -> dict[str, str]:
    """The optimal assignment of tasks to robots, each robot one task at most and each
    task one robot at most, minimising the sum of the robots' costs (``costs``: robot →
    task → expected time; a task a robot does not list it cannot do). A robot's
    ``current`` task costs it ``keep`` less (a share). Returns robot → task."""
    import numpy as np  # (here: the dispatcher's alone, not every agent's memory)
    from scipy.optimize import linear_sum_assignment

    robots = sorted(costs)
    tasks = sorted({t for c in costs.values() for t in c})
    if not robots or not tasks:
        return {}
    m = np.full((len(robots), len(tasks)), BIG)
    for i, r in enumerate(robots):
        for j, t in enumerate(tasks):
            c = costs[r].get(t)
            if c is not None:
                m[i, j] = c * (1.0 - keep) if current.get(r) == t else c
    rows, cols = linear_sum_assignment(m)
    return {robots[i]: tasks[j] for i, j in zip(rows, cols, strict=True) if m[i, j] < BIG}
