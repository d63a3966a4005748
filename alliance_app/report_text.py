"""A plain-text summary of a run, from its record: what each robot did, what the world says."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

from alliance_net.messages import AgentCrash, BusStats, MissionEvent, WorldTruth
from alliance_net.record import Record


def summarize(directory: Path, faults: list[dict[str, Any]] | None = None) -> str:
    record = Record(directory)
    acts = record.activations()
    per_robot: dict[str, Counter[str]] = defaultdict(Counter)
    for _t, robot, bs, _task in acts:
        per_robot[robot][bs] += 1
    events: dict[str, Counter[str]] = defaultdict(Counter)
    truth: WorldTruth | None = None
    crashes: list[AgentCrash] = []
    for _e, m in record.messages(MissionEvent, WorldTruth, AgentCrash):
        if isinstance(m, AgentCrash):
            crashes.append(m)
        if isinstance(m, MissionEvent):
            detail = ",".join(f"{k}={v}" for k, v in sorted(m.data.items()) if isinstance(v, str))
            events[m.robot][f"{m.kind}({detail})" if detail else m.kind] += 1
        elif isinstance(m, WorldTruth):
            truth = m
    lines = [f"summary of {directory}"]
    if truth is not None:
        done = "yes" if truth.complete else "no"
        lines.append(f"  sim time {truth.sim_time:.2f} s; mission complete: {done}")
        for k, v in sorted(truth.progress.items()):
            lines.append(f"  {k}: {v:.3f}")
    for robot in sorted(set(per_robot) | set(events)):
        sets = ", ".join(f"{k} x{v}" for k, v in sorted(per_robot[robot].items())) or "none"
        evs = ", ".join(f"{k} x{v}" for k, v in sorted(events[robot].items())) or "none"
        lines.append(f"  {robot}: activations {sets}; events {evs}")
    for c in crashes:
        again = "; started again" if c.restarted else ""
        lines.append(
            f"  CRASHED at sim {c.sim_time:.2f} s: agent {c.robot}, {c.cause}{again}: {c.last_line}"
        )
    for f in faults or []:
        if f["kind"] == "crash":
            continue  # (said above, from the record)
        t = float(f["sim_time"])
        line = f"  fault at sim {t:.2f} s: {f['kind']} {f['robot']}"
        if f["kind"] in ("kill", "seize"):
            tasks = {task for at, r, _bs, task in acts if r == f["robot"] and at <= t}
            later = [
                (at, r, task)
                for at, r, _bs, task in acts
                if at > t and r != f["robot"] and task in tasks
            ]
            if later:
                at, r, task = later[0]
                line += f"; {r} took over {task} {at - t:.2f} s later"
            else:
                line += "; nobody took over its tasks"
        lines.append(line)
    if record.undecodable:
        lines.append(f"  {record.undecodable} recorded messages could not be decoded")
    lines.extend(f"  warning: {w}" for w in missing_traffic(directory, record))
    refused = rejections(record)
    if refused:
        total = sum(refused.values())
        top = "; ".join(f"{k} x{n}" for k, n in sorted(refused.items(), key=lambda kv: -kv[1])[:6])
        lines.append(f"  warning: during this run the router refused {total} attempts: {top}")
    elif router_counted(record):
        lines.append("  the router refused nothing during this run")
    from alliance_app.report import foreign_control

    foreign = foreign_control(record)
    if foreign:
        senders = ", ".join(sorted({s for _t, s, _k, _w in foreign}))
        lines.append(
            f"  warning: {len(foreign)} control messages not from the chaos controller "
            f"(senders {senders}): see the report"
        )
    return "\n".join(lines)


def rejections(record: Record) -> dict[str, int]:
    """What the fleet's router refused during the run (its last statistics in the record,
    counted from the run's start): failed TLS handshakes, refused logins by member name,
    and denied messages, each with how many times."""
    last: dict[str, int] = {}
    for e, m in record.messages(BusStats):
        if isinstance(m, BusStats) and m.role == "router" and e.key:
            last = dict(m.rejected)
    return last


def router_counted(record: Record) -> bool:
    """Whether the record has the router's counts (a secured fleet's router counts)."""
    return any(
        isinstance(m, BusStats) and m.role == "router" for _e, m in record.messages(BusStats)
    )


def missing_traffic(directory: Path, record: Record) -> list[str]:
    """A member the fleet started whose traffic never reached the record (its robot's keys
    hold nothing): the recorder could not hear it, and the record says nothing of it."""
    meta = directory / "fleet.json"
    if not meta.exists():
        return []
    try:
        processes = json.loads(meta.read_text()).get("processes") or []
    except ValueError:
        return []
    robots = {str(p["id"]) for p in processes if p.get("role") == "agent" and "id" in p}
    heard: set[str] = set()
    for e in record.entries():
        if e.kind == "msg":
            parts = e.key.split("/")
            if len(parts) > 3 and parts[2] == "robot":
                heard.add(parts[3])
    return [
        f"no message of agent {r} reached the record (could the recorder hear it?)"
        for r in sorted(robots - heard)
    ]
