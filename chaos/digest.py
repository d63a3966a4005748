"""A run's decision digest: what to compare when two runs should be the same run.

For each robot, its decisions in order: (sim time, ``+`` activated / ``-`` deactivated,
behavior set, the reason it ended); in lockstep, what it heard, in order: (the sim time of
the frame that delivered it, sender, ``activity`` or the event's kind, the sender's number),
as the world's frames carried it; and the ground truth at fixed sim times, rounded.
``sha256`` hashes all of it, so two verdicts compare at a glance; :func:`first_difference`
says where two digests part.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from alliance_net.messages import Activity, MotivationTrace, SensorFrame, WorldTruth
from alliance_net.record import Record

TRUTH_EVERY = 5.0
"""Sim seconds between two samples of the ground truth."""
DIGITS = 4
"""Rounding of the ground truth's values."""


def decision_digest(record: Record) -> dict[str, Any]:
    decisions: dict[str, list[list[Any]]] = {}
    heard: dict[str, dict[int, list[list[Any]]]] = {}
    truths: list[WorldTruth] = []
    for _e, m in record.messages(MotivationTrace, WorldTruth, SensorFrame):
        if isinstance(m, SensorFrame):
            if m.inbox:  # (a frame sent again is the same frame: its number counts once)
                heard.setdefault(m.robot, {})[m.seq] = [
                    [
                        round(m.sim_time, 3),
                        b.robot,
                        "activity" if isinstance(b, Activity) else b.kind,
                        b.seq,
                    ]
                    for b in m.inbox
                ]
        elif isinstance(m, MotivationTrace):
            t = m.trace
            mine = decisions.setdefault(m.robot, [])
            if t.deactivated is not None:
                reason = t.end_reason.value if t.end_reason is not None else ""
                mine.append([round(t.now, 3), "-", t.deactivated, reason])
            if t.activated is not None:
                mine.append([round(t.now, 3), "+", t.activated, ""])
        elif isinstance(m, WorldTruth):
            truths.append(m)
    for mine in decisions.values():
        mine.sort(key=lambda d: d[0])  # (stable: a tick's end before its start)
    truths.sort(key=lambda t: t.sim_time)
    samples: list[list[Any]] = []
    mark, i = 0.0, 0
    while i < len(truths):
        while i < len(truths) and truths[i].sim_time + 1e-9 < mark:
            i += 1
        if i == len(truths):
            break
        truth = truths[i]
        values = {k: round(v, DIGITS) for k, v in sorted(truth.progress.items())}
        samples.append([mark, round(truth.sim_time, 3), values, truth.complete])
        mark += TRUTH_EVERY
    body: dict[str, Any] = {"decisions": dict(sorted(decisions.items())), "truth": samples}
    if heard:
        body["heard"] = {
            r: [x for _seq, xs in sorted(frames.items()) for x in xs]
            for r, frames in sorted(heard.items())
        }
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return {"sha256": hashlib.sha256(text.encode()).hexdigest(), **body}


def first_difference(a: dict[str, Any], b: dict[str, Any]) -> str | None:
    """Where two digests first differ, as a sentence (None: they are the same)."""
    if a.get("sha256") == b.get("sha256"):
        return None
    found: list[tuple[float, str]] = []
    da, db = a.get("decisions", {}), b.get("decisions", {})
    for robot in sorted(set(da) | set(db)):
        part = _parting(da.get(robot, []), db.get(robot, []))
        if part is not None:
            t, i, x, y = part
            found.append((t, f"{robot}'s decision {i + 1}: {_say(x)} against {_say(y)}"))
    ha, hb = a.get("heard", {}), b.get("heard", {})
    for robot in sorted(set(ha) | set(hb)):
        part = _parting(ha.get(robot, []), hb.get(robot, []))
        if part is not None:
            t, i, x, y = part
            found.append(
                (t, f"what {robot} heard, message {i + 1}: {_heard(x)} against {_heard(y)}")
            )
    part = _parting(a.get("truth", []), b.get("truth", []))
    if part is not None:
        t, _i, x, y = part
        found.append((t, f"the ground truth at sim {t:g} s: {_truth(x)} against {_truth(y)}"))
    if not found:
        return "the digests differ in their hash only"
    t, text = min(found)
    return f"first difference at sim {t:.2f} s: {text}"


def _parting(
    xs: list[list[Any]], ys: list[list[Any]]
) -> tuple[float, int, list[Any] | None, list[Any] | None] | None:
    """The first place two lists of [sim time, ...] entries differ: (its time, index, the
    two entries, None for one that ran out), or None."""
    for i in range(max(len(xs), len(ys))):
        x = xs[i] if i < len(xs) else None
        y = ys[i] if i < len(ys) else None
        if x != y:
            return min(v[0] for v in (x, y) if v is not None), i, x, y
    return None


def _say(d: list[Any] | None) -> str:
    if d is None:
        return "nothing"
    t, sign, name, reason = d
    what = "activated" if sign == "+" else f"ended ({reason})" if reason else "ended"
    return f"{name} {what} at {t:.2f} s"


def _heard(x: list[Any] | None) -> str:
    if x is None:
        return "nothing"
    t, sender, kind, seq = x
    return f"{sender}'s {kind} {seq} at {t:.2f} s"


def _truth(x: list[Any] | None) -> str:
    if x is None:
        return "nothing"
    return ", ".join(f"{k} {v}" for k, v in x[2].items())
