"""The baton passing mission's scenario checks (``predicate`` expectations).

Everything comes from the record: the robots' activation spans (which bay each operated,
when), their mission events (the hand-over messages ``D``, ``G``, ``R``, the ``around`` a
robot says when it has carried a baton round a barrier, ``binned`` when it dropped one in
the bin) and the scenario's injections (which robot a fault hit, and when). Bays and
barriers are the mission's own numbers (task ``bay-k``; barrier k lies between bays k and
k+1, its dock is dock k). No check knows a robot by its name or a fault by its time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from alliance_net.messages import MissionEvent
from chaos.expectations import RunData


@dataclass(frozen=True)
class HandOver:
    """One complete hand-over at a dock: the giver's D, the taker's G, the giver's R."""

    dock: int
    baton: str
    giver: str
    taker: str
    offered: float
    grasped: float
    released: float
    height: str

    def row(self) -> dict[str, Any]:
        return {
            "dock": self.dock,
            "baton": self.baton,
            "giver": self.giver,
            "taker": self.taker,
            "D": round(self.offered, 2),
            "G": round(self.grasped, 2),
            "R": round(self.released, 2),
            "height": self.height,
        }


def _dock(m: MissionEvent) -> int:
    return int(m.data.get("dock", 0))


def hand_overs(d: RunData) -> list[HandOver]:
    """Every complete D → G → R sequence in the record, in time order: an R of a giver at
    a dock, the latest G of another robot at that dock before it, and the giver's latest D
    there before that G."""
    offers = d.record.events("D")
    grabs = d.record.events("G")
    out: list[HandOver] = []
    for r in d.record.events("R"):
        dock = _dock(r)
        g = [
            m for m in grabs if _dock(m) == dock and m.robot != r.robot and m.sim_time <= r.sim_time
        ]
        if not g:
            continue
        grab = g[-1]
        o = [
            m
            for m in offers
            if _dock(m) == dock and m.robot == r.robot and m.sim_time <= grab.sim_time
        ]
        if not o:
            continue
        offer = o[-1]
        out.append(
            HandOver(
                dock=dock,
                baton=str(r.data.get("baton", offer.data.get("baton", ""))),
                giver=r.robot,
                taker=grab.robot,
                offered=offer.sim_time,
                grasped=grab.sim_time,
                released=r.sim_time,
                height=str(offer.data.get("height", "")),
            )
        )
    return out


def _arounds(d: RunData) -> list[tuple[float, str, int, str]]:
    return [
        (m.sim_time, m.robot, int(m.data.get("barrier", 0)), str(m.data.get("baton", "")))
        for m in d.record.events("around")
    ]


def _operated(d: RunData) -> set[int]:
    """The bays some robot operated in the run."""
    out = set()
    for s in d.spans:
        if s.task.startswith("bay-"):
            out.add(int(s.task.removeprefix("bay-")))
    return out


def _binned(d: RunData) -> list[str]:
    seen: list[str] = []
    for m in d.record.events("binned"):
        b = str(m.data.get("baton", ""))
        if b not in seen:
            seen.append(b)
    return seen


def every_barrier_by_hand_over(d: RunData, barriers: int = 2) -> tuple[bool, dict[str, Any]]:
    """Every baton that reached the bin crossed every barrier with a robot operating the
    bay beyond it by a hand-over at that barrier's dock (D, G, R), and along each baton's
    way the grasp heights alternate."""
    hos = hand_overs(d)
    binned = _binned(d)
    operated = _operated(d)
    needed = [b for b in range(1, barriers + 1) if b + 1 in operated]
    missing = [
        (baton, b)
        for baton in binned
        for b in needed
        if not any(h.baton == baton and h.dock == b for h in hos)
    ]
    same_height = []
    for baton in binned:
        heights = [h.height for h in hos if h.baton == baton]
        same_height += [
            (baton, heights[i]) for i in range(1, len(heights)) if heights[i] == heights[i - 1]
        ]
    ok = bool(binned) and bool(hos) and not missing and not same_height
    return ok, {
        "hand_overs": [h.row() for h in hos],
        "binned": binned,
        "barriers_with_a_taker": needed,
        "missing": missing,
        "heights_not_alternating": same_height,
    }


def goes_round(d: RunData, fault: str = "", at_least: int = 1) -> tuple[bool, dict[str, Any]]:
    """At least ``at_least`` batons were carried round a barrier (``around``) by the robot
    with them. With ``fault`` (a removal of the robot of some bay k): after the fault took
    effect, a baton went round barrier k-1, the one before that bay, by the robot that
    operated bay k-1."""
    arounds = _arounds(d)
    evidence: dict[str, Any] = {
        "arounds": [(round(t, 2), r, b, baton) for t, r, b, baton in arounds]
    }
    if not fault:
        return len(arounds) >= at_least, evidence
    victim, when = d.faulted.get(fault, ""), d.fault_times.get(fault)
    if not victim or when is None:
        return False, {**evidence, "reason": f"fault {fault!r} did not take effect"}
    bay = _bay_at(d, victim, when)
    if bay is None:
        return False, {**evidence, "reason": f"{victim} operated no bay when removed"}
    before = [
        (t, r, b)
        for t, r, b, _ in arounds
        if t >= when and b == bay - 1 and _bay_at(d, r, t) == bay - 1
    ]
    evidence.update(
        {
            "removed": victim,
            "removed_at": round(when, 2),
            "its_bay": bay,
            "round_the_barrier_before_it": [(round(t, 2), r) for t, r, _ in before],
        }
    )
    return len(before) >= at_least, evidence


def _bay_at(d: RunData, robot: str, t: float) -> int | None:
    """The bay ``robot`` operated at sim time ``t`` (its bay-k span then; a span that ends
    less than a second before counts, since a robot killed at t last decided just before)."""
    found = None
    for s in d.spans:
        mine = s.robot == robot and s.task.startswith("bay-") and s.start <= t + 1e-6
        if mine and (t <= s.end + 1.0 or s.reason == "running"):
            found = int(s.task.removeprefix("bay-"))
    return found


def spare_takes_over(d: RunData, fault: str = "") -> tuple[bool, dict[str, Any]]:
    """After the robot of bay k was removed (``fault``), a robot that operated no bay at
    that moment took bay k up, moved into it, and hand-overs resumed through it: it took
    a baton at dock k-1 or handed one on at dock k."""
    victim, when = d.faulted.get(fault, ""), d.fault_times.get(fault)
    if not victim or when is None:
        return False, {"reason": f"fault {fault!r} did not take effect"}
    bay = _bay_at(d, victim, when)
    if bay is None:
        return False, {"reason": f"{victim} operated no bay when removed", "removed": victim}
    task = f"bay-{bay}"
    idle = {r for r in d.traces if r != victim and _bay_at(d, r, when) is None}
    takers = [s for s in d.spans if s.task == task and s.start >= when and s.robot in idle]
    if not takers:
        return False, {
            "removed": victim,
            "its_bay": bay,
            "idle_robots": sorted(idle),
            "reason": f"no idle robot took {task} up",
        }
    spare, since = takers[0].robot, takers[0].start
    resumed = [
        h
        for h in hand_overs(d)
        if h.grasped >= since
        and ((h.taker == spare and h.dock == bay - 1) or (h.giver == spare and h.dock == bay))
    ]
    return bool(resumed), {
        "removed": victim,
        "removed_at": round(when, 2),
        "its_bay": bay,
        "spare": spare,
        "spare_took_it_at": round(since, 2),
        "hand_overs_through_it": [h.row() for h in resumed],
    }


# -- the checks in words, for the report (chaos.say) -----------------------------------------


def _hand_over_words(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "none"
    first = rows[0]
    return (
        f"{len(rows)} (the first at {first['G']:.1f} s: {first['giver']} gave {first['baton']} "
        f"to {first['taker']} at dock {first['dock']})"
    )


def _times(n: int) -> str:
    return {1: "once", 2: "twice"}.get(n, f"{n} times")


def say_goes_round(ev: dict[str, Any]) -> str:
    arounds = ev.get("arounds", [])
    said = (
        f"Batons were carried round a barrier {_times(len(arounds))}"
        if arounds
        else "No baton was carried round a barrier"
    )
    if arounds:
        t, robot, barrier, baton = arounds[0]
        said += f", the first at {t:.1f} s: {robot} took {baton} round barrier {barrier}"
    if "removed" not in ev:
        return said + "."
    before = ev["round_the_barrier_before_it"]
    if not before:
        return (
            f"{ev['removed']} (bay {ev['its_bay']}) was removed at {ev['removed_at']:.1f} s; "
            f"nobody carried a baton round the barrier before its bay afterwards. {said}."
        )
    t, robot = before[0]
    return (
        f"{ev['removed']}, operating bay {ev['its_bay']}, was removed at "
        f"{ev['removed_at']:.1f} s; {robot}, of the bay before, carried a baton round the "
        f"barrier at {t:.1f} s ({_times(len(before))} in all)."
    )


def say_spare_takes_over(ev: dict[str, Any]) -> str:
    rows = ev["hand_overs_through_it"]
    return (
        f"{ev['removed']}, operating bay {ev['its_bay']}, was removed at "
        f"{ev['removed_at']:.1f} s; {ev['spare']} took bay {ev['its_bay']} up at "
        f"{ev['spare_took_it_at']:.1f} s. Hand-overs through that bay afterwards: "
        f"{_hand_over_words(rows)}."
    )


def say_every_barrier_by_hand_over(ev: dict[str, Any]) -> str:
    missing = ev["missing"]
    heights = ev["heights_not_alternating"]
    gaps = (
        "every binned baton was handed over at every barrier with a robot beyond it"
        if not missing
        else "missing hand-overs: " + ", ".join(f"{b} at dock {k}" for b, k in missing)
    )
    alt = (
        "the grasp heights alternate along each baton's way"
        if not heights
        else "heights not alternating: " + ", ".join(f"{b} ({h})" for b, h in heights)
    )
    return (
        f"{len(ev['binned'])} baton(s) in the bin, {len(ev['hand_overs'])} hand-over(s); "
        f"{gaps}; {alt}."
    )
