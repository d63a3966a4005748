"""The patrol mission's scenario checks (``predicate`` expectations).

Everything comes from the record: the robots' activation spans (from their motivation
traces: who ran which task, when, and why it ended), their ``done`` and ``report``
events, and the scenario's injections (which robot a fault hit, and when). No check
knows a robot by its name or a fault by its time.
"""

from __future__ import annotations

from typing import Any

from alliance_net.record import ActiveSpan as Span
from chaos.expectations import RunData

PATROLS = ("boundary-patrol", "wander-left-side", "wander-right-side")
REPORT = "report"
GAVE_UP = ("acquiesce_psi", "acquiesce_lambda")


def _completions(d: RunData) -> dict[str, Span]:
    """Each patrol task's first completed activation."""
    out: dict[str, Span] = {}
    for s in d.spans:
        if s.task in PATROLS and s.reason == "done" and s.task not in out:
            out[s.task] = s
    return out


def _team(d: RunData) -> list[str]:
    """The robots that decided at all in the run."""
    return sorted(d.traces)


def patrols_split(d: RunData) -> tuple[bool, dict[str, Any]]:
    """Every patrol task was done, and by as many different robots as the team allows
    (three, or the team's size when it is smaller)."""
    done = _completions(d)
    missing = [t for t in PATROLS if t not in done]
    by = {t: s.robot for t, s in done.items()}
    distinct = len(set(by.values()))
    want = min(len(PATROLS), len(_team(d)))
    evidence: dict[str, Any] = {
        "done_by": by,
        "done_at": {t: round(s.end, 2) for t, s in done.items()},
        "robots": distinct,
        "wanted": want,
    }
    if missing:
        evidence["not_done"] = missing
    return not missing and distinct >= want, evidence


def report_after_patrols(d: RunData) -> tuple[bool, dict[str, Any]]:
    """No robot ran report, nor published one, before the last patrol task was done."""
    done = _completions(d)
    if len(done) < len(PATROLS):
        return False, {"reason": "not every patrol task was done", "done": sorted(done)}
    last = max(s.end for s in done.values())
    starts = [(s.robot, round(s.start, 2)) for s in d.spans if s.task == REPORT]
    early = [(r, t) for r, t in starts if t < last]
    reports = d.record.events(REPORT)
    early_reports = [(m.robot, round(m.sim_time, 2)) for m in reports if m.sim_time < last]
    return bool(starts) and not early and not early_reports and bool(reports), {
        "last_patrol_done": round(last, 2),
        "report_activations": starts,
        "reports": [(m.robot, round(m.sim_time, 2)) for m in reports],
        "early": early + early_reports,
    }


def handed_over(
    d: RunData, task: str = "boundary-patrol", faults: str = ""
) -> tuple[bool, dict[str, Any]]:
    """A robot on ``task`` gave it up by acquiescence (ψ or λ) to a teammate that had
    taken the task, and the task was then completed (by whichever robot: in a team of
    two held robots it can come back to the first once they are free). With ``faults``
    (fault ids, comma-separated): the robot that gave up is one that those faults held."""
    ids = [i.strip() for i in faults.split(",") if i.strip()]
    held = {d.faulted[i] for i in ids if d.faulted.get(i)}
    on_task = [s for s in d.spans if s.task == task]
    gave_up = [s for s in on_task if s.reason in GAVE_UP and (not faults or s.robot in held)]
    if not gave_up:
        return False, {
            "reason": f"no robot{' that a fault held' if faults else ''} acquiesced {task}",
            "held": sorted(held),
            "spans": [(s.robot, round(s.start, 1), round(s.end, 1), s.reason) for s in on_task],
        }
    first = gave_up[0]
    # the teammate it gave the task to: on it when it acquiesced (ψ: that is why)
    takers = [
        s for s in on_task if s.robot != first.robot and s.start <= first.end + 1.0 < s.end + 1.0
    ]
    finished = [s for s in on_task if s.reason == "done" and s.end > first.end]
    return bool(takers) and bool(finished), {
        "gave_up": first.robot,
        "gave_up_at": round(first.end, 2),
        "why": first.reason,
        "held": sorted(held),
        "taken_by": sorted({s.robot for s in takers}),
        "done_by": finished[0].robot if finished else None,
        "done_at": round(finished[0].end, 2) if finished else None,
    }


def task_taken_over(d: RunData, fault: str) -> tuple[bool, dict[str, Any]]:
    """The task the fault's robot was on when the fault hit it was later run by another
    robot to completion."""
    victim = d.faulted.get(fault, "")
    if not victim or fault not in d.fault_times:
        return False, {"reason": f"fault {fault!r} did not happen or hit no robot"}
    at = d.fault_times[fault]
    on = [s for s in d.spans if s.robot == victim and s.start <= at + 1e-6]
    task = on[-1].task if on and on[-1].end >= at - 1.0 else None
    if task is None:
        return False, {"reason": f"{victim} was on no task when {fault} hit it", "at": at}
    after = [s for s in d.spans if s.task == task and s.robot != victim and s.start >= at - 1e-6]
    done = [s for s in after if s.reason == "done"]
    added = [i.get("robot") for i in d.injections if i.get("kind") == "add"]
    return bool(done), {
        "victim": victim,
        "at": round(at, 2),
        "task": task,
        "taken_by": [(s.robot, round(s.start, 2)) for s in after],
        "done_by": done[0].robot if done else None,
        "done_at": round(done[0].end, 2) if done else None,
        "by_newcomer": bool(done) and done[0].robot in added,
    }


def newcomer_works(d: RunData, fault: str) -> tuple[bool, dict[str, Any]]:
    """The robot that the ``add`` fault put in joined the team: its agent decided from
    then on (the evidence says what it ran)."""
    robot = d.faulted.get(fault, "")
    if not robot or fault not in d.fault_times:
        return False, {"reason": f"fault {fault!r} did not happen"}
    at = d.fault_times[fault]
    decided = robot in d.traces and any(t >= at for t, _task in d.traces[robot])
    return decided, {
        "robot": robot,
        "joined_at": round(at, 2),
        "decided": decided,
        "ran": sorted({s.task for s in d.spans if s.robot == robot}),
    }
