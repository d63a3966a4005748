"""The hazardous waste mission's scenario checks (``predicate`` expectations), and what
``alliance trials`` reads from a run.

Everything is found in the record itself: which robot found the locations (its
``locations`` event), who moved which spill (the spans of the robots' active behavior
sets, from their traces), the reports (``report`` events), and which robot a fault took out
(the scenario's injections). No check knows a robot by its name.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from typing import Any

from alliance_net.messages import WorldState
from alliance_net.record import ActiveSpan as Span
from alliance_net.record import Record
from chaos.expectations import RunData

FIND = "find-locations"
MOVES = ("move-spill-left", "move-spill-right")
REPORT = "report-progress"
TOGETHER = 2.0
"""Sim seconds two robots may both be on a task before one yields: two broadcast periods
(2/ρ), the window in which R4 settles simultaneous activations."""


def completion(d: RunData) -> float | None:
    """When the world first said the mission was complete."""
    return next((t.sim_time for t in d.truths if t.complete), None)


def _end(d: RunData) -> float:
    done = completion(d)
    if done is not None:
        return done
    return d.truths[-1].sim_time if d.truths else 0.0


def _fault(d: RunData, kinds: tuple[str, ...], fault_id: str = "") -> dict[str, Any] | None:
    for inj in d.injections:
        if (fault_id and inj["id"] == fault_id) or (not fault_id and inj["kind"] in kinds):
            return inj
    return None


def _when(d: RunData, inj: dict[str, Any]) -> float:
    return float(d.fault_times.get(inj["id"], inj["sim_time"]))


def _overlaps(ss: list[Span], task: str) -> list[tuple[Span, Span, float]]:
    """Pairs of activations of different robots on ``task`` at once for longer than
    TOGETHER: (the one that started first, the other, how long both were on it)."""
    on = [s for s in ss if s.task == task]
    out = []
    for a, b in itertools.combinations(on, 2):
        if a.robot == b.robot:
            continue
        both = min(a.end, b.end) - max(a.start, b.start)
        if both > TOGETHER:
            first, later = (a, b) if (a.start, a.robot) <= (b.start, b.robot) else (b, a)
            out.append((first, later, round(both, 2)))
    return out


def _report_gaps(d: RunData, start: float, end: float) -> list[float]:
    """The sim seconds between consecutive reports, from ``start`` to ``end`` (the first
    gap from the start, the last to the end)."""
    times = [m.sim_time for m in d.record.events("report") if start <= m.sim_time <= end]
    marks = [start, *times, end]
    return [round(b - a, 2) for a, b in itertools.pairwise(marks)]


def reports_on_time(
    d: RunData, interval: float = 90.0, slack: float = 0.0, after: str = ""
) -> tuple[bool, dict[str, Any]]:
    """The team reported at least every ``interval`` (+ ``slack``) sim seconds, from the
    start (or fault ``after``) to the mission's completion."""
    start = 0.0
    if after:
        inj = _fault(d, (), after)
        if inj is None:
            return False, {"reason": f"no fault {after!r} in the run"}
        start = _when(d, inj)
    end = _end(d)
    gaps = _report_gaps(d, start, end)
    reports = d.record.events("report")
    by: dict[str, int] = {}
    for m in reports:
        by[m.robot] = by.get(m.robot, 0) + 1
    worst = max(gaps, default=0.0)
    return worst <= interval + slack, {
        "longest_gap": worst,
        "allowed": interval + slack,
        "reports": len(reports),
        "by_robot": by,
        "from": start,
        "until": end,
    }


def one_finder_others_wait(d: RunData) -> tuple[bool, dict[str, Any]]:
    """One robot finds the locations while the other two wait: until the first
    ``locations`` event, no robot but its sender works on find-locations (beyond a
    simultaneous start settled at once) and nobody moves a spill."""
    found = d.record.events("locations")
    if not found:
        return False, {"reason": "the locations were never found"}
    first = found[0]
    ss = d.spans
    finder_spans = [s for s in ss if s.robot == first.robot and s.task == FIND]
    others = [
        s
        for s in ss
        if s.robot != first.robot
        and s.start < first.sim_time
        and (s.task in MOVES or (s.task == FIND and s.length > TOGETHER))
    ]
    waiting = sorted(
        {s.robot for s in ss if s.robot != first.robot} | set(d.robots) - {first.robot}
    )
    return not others, {
        "finder": first.robot,
        "by": str(first.data.get("by", "")),
        "found_at": round(first.sim_time, 2),
        "finder_spans": [(s.behavior_set, s.start, s.end, s.reason) for s in finder_spans],
        "others_meanwhile": [(s.robot, s.behavior_set, s.start, s.end) for s in others],
        "waiting": waiting,
    }


def one_robot_per_spill(d: RunData, takeover_after: float = 90.0) -> tuple[bool, dict[str, Any]]:
    """Never two robots on one spill at a time (longer than a simultaneous start), and
    each spill moved by some robot. One overlap is ALLIANCE's own and is allowed: a
    takeover, a robot that starts on a spill once the teammate on it has worked on its
    current object (since its activation, or the last delivery from that site) for
    ``takeover_after`` s, the set's φ in mission.toml; the two then overlap until the
    slower one gives up (ψ) or one of them delivers. Takeovers are listed apart."""
    ss = d.spans
    delivered = d.record.events("delivered")
    clashes: dict[str, list[tuple[str, str, float, float]]] = {}
    takeovers: dict[str, list[tuple[str, str, float, float]]] = {}
    for task in MOVES:
        site = task.removeprefix("move-spill-")
        for first, later, both in _overlaps(ss, task):
            since = max(
                [first.start]
                + [
                    m.sim_time
                    for m in delivered
                    if m.data.get("site") == site and m.sim_time <= later.start
                ]
            )
            seen = (first.robot, later.robot, round(later.start, 2), both)
            if later.start - since >= takeover_after - TOGETHER:
                takeovers.setdefault(task, []).append(seen)
            else:
                clashes.setdefault(task, []).append(seen)
    movers = {task: sorted({s.robot for s in ss if s.task == task}) for task in MOVES}
    ok = not clashes and all(movers.values())
    return ok, {"movers": movers, "clashes": clashes, "takeovers": takeovers}


def _busy(ss: list[Span], robot: str, tasks: tuple[str, ...], start: float, end: float) -> float:
    return sum(
        max(0.0, min(s.end, end) - max(s.start, start))
        for s in ss
        if s.robot == robot and s.task in tasks
    )


def reporter_specializes(d: RunData) -> tuple[bool, dict[str, Any]]:
    """After the locations are found, two robots move the spills and the third reports:
    the robot that reports most moves no spill, and makes most of the reports."""
    found = d.record.events("locations")
    if not found:
        return False, {"reason": "the locations were never found"}
    t0, end = found[0].sim_time, _end(d)
    reports = [m for m in d.record.events("report") if t0 <= m.sim_time <= end]
    if not reports:
        return False, {"reason": "no report after the locations were found"}
    by: dict[str, int] = {}
    for m in reports:
        by[m.robot] = by.get(m.robot, 0) + 1
    reporter = max(by, key=lambda r: (by[r], r))
    ss = d.spans
    moved = round(_busy(ss, reporter, MOVES, t0, end), 2)
    movers = sorted({s.robot for s in ss if s.task in MOVES and s.start >= t0})
    share = by[reporter] / len(reports)
    return moved <= TOGETHER and share > 0.5, {
        "reporter": reporter,
        "reports_by": by,
        "reporter_share": round(share, 2),
        "reporter_moving_s": moved,
        "movers": movers,
    }


def finder_replaced(d: RunData, fault: str = "", wanderer: str = "") -> tuple[bool, dict[str, Any]]:
    """The finder is held (a world ``hold``, or ``fault``): a teammate grows impatient and
    takes find-locations, the held robot acquiesces (gives it up while the teammate is on
    it), the teammate finds the locations; and ``wanderer`` (a robot that has learned that
    wall following is slow for it: BLUE), if it is the one, does it by wandering and never
    by wall following."""
    inj = _fault(d, ("world",), fault)
    if inj is None:
        return False, {"reason": "no world fault in the run"}
    held, t_hold = str(inj.get("robot", "")), _when(d, inj)
    ss = d.spans
    takers = [s for s in ss if s.task == FIND and s.robot != held and s.start >= t_hold]
    if not takers:
        return False, {"held": held, "reason": "no teammate took find-locations"}
    taker = takers[0]
    gave_up = next(
        (
            s
            for s in ss
            if s.robot == held and s.task == FIND and s.end >= taker.start and s.start <= t_hold + 1
        ),
        None,
    )
    acquiesced = gave_up is not None and gave_up.reason.startswith("acquiesce")
    found = [m for m in d.record.events("locations") if m.sim_time >= taker.start]
    by_taker = bool(found) and found[0].robot == taker.robot
    evidence: dict[str, Any] = {
        "held": held,
        "held_at": t_hold,
        "taker": taker.robot,
        "taker_set": taker.behavior_set,
        "took_at": taker.start,
        "held_robot_ended": None if gave_up is None else (gave_up.end, gave_up.reason),
        "found_by": found[0].robot if found else None,
        "found_with": str(found[0].data.get("by", "")) if found else None,
    }
    ok = acquiesced and by_taker
    if wanderer:
        methodical = [
            (s.start, s.end)
            for s in ss
            if s.robot == wanderer and s.behavior_set == "find-locations-methodical"
        ]
        evidence["wanderer_methodical"] = methodical
        ok = ok and not methodical
        if taker.robot == wanderer:
            ok = ok and taker.behavior_set == "find-locations-wander"
    return ok, evidence


def _removed(d: RunData, fault: str) -> tuple[str, float] | None:
    inj = _fault(d, ("seize", "kill", "stop"), fault)
    if inj is None:
        return None
    return str(inj.get("robot", "")), _when(d, inj)


def reporter_takes_the_spill(d: RunData, fault: str = "") -> tuple[bool, dict[str, Any]]:
    """A spill mover is removed: the robot that reported most before, and moved no spill,
    takes over the removed robot's spill; from then on no robot only reports: every report
    is made by a robot that also moves spills, between two of its moves (it interleaves).
    The evidence says which of the remaining robots interleaved (the paper saw both)."""
    out = _removed(d, fault)
    if out is None:
        return False, {"reason": "no fault takes a robot out"}
    victim, t_out = out
    ss = d.spans
    before = [s for s in ss if s.robot == victim and s.task in MOVES and s.start < t_out]
    if not before:
        return False, {"victim": victim, "reason": "the removed robot moved no spill before"}
    spill = before[-1].task
    reports = [m for m in d.record.events("report") if m.sim_time < t_out]
    by: dict[str, int] = {}
    for m in reports:
        if m.robot != victim:
            by[m.robot] = by.get(m.robot, 0) + 1
    reporter = max(by, key=lambda r: (by[r], r)) if by else ""
    took = next((s for s in ss if s.task == spill and s.robot != victim and s.start > t_out), None)
    end = _end(d)
    after_reports: dict[str, int] = {}
    for m in d.record.events("report"):
        if t_out < m.sim_time <= end:
            after_reports[m.robot] = after_reports.get(m.robot, 0) + 1
    survivors = sorted({s.robot for s in ss if s.robot != victim})
    movers_after = sorted({s.robot for s in ss if s.task in MOVES and s.start > t_out})
    interleaved = _reports_between_moves(ss, t_out)
    ok = (
        took is not None
        and took.robot == reporter
        and bool(interleaved)
        and all(r in movers_after for r in after_reports)
    )
    return ok, {
        "removed": victim,
        "at": t_out,
        "its_spill": spill,
        "reporter_before": reporter,
        "taken_by": None if took is None else took.robot,
        "taken_at": None if took is None else took.start,
        "survivors": survivors,
        "movers_after": movers_after,
        "reports_after_by": after_reports,
        "reports_between_moves": interleaved,
    }


def _reports_between_moves(ss: list[Span], after: float) -> dict[str, int]:
    """Robot → how many of its reports after ``after`` came between two of its moves."""
    out: dict[str, int] = {}
    for r in sorted({s.robot for s in ss}):
        mine = [s for s in ss if s.robot == r and s.start > after and s.reason != "tie_break"]
        for a, b, c in _triples(mine):
            if a.task in MOVES and b.task == REPORT and c.task in MOVES and b.reason == "done":
                out[r] = out.get(r, 0) + 1
    return out


def movers_interrupt_to_report(d: RunData, fault: str = "") -> tuple[bool, dict[str, Any]]:
    """The reporter is removed: the spill movers report from then on, each report between
    two of its own spill moves (it interrupts its moving to report)."""
    out = _removed(d, fault)
    if out is None:
        return False, {"reason": "no fault takes a robot out"}
    victim, t_out = out
    ss = d.spans
    end = _end(d)
    movers = sorted({s.robot for s in ss if s.task in MOVES and s.robot != victim})
    interrupted = _reports_between_moves(ss, t_out)
    reports = [m.robot for m in d.record.events("report") if t_out < m.sim_time <= end]
    ok = bool(interrupted) and all(r != victim for r in reports) and bool(reports)
    return ok, {
        "removed": victim,
        "at": t_out,
        "movers": movers,
        "reports_between_moves": interrupted,
        "reports_after": len(reports),
    }


def _triples(xs: list[Span]) -> list[tuple[Span, Span, Span]]:
    return [(xs[i], xs[i + 1], xs[i + 2]) for i in range(len(xs) - 2)]


# -- the optimum that ``alliance trials`` compares with ------------------------------------

REPORT_INTERVAL = 90.0


def optimum(records: list[Record], interval: float = REPORT_INTERVAL) -> dict[str, Any] | None:
    """The best plan of a central allocator that knows every robot's task times as the
    trials measured them (the mean of its activations that ended done, as L-ALLIANCE's
    own task time starts from the mean), over the trials' records: see
    :func:`best_plan`. When one robot did nothing but report in the last trial once the
    locations were found, the result's ``reporter_only`` is the best plan that keeps it to that (see
    :func:`only_reporting`)."""
    times: dict[tuple[str, str], list[float]] = {}
    objects: dict[str, int] = {}
    for rec in records:
        for s in rec.spans():
            if s.reason == "done":
                key = (s.robot, s.behavior_set if s.task == FIND else s.task)
                times.setdefault(key, []).append(s.length)
        per_site = objects_at_start(rec)
        delivered = Counter(f"move-spill-{m.data.get('site', '')}" for m in rec.events("delivered"))
        for site in set(per_site) | set(delivered):
            # (the last object's delivery may end the run before its event is sent, and a
            # scenario may add objects: whichever count is larger)
            n = max(per_site.get(site, 0), delivered.get(site, 0))
            objects[site] = max(objects.get(site, 0), n)
    means = {k: sum(v) / len(v) for k, v in times.items()}
    plan = best_plan(means, objects, interval)
    reporter = sole_reporter(records[-1]) if records else None
    if plan is not None and reporter is not None:
        # the same, with the roles of the last trial's specialist kept: it only reports,
        # and nobody else does (what the team's learned split leaves to allocate)
        split = best_plan(only_reporting(means, reporter), objects, interval)
        if split is not None:
            plan["reporter_only"] = {
                "reporter": reporter,
                "time": split["time"],
                "assignment": split["assignment"],
            }
    return plan


def objects_at_start(rec: Record) -> dict[str, int]:
    """How many spill objects lay nearer each spill site than the other at the start, the
    sites as the finder's ``locations`` event gave them ({} when nobody found them)."""
    found = rec.events("locations")
    first = next((m for _e, m in rec.messages(WorldState) if isinstance(m, WorldState)), None)
    if not found or first is None:
        return {}
    data = found[0].data
    try:
        sites = {
            f"move-spill-{side}": (float(data[f"{side}_x"]), float(data[f"{side}_y"]))
            for side in ("left", "right")
        }
    except (KeyError, TypeError, ValueError):
        return {}
    out = dict.fromkeys(sites, 0)
    for b in first.bodies:
        if b.kind == "spill":
            out[min(sites, key=lambda s: math.dist(sites[s], (b.x, b.y)))] += 1
    return out


def only_reporting(
    times: dict[tuple[str, str], float], reporter: str
) -> dict[tuple[str, str], float]:
    """``times`` as :func:`best_plan` takes them, but ``reporter`` moves no spill and no
    other robot reports (any robot may still be the finder)."""
    return {
        (r, t): v
        for (r, t), v in times.items()
        if t.startswith(FIND) or (t == REPORT) == (r == reporter)
    }


def sole_reporter(rec: Record) -> str | None:
    """The robot that, once the locations were found, did nothing but report (the paper's
    specialist), if exactly one did: the finder may be it."""
    found = rec.events("locations")
    since = found[0].sim_time if found else 0.0
    work: dict[str, set[str]] = {}
    for s in rec.spans():
        if s.start >= since:
            work.setdefault(s.robot, set()).add(s.task)
    only = [r for r, tasks in work.items() if tasks == {REPORT}]
    return only[0] if len(only) == 1 else None


def best_plan(
    times: dict[tuple[str, str], float], objects: dict[str, int], interval: float
) -> dict[str, Any] | None:
    """The shortest completion of a plan made with ``times`` ((robot, find set or task) →
    sim s; a spill task's time is one object's), ``objects`` (spill task → its objects),
    and a report owed every ``interval`` s.

    The plan: one robot finds the locations (with its faster set) while the others wait;
    then every spill object goes to one robot. The mission's rule that one robot at a time
    works on a spill makes each spill a sequence, and a robot does one thing at a time, so
    the moving takes at least the largest load of a robot or of a spill; the reports owed
    while moving fall on one robot (the plan's reporter), in addition to its objects. It
    counts no travel between tasks, no wait for a motivation to reach θ and no
    interference at the goal. Exhaustive search over finder, reporter and the robot of
    every object; a robot never measured at a task is not given it.
    """
    robots = sorted({r for r, _ in times})
    finders = [(r, name) for (r, name) in times if name.startswith(FIND)]
    tasks = [site for site in MOVES for _ in range(objects.get(site, 0))]
    if not finders or not tasks:
        return None
    reporters = [r for r in robots if (r, REPORT) in times] or [""]
    best: tuple[float, tuple[str, str], str, tuple[str, ...]] | None = None
    for finder in finders:
        t_find = times[finder]
        for who in itertools.product(robots, repeat=len(tasks)):
            if any((r, t) not in times for r, t in zip(who, tasks, strict=True)):
                continue
            load = dict.fromkeys(robots, 0.0)
            spill = dict.fromkeys(MOVES, 0.0)
            for r, t in zip(who, tasks, strict=True):
                load[r] += times[(r, t)]
                spill[t] += times[(r, t)]
            for rep in reporters:
                moving = max(*load.values(), *spill.values())
                for _ in range(3):  # the reports owed while moving, to a fixed point
                    owed = math.floor((t_find + moving) / interval) - math.floor(t_find / interval)
                    extra = owed * times[(rep, REPORT)] if rep else 0.0
                    moving = max(
                        *(v + (extra if r == rep else 0.0) for r, v in load.items()),
                        *spill.values(),
                    )
                total = t_find + moving
                if best is None or total < best[0] - 1e-9:
                    best = (total, finder, rep, who)
    if best is None:
        return None
    total, finder, rep, who = best
    assignment: dict[str, list[str]] = {}
    for r, t in zip(who, tasks, strict=True):
        assignment.setdefault(r, []).append(t)
    return {
        "time": round(total, 2),
        "finder": list(finder),
        "find_time": round(times[finder], 2),
        "reporter": rep,
        "assignment": assignment,
        "objects": objects,
        "task_times": {f"{r}/{t}": round(v, 2) for (r, t), v in sorted(times.items())},
    }


# -- the checks in words, for the report (chaos.say) -----------------------------------------


def _counts(by: dict[str, int]) -> str:
    return ", ".join(f"{r} {n}" for r, n in sorted(by.items())) or "none"


def say_reporter_takes_the_spill(ev: dict[str, Any]) -> str:
    taken = (
        f"{ev['taken_by']} took it over at {ev['taken_at']:.1f} s"
        if ev.get("taken_by")
        else "nobody took it over"
    )
    return (
        f"{ev['removed']} was removed at {ev['at']:.1f} s while on {ev['its_spill']}; {taken} "
        f"(the robot that had reported most before: {ev['reporter_before'] or 'none'}). "
        f"Reports afterwards: {_counts(ev['reports_after_by'])}; of them between two moves: "
        f"{_counts(ev['reports_between_moves'])}."
    )


def say_reports_on_time(ev: dict[str, Any]) -> str:
    return (
        f"{ev['reports']} report(s) from {ev['from']:.1f} s to {ev['until']:.1f} s "
        f"({_counts(ev['by_robot'])}); the longest time without one was "
        f"{ev['longest_gap']:.1f} s (at most {ev['allowed']:.1f} s allowed)."
    )


def say_one_robot_per_spill(ev: dict[str, Any]) -> str:
    movers = "; ".join(f"{t}: {', '.join(rs) or 'nobody'}" for t, rs in ev["movers"].items())

    def overlaps(found: dict[str, list[Any]]) -> str:
        rows = [(t, a, b, at, both) for t, xs in found.items() for a, b, at, both in xs]
        return ", ".join(
            f"{a} and {b} on {t} from {at:.1f} s for {both:.1f} s" for t, a, b, at, both in rows
        )

    clashes = overlaps(ev["clashes"]) or "none"
    takeovers = overlaps(ev["takeovers"])
    more = f"; takeovers (allowed): {takeovers}" if takeovers else ""
    return f"Who moved each spill: {movers}. Two robots on one spill at once: {clashes}{more}."
