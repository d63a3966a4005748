"""Checks for scenario expectations that the built-in kinds do not cover (``predicate``)."""

from __future__ import annotations

import itertools
from typing import Any

from alliance_net.messages import MissionEvent
from chaos.expectations import RunData


def _alternation(ends: list[str]) -> float | None:
    if len(ends) < 4:
        return None
    return sum(1 for a, b in itertools.pairwise(ends) if a != b) / (len(ends) - 1)


def returns_to_one_end(d: RunData) -> tuple[bool, dict[str, Any]]:
    """Box pushing: the survivor alternates ends while alone, and mostly keeps to one end
    once the seized teammate is back (mean end alternation of both robots at most 0.7,
    against 1.0 for a robot pushing both ends), unless the box reached the goal first."""
    seized = d.fault_times.get("seize-right")
    back = d.fault_times.get("back")
    if seized is None or back is None:
        return False, {"reason": "the scenario needs faults 'seize-right' and 'back'"}
    pushes = [
        (m.sim_time, m.robot, str(m.data.get("end")))
        for _e, m in d.record.messages(MissionEvent)
        if isinstance(m, MissionEvent) and m.kind == "pushed"
    ]
    alone = _alternation([e for t, r, e in pushes if r == "r2-left" and seized < t < back])
    settle = back + 40.0
    after = {
        r: _alternation([e for t, r2, e in pushes if r2 == r and t > settle])
        for r in ("r2-left", "r2-right")
    }
    shares = [v for v in after.values() if v is not None]
    complete = bool(d.truths) and d.truths[-1].complete
    shared_ok = (len(shares) == 2 and sum(shares) / 2 <= 0.7) or (len(shares) < 2 and complete)
    ok = alone is not None and alone >= 0.75 and shared_ok
    return ok, {"alternation_alone": alone, "alternation_after": after, "settle_from": settle}


def partition_then_one_end(d: RunData) -> tuple[bool, dict[str, Any]]:
    """Box pushing under a partition: while split, each R-2 activates both push tasks;
    some time after the heal, they mostly keep to one end each (mean alternation <= 0.7)."""
    split, joined = d.fault_times.get("split"), d.fault_times.get("join")
    if split is None or joined is None:
        return False, {"reason": "the scenario needs faults 'split' and 'join'"}
    during = {
        r: sorted({task for t, rr, _bs, task in d.acts if rr == r and split < t < joined})
        for r in ("r2-left", "r2-right")
    }
    both = all(set(v) == {"push-left", "push-right"} for v in during.values())
    pushes = [
        (m.sim_time, m.robot, str(m.data.get("end")))
        for _e, m in d.record.messages(MissionEvent)
        if isinstance(m, MissionEvent) and m.kind == "pushed"
    ]
    settle = joined + 40.0
    after = {
        r: _alternation([e for t, r2, e in pushes if r2 == r and t > settle])
        for r in ("r2-left", "r2-right")
    }
    shares = [v for v in after.values() if v is not None]
    complete = bool(d.truths) and d.truths[-1].complete
    shared_ok = (len(shares) == 2 and sum(shares) / 2 <= 0.7) or (len(shares) < 2 and complete)
    return both and shared_ok, {"tasks_while_split": during, "alternation_after": after}
