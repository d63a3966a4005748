"""The area watch mission's scenario checks (``predicate`` expectations).

Everything comes from the record: the robots' activation spans and the scenario's
injections (which robot a fault hit, and when). No check knows a robot by its name or a
fault by its time.
"""

from __future__ import annotations

from typing import Any

from chaos.expectations import RunData

DEATHS = ("kill", "seize", "stop", "replace")
"""The faults after which a robot's agent is gone for good (unless restarted)."""


def every_dead_robots_task_taken_over(
    d: RunData, within: float = 60.0, at_least: int = 1
) -> tuple[bool, dict[str, Any]]:
    """Every robot a fault killed, seized, stopped or replaced while it was on a task: a
    teammate took that task up within ``within`` sim seconds, and that task was then done
    by someone. ``at_least`` such deaths must have happened (else nothing was shown)."""
    rows: list[dict[str, Any]] = []
    for inj in d.injections:
        victim = str(inj.get("robot", ""))
        if inj.get("kind") not in DEATHS or not victim:
            continue
        at = float(inj["sim_time"])
        on = [s for s in d.spans if s.robot == victim and s.start <= at + 1e-6]
        task = on[-1].task if on and on[-1].end >= at - 1.0 else None
        if task is None:
            continue  # it was on no task: nothing to take over
        later = [s for s in d.spans if s.task == task and s.robot != victim and s.start >= at]
        first = min(later, key=lambda s: s.start, default=None)
        done = [s for s in d.spans if s.task == task and s.reason == "done" and s.end >= at]
        rows.append(
            {
                "fault": inj.get("id"),
                "victim": victim,
                "task": task,
                "at": round(at, 2),
                "taken_by": first.robot if first else None,
                "after": round(first.start - at, 2) if first else None,
                "done": bool(done),
            }
        )
    late = [r for r in rows if r["after"] is None or r["after"] > within or not r["done"]]
    ok = len(rows) >= at_least and not late
    return ok, {
        "deaths on a task": len(rows),
        "taken over in time and done": len(rows) - len(late),
        "within": within,
        "worst": max((r["after"] for r in rows if r["after"] is not None), default=None),
        "not taken over": late,
    }


def team_size(d: RunData, at_least: int) -> tuple[bool, dict[str, Any]]:
    """At least ``at_least`` robots decided in the run (the large team really ran)."""
    return len(d.traces) >= at_least, {"robots that decided": len(d.traces)}
