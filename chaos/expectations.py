"""Checking a scenario's expectations against the record of its run.

Each check returns a :class:`Outcome`: passed or not, and the evidence (times, robots,
values) a reader needs to see why, without opening the record.
"""

from __future__ import annotations

import functools
import importlib
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import msgspec

from alliance_net.messages import Activity, AgentCrash, MotivationTrace, WorldTruth
from alliance_net.record import ActiveSpan, Record
from alliance_net.worlds.spec import WorldSpec, Zone, world_from_data
from chaos.scenario import (
    Advances,
    Expect,
    KeepsTask,
    MissionComplete,
    NoDuplicate,
    OnTask,
    Predicate,
    Progresses,
    RateRatio,
    Takeover,
    Value,
)

LEGACY_CHECK_MODULES = ("chaos.checks",)
"""Where scenario files written for earlier versions say a mission's checks are: the name
after the colon is looked up in the scenario's own mission package."""


@dataclass
class Outcome:
    name: str
    kind: str
    passed: bool
    evidence: dict[str, Any] = field(default_factory=dict)
    check: str = ""
    """A predicate's function (as the scenario names it): what says its evidence in words
    (:mod:`chaos.say`)."""


class RunData:
    """What the checks read from a record, decoded once, and what the controller did."""

    def __init__(
        self,
        record: Record,
        fault_times: dict[str, float],
        faulted: dict[str, str],
        injections: list[dict[str, Any]] | None = None,
        robots: list[str] | None = None,
    ) -> None:
        self.fault_times = fault_times
        """Fault id → the sim time it took effect."""
        self.faulted = faulted
        """Fault id → the robot it acted on (empty for none)."""
        self.injections = injections or []
        """Every fault injected, in order: id, kind, sim_time, robot, and its details."""
        self.robots = robots or []
        """The mission's robots."""
        self.truths = [m for _e, m in record.messages(WorldTruth) if isinstance(m, WorldTruth)]
        self.acts = record.activations()
        self.activity = [
            (m.sim_time, m.robot, m.task)
            for _e, m in record.messages(Activity)
            if isinstance(m, Activity)
        ]

        self.traces: dict[str, list[tuple[float, str | None]]] = {}
        for _e, m in record.messages(MotivationTrace):
            if isinstance(m, MotivationTrace):
                self.traces.setdefault(m.robot, []).append((m.trace.now, m.trace.active_task))
        self.record = record

    @functools.cached_property
    def world(self) -> WorldSpec | None:
        """The world the run was in (its zones, objects, objectives: a check need not repeat
        their coordinates), from the run directory's ``world.json``; None without one."""
        path = self.record.directory / "world.json"
        if not path.is_file():
            return None
        return world_from_data(msgspec.json.decode(path.read_bytes()), str(path))

    def zone(self, name: str) -> Zone:
        """One zone of the run's world, by name."""
        world = self.world
        for z in world.zones if world is not None else ():
            if z.name == name:
                return z
        raise KeyError(f"no zone {name!r} in the run's world")

    @functools.cached_property
    def crashes(self) -> list[AgentCrash]:
        """Agents that crashed, as the launcher said (in the order it saw them)."""
        return [m for _e, m in self.record.messages(AgentCrash) if isinstance(m, AgentCrash)]

    @functools.cached_property
    def spans(self) -> list[ActiveSpan]:
        """Every activation in the record (:meth:`Record.spans`), read once for all checks."""
        return self.record.spans()

    def value(self, key: str, at: float) -> float | None:
        for t in self.truths:
            if t.sim_time >= at and key in t.progress:
                return t.progress[key]
        return None


def stopped_deciding(
    traces: list[tuple[float, str | None]], after: float, gap: float = 1.0
) -> float | None:
    """When a robot's process stopped, by its decisions in the record: its last decision
    before its first silence of more than ``gap`` sim seconds from ``after`` on. None when
    it made no decision then, or never fell silent (nothing to tell from the record)."""
    times = [t for t, _task in traces if t >= after - gap]
    for prev, t in itertools.pairwise(times):
        if t - prev > gap:
            return prev
    return None


def find_check(function: str, mission: str) -> Callable[..., Any]:
    """The function a ``predicate`` expectation names: a name in the mission package's
    checks module, or ``module:function``. A :class:`LookupError` says what is missing."""
    from alliance_net.missions import package_of

    module, sep, name = function.rpartition(":")
    if not sep or module in LEGACY_CHECK_MODULES:
        pkg = package_of(mission)
        if pkg is None or not pkg.checks:
            raise LookupError(f"mission {mission!r} has no checks module for {name!r}")
        module = pkg.checks
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise LookupError(f"a function {name!r} in module {module!r} ({exc})") from None
    if not callable(fn):
        raise LookupError(f"{module}:{name} is not a function")
    return fn  # type: ignore[no-any-return]


def check(e: Expect, d: RunData, mission: str = "") -> Outcome:
    name = e.title
    kind = e.kind
    match e:
        case MissionComplete():
            done = next((t.sim_time for t in d.truths if t.complete), None)
            ok = done is not None and (e.within is None or done <= e.within)
            return Outcome(name, kind, ok, {"completed_at": done, "within": e.within})
        case Takeover():
            t0 = d.fault_times.get(e.after)
            victim = d.faulted.get(e.after, "")
            if t0 is None:
                return Outcome(name, kind, False, {"reason": f"fault {e.after} never happened"})
            later = [
                (t, r) for t, r, _bs, task in d.acts if t > t0 and task == e.task and r != victim
            ]
            if e.robot:
                later = [(t, r) for t, r in later if r == e.robot]
            if not later:
                return Outcome(
                    name, kind, False, {"fault_at": t0, "task": e.task, "taken_over": None}
                )
            t, r = later[0]
            return Outcome(
                name,
                kind,
                t - t0 <= e.within,
                {
                    "fault_at": t0,
                    "task": e.task,
                    "by": r,
                    "at": t,
                    "delay": t - t0,
                    "within": e.within,
                },
            )
        case Advances():
            t0 = d.fault_times.get(e.after)
            if t0 is None:
                return Outcome(name, kind, False, {"reason": f"fault {e.after} never happened"})
            v0, v1 = d.value(e.key, t0), d.value(e.key, t0 + e.within)
            if v1 is None and d.truths:
                v1 = d.truths[-1].progress.get(e.key)
            ok = v0 is not None and v1 is not None and v1 - v0 >= e.by
            return Outcome(
                name,
                kind,
                ok,
                {"key": e.key, "from": t0, "value_then": v0, "value_after": v1, "by": e.by},
            )
        case Value():
            series = [
                t.progress[e.key]
                for t in d.truths
                if e.key in t.progress and (e.until is None or t.sim_time <= e.until)
            ]
            if not series:
                return Outcome(name, kind, False, {"key": e.key, "reason": "never reported"})
            v = {
                "end": series[-1],
                "max_abs": max(abs(x) for x in series),
                "min": min(series),
                "max": max(series),
            }[e.of]
            ok = (e.min is None or v >= e.min) and (e.max is None or v <= e.max)
            return Outcome(
                name, kind, ok, {"key": e.key, "of": e.of, "value": v, "min": e.min, "max": e.max}
            )
        case KeepsTask():
            sets = sorted({task for _t, r, _bs, task in d.acts if r == e.robot})
            ok = bool(sets) and set(sets) <= set(e.tasks)
            return Outcome(
                name, kind, ok, {"robot": e.robot, "activated": sets, "allowed": e.tasks}
            )
        case OnTask():
            ticks = d.traces.get(e.robot, [])
            when = e.at if e.at is not None else (ticks[-1][0] if ticks else 0.0)
            earlier = [task for t, task in ticks if t <= when]
            doing = earlier[-1] if earlier else None
            return Outcome(
                name,
                kind,
                doing == e.task,
                {"robot": e.robot, "at": when, "doing": doing, "expected": e.task},
            )
        case Predicate():
            try:
                fn = find_check(e.function, mission)
                passed, evidence = fn(d, **e.args)
            except Exception as exc:  # a broken predicate fails its expectation, not the run
                error = {"error": f"{type(exc).__name__}: {exc}"}
                return Outcome(name, kind, False, error, e.function)
            return Outcome(name, kind, bool(passed), dict(evidence), e.function)
        case Progresses():
            return _progresses(e, d)
        case RateRatio():
            return _rate_ratio(e, d)
        case NoDuplicate():
            return _no_duplicate(e, d)


def _progresses(e: Progresses, d: RunData) -> Outcome:
    """Every window of ``window`` s from the start (or the fault) on gains at least ``by``."""
    t0 = 0.0
    if e.after:
        at = d.fault_times.get(e.after)
        if at is None:
            return Outcome(e.title, e.kind, False, {"reason": f"fault {e.after} never happened"})
        t0 = at
    series = [(t.sim_time, t.progress[e.key]) for t in d.truths if e.key in t.progress]
    if not series:
        return Outcome(e.title, e.kind, False, {"key": e.key, "reason": "never reported"})
    done = next((t.sim_time for t in d.truths if t.complete), None)
    end = min(x for x in (series[-1][0], done, e.until) if x is not None)
    worst: tuple[float, float] | None = None  # (gain, window start)
    j = 0
    for i, (t, v) in enumerate(series):
        if t + 1e-9 < t0 or t + e.window > end + 1e-9:
            continue
        j = max(j, i)
        while j < len(series) and series[j][0] + 1e-9 < t + e.window:
            j += 1
        if j == len(series):
            break
        gain = series[j][1] - v
        if worst is None or gain < worst[0]:
            worst = (gain, t)
    if worst is None:
        ok = done is not None and done <= t0 + e.window  # no whole window: done first
        return Outcome(e.title, e.kind, ok, {"key": e.key, "from": t0, "until": end, "windows": 0})
    return Outcome(
        e.title,
        e.kind,
        worst[0] >= e.by,
        {
            "key": e.key,
            "from": t0,
            "until": end,
            "window": e.window,
            "least_gain": worst[0],
            "in_window_from": worst[1],
            "at_least": e.by,
        },
    )


def _rate_ratio(e: RateRatio, d: RunData) -> Outcome:
    def rate(w: tuple[float, float]) -> float:
        n = sum(
            1 for t, r, _bs, task in d.acts if r == e.robot and task == e.task and w[0] <= t < w[1]
        )
        return n / (w[1] - w[0])

    before, during = rate(e.before), rate(e.during)
    ratio = during / before if before > 0 else float("inf")
    ok = e.max is None or ratio <= e.max
    return Outcome(
        e.title,
        e.kind,
        ok,
        {
            "robot": e.robot,
            "task": e.task,
            "per_min_before": 60 * before,
            "per_min_during": 60 * during,
            "ratio": ratio,
            "max": e.max,
        },
    )


def _no_duplicate(e: NoDuplicate, d: RunData) -> Outcome:
    """Two robots broadcasting the same task for longer than allowed."""
    spans: dict[tuple[str, str], list[list[float]]] = {}
    for t, r, task in d.activity:
        if e.task and task != e.task:
            continue
        runs = spans.setdefault((r, task), [])
        if runs and t - runs[-1][1] <= 1.5:
            runs[-1][1] = t
        else:
            runs.append([t, t])
    worst: tuple[float, str, str, str, float] | None = None
    items = list(spans.items())
    for i, ((ra, ta), a_runs) in enumerate(items):
        for (rb, tb), b_runs in items[i + 1 :]:
            if ta != tb or ra == rb:
                continue
            for a0, a1 in a_runs:
                for b0, b1 in b_runs:
                    overlap = min(a1, b1) - max(a0, b0)
                    if overlap > 0 and (worst is None or overlap > worst[0]):
                        worst = (overlap, ta, ra, rb, max(a0, b0))
    if worst is None:  # nobody worked on a task another robot worked on at the same time
        evidence: dict[str, Any] = {"longest_overlap": 0.0, "overlaps": "none"}
        return Outcome(e.title, e.kind, True, {**evidence, "allowed": e.longer_than})
    return Outcome(
        e.title,
        e.kind,
        worst[0] <= e.longer_than,
        {
            "longest_overlap": worst[0],
            "task": worst[1],
            "robots": [worst[2], worst[3]],
            "from": worst[4],
            "allowed": e.longer_than,
        },
    )
