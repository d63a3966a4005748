"""The box pushing mission's own scenario checks (``predicate`` expectations).

Each finds what it needs in the run itself: the robots are the mission's R-2s that pushed,
and the faults are found by their kind in the scenario's injections (a check may also be
told which fault ids to use, through the expectation's ``args``).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

from alliance_net.messages import MissionEvent
from chaos.expectations import RunData

LEFT, RIGHT = "left", "right"
TIE_RESOLVED = 0.5
"""Sim seconds within which a set that lost a tie-break has given way."""

SETTLE = 40.0
"""Sim seconds after a teammate comes back before its pushes count as settled."""


def _alternation(ends: list[str]) -> float | None:
    if len(ends) < 4:
        return None
    return sum(1 for a, b in itertools.pairwise(ends) if a != b) / (len(ends) - 1)


def _pushes(d: RunData) -> list[tuple[float, str, str]]:
    return [
        (m.sim_time, m.robot, str(m.data.get("end")))
        for _e, m in d.record.messages(MissionEvent)
        if isinstance(m, MissionEvent) and m.kind == "pushed"
    ]


def _first(d: RunData, kinds: tuple[str, ...], after: float = -1.0) -> dict[str, Any] | None:
    for inj in d.injections:
        if inj["kind"] in kinds and d.fault_times.get(inj["id"], inj["sim_time"]) > after:
            return inj
    return None


def _fault(d: RunData, fault_id: str) -> dict[str, Any] | None:
    return next((i for i in d.injections if i["id"] == fault_id), None)


def _settled(after: dict[str, float | None], complete: bool) -> bool:
    """Both robots mostly keep to one end (mean alternation at most 0.7, against 1.0 for a
    robot pushing both ends), unless the box reached the goal before there was enough to
    tell."""
    shares = [v for v in after.values() if v is not None]
    if len(shares) >= 2:
        return sum(shares) / len(shares) <= 0.7
    return complete


def returns_to_one_end(d: RunData, lost: str = "", back: str = "") -> tuple[bool, dict[str, Any]]:
    """A survivor alternates ends while its teammate is gone, and the two mostly keep to
    one end each once the teammate is back (mean end alternation at most 0.7).

    ``lost``: the fault that takes a robot out (default: the first kill, seize or stop);
    ``back``: the one that brings it back (default: the first restart of that robot after).
    """
    out = _fault(d, lost) if lost else _first(d, ("seize", "kill", "stop"))
    if out is None:
        return False, {"reason": "no fault takes a robot out"}
    victim = str(out.get("robot", ""))
    t_out = d.fault_times.get(out["id"], out["sim_time"])
    ret = (
        _fault(d, back)
        if back
        else next(
            (
                i
                for i in d.injections
                if i["kind"] == "restart"
                and i.get("robot") == victim
                and d.fault_times.get(i["id"], i["sim_time"]) > t_out
            ),
            None,
        )
    )
    if ret is None:
        return False, {"reason": f"no fault brings {victim} back"}
    t_back = d.fault_times.get(ret["id"], ret["sim_time"])
    pushes = _pushes(d)
    survivors = sorted({r for _t, r, _e in pushes if r != victim})
    alone = {
        r: _alternation([e for t, r2, e in pushes if r2 == r and t_out < t < t_back])
        for r in survivors
    }
    settle = t_back + SETTLE
    pushers = sorted({r for _t, r, _e in pushes})
    after = {r: _alternation([e for t, r2, e in pushes if r2 == r and t > settle]) for r in pushers}
    complete = bool(d.truths) and d.truths[-1].complete
    # someone covered the missing end: a survivor pushed both ends, alternately
    alone_ok = any(v is not None and v >= 0.75 for v in alone.values())
    ok = alone_ok and _settled(after, complete)
    return ok, {
        "lost": victim,
        "from": t_out,
        "back_at": t_back,
        "alternation_alone": alone,
        "alternation_after": after,
        "settle_from": settle,
    }


def partition_then_one_end(
    d: RunData, split: str = "", join: str = ""
) -> tuple[bool, dict[str, Any]]:
    """Under a partition each R-2 in it activates both push tasks; some time after the heal,
    they mostly keep to one end each (mean alternation at most 0.7).

    ``split``: the partition fault (default: the first transport partition); ``join``: the
    heal that ends it (default: the first heal naming it).
    """
    part = (
        _fault(d, split)
        if split
        else next(
            (
                i
                for i in d.injections
                if i["kind"] == "transport" and i.get("directive", {}).get("kind") == "partition"
            ),
            None,
        )
    )
    if part is None:
        return False, {"reason": "no partition in the run"}
    heal = (
        _fault(d, join)
        if join
        else next(
            (i for i in d.injections if i["kind"] == "heal" and part["id"] in i.get("heals", [])),
            None,
        )
    )
    if heal is None:
        return False, {"reason": f"no heal of {part['id']} in the run"}
    t0 = d.fault_times.get(part["id"], part["sim_time"])
    t1 = d.fault_times.get(heal["id"], heal["sim_time"])
    groups = part.get("directive", {}).get("groups", [])
    split_robots = sorted({r for g in groups for r in g if r in d.robots})
    push_tasks = {"push-left", "push-right"}
    during = {
        r: sorted({task for t, rr, _bs, task in d.acts if rr == r and t0 < t < t1})
        for r in split_robots
    }
    both = bool(during) and all(push_tasks <= set(v) for v in during.values())
    settle = t1 + SETTLE
    pushes = _pushes(d)
    pushers = sorted({r for _t, r, _e in pushes})
    after = {r: _alternation([e for t, r2, e in pushes if r2 == r and t > settle]) for r in pushers}
    complete = bool(d.truths) and d.truths[-1].complete
    return both and _settled(after, complete), {
        "tasks_while_split": during,
        "alternation_after": after,
    }


def one_pusher_per_end(
    d: RunData, heal: str = "", within: float = 15.0, hold: float = 30.0
) -> tuple[bool, dict[str, Any]]:
    """Within ``within`` sim seconds of a heal (a teammate back on the air), the team is
    back to one R-2 per end: from then on, for ``hold`` sim seconds (or until the box
    reaches the goal, or the run ends), every push at an end is by the same robot, the two
    ends by different robots, each end pushed at least once when there is time for it, and
    no two robots are ever active on one end's task at once.

    ``heal``: the heal fault (default: the first heal in the run)."""
    h = _fault(d, heal) if heal else next((i for i in d.injections if i["kind"] == "heal"), None)
    if h is None:
        return False, {"reason": "no heal in the run"}
    t_heal = d.fault_times.get(h["id"], h["sim_time"])
    start = t_heal + within
    done_at = next((t.sim_time for t in d.truths if t.complete), None)
    run_end = d.truths[-1].sim_time if d.truths else start
    end = min(start + hold, run_end, done_at if done_at is not None else math.inf)
    if end <= start:
        complete = done_at is not None and done_at <= start
        return complete, {
            "heal_at": t_heal,
            "reason": "the box reached the goal first" if complete else "the run ended first",
        }
    pushers: dict[str, set[str]] = {LEFT: set(), RIGHT: set()}
    for t, robot, e in _pushes(d):
        if start <= t <= end and e in pushers:
            pushers[e].add(robot)
    overlaps = []
    spans = [s for s in d.spans if s.task.startswith("push-") and s.end > start and s.start < end]
    for a, b in itertools.combinations(spans, 2):
        if a.robot != b.robot and a.task == b.task and a.start < b.end and b.start < a.end:
            if any(s.reason == "tie_break" and s.length <= TIE_RESOLVED for s in (a, b)):
                continue  # a tie at one tick, resolved by the model's tie-break (R4)
            overlaps.append(f"{a.robot} {a.behavior_set} and {b.robot} {b.behavior_set}")
    one_each = all(len(p) <= 1 for p in pushers.values()) and not (
        pushers[LEFT] and pushers[LEFT] == pushers[RIGHT]
    )
    # both ends pushed, when the window is long enough for a push cycle at each end
    enough = end - start >= 12.0
    both = all(pushers.values()) or not enough
    ok = one_each and both and not overlaps
    return ok, {
        "heal_at": t_heal,
        "from": start,
        "to": end,
        "pushers": {e: sorted(p) for e, p in pushers.items()},
        "overlaps": overlaps[:5],
    }


# -- the checks in words, for the report (chaos.say) -----------------------------------------


def _share(v: float | None) -> str:
    return "no pushes" if v is None else f"{100 * v:.0f} %"


def _alternations(after: dict[str, float | None]) -> str:
    return ", ".join(f"{r} {_share(v)}" for r, v in sorted(after.items())) or "nobody pushed"


def say_partition_then_one_end(ev: dict[str, Any]) -> str:
    during = ev["tasks_while_split"]
    split = "; ".join(f"{r} activated {', '.join(ts) or 'nothing'}" for r, ts in during.items())
    return (
        f"While partitioned, {split}. After the heal, the share of pushes that changed "
        f"ends: {_alternations(ev['alternation_after'])} (100 % is one robot pushing both "
        "ends in turn; at most 70 % on average expected)."
    )


def say_returns_to_one_end(ev: dict[str, Any]) -> str:
    return (
        f"{ev['lost']} was out from {ev['from']:.1f} s to {ev['back_at']:.1f} s; meanwhile the "
        f"share of pushes that changed ends was {_alternations(ev['alternation_alone'])} (75 % "
        f"or more expected of a survivor); from {ev['settle_from']:.1f} s on, "
        f"{_alternations(ev['alternation_after'])} (at most 70 % on average expected)."
    )


def say_one_pusher_per_end(ev: dict[str, Any]) -> str:
    if "reason" in ev:
        return f"The heal was at {ev['heal_at']:.1f} s; {ev['reason']}."
    pushers = ev["pushers"]
    ends = "; ".join(
        f"the {end} end pushed by {', '.join(rs) or 'nobody'}" for end, rs in pushers.items()
    )
    overlaps = ev.get("overlaps") or []
    both = (
        f"two robots active on one end's task at once: {', '.join(overlaps)}"
        if overlaps
        else "never two robots on one end's task at once"
    )
    return (
        f"The heal was at {ev['heal_at']:.1f} s; from {ev['from']:.1f} s to {ev['to']:.1f} s, "
        f"{ends}, {both} (one R-2 per end expected)."
    )
