"""Run a scenario against a fleet, then judge what the team did.

The controller is handed a fleet (:class:`chaos.fleet.Fleet`: one the application started,
or one it attached to) and never builds one. It injects each fault of the timeline when
its time or trigger comes (process faults through the fleet, transport faults as
directives on ``chaos/transport`` that it renews while they last, world faults on
``chaos/world``), logs every injection, heals everything at the end (also when
interrupted; directives expire by themselves if the controller itself dies), and checks
the expectations against the record. ``DIR/verdict.json`` holds every expectation with
its evidence, the injections, and each member's malformed-message count.
"""

from __future__ import annotations

import functools
import json
import signal
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from alliance_net.messages import (
    AgentCrash,
    FaultDirective,
    HealDirective,
    WorldControl,
    WorldFault,
    WorldHeal,
)
from alliance_net.record import Record
from alliance_net.waiting import wait_until
from chaos.digest import decision_digest
from chaos.expectations import Outcome, RunData, check, stopped_deciding
from chaos.fleet import Fleet
from chaos.scenario import (
    Activated,
    Add,
    Fault,
    Freeze,
    Heal,
    Kill,
    Replace,
    Restart,
    Scenario,
    Seize,
    Stop,
    Thaw,
    Transport,
    Trigger,
    WorldChange,
)

HOLD_EVERY = 0.5
"""Lockstep: sim seconds between two holds of the world when no fault is due sooner (the
controller looks at triggers and completion at each hold, at the same steps every run)."""
SETTLE_TIMEOUT = 10.0
"""Wall seconds a hold waits for every member to confirm the faults in force."""
RENEW_EVERY = 1.0
"""Wall seconds between renewals of the transport directives in force."""
LIFETIME = 5.0
"""Wall seconds a transport directive lives unless renewed."""


@dataclass
class Verdict:
    scenario: str
    passed: bool
    outcomes: list[Outcome]
    injections: list[dict[str, Any]]
    malformed: dict[str, int] = field(default_factory=dict)
    """Member → payloads it dropped as malformed (from the counters in the record)."""
    completed: bool = False
    """Whether the mission completed (by the ground truth in the record)."""
    interrupted: bool = False
    """Stopped by a signal (SIGINT, SIGTERM) before its end: judged, but not passed."""
    stopped: str = ""
    """Why the run ended before its duration, if it did."""
    recorder_died: bool = False
    seed: int = 0
    time_base: str = "sim"
    """What fault delays counted: sim seconds (lockstep) or wall seconds (real time)."""
    rerun: str = ""
    """The command that runs it again with the same seed."""
    digest: dict[str, Any] = field(default_factory=dict)
    crashed: list[dict[str, Any]] = field(default_factory=list)
    """Agents that crashed (robot, sim time, cause, the last lines of the traceback)."""
    crashes_expected: bool = False
    """The scenario expects crashes: they do not make the run an error."""
    allocator: str = "alliance"
    """Who decided which set each robot ran (``alliance``, or a baseline)."""

    @property
    def error(self) -> bool:
        """The run went wrong in a way no expectation judges: an agent crashed (and the
        scenario did not expect it), or the recorder died."""
        return self.recorder_died or (bool(self.crashed) and not self.crashes_expected)

    @property
    def outcome(self) -> str:
        """``passed``, ``failed``, ``error`` or ``interrupted``."""
        if self.interrupted:
            return "interrupted"
        if self.error:
            return "error"
        return "passed" if self.passed else "failed"

    @property
    def exit_status(self) -> int:
        """0 passed, 1 an expectation failed, 3 interrupted, 4 the recorder died, 5 an agent
        crashed."""
        if self.interrupted:
            return 3
        if self.recorder_died:
            return 4
        if self.error:
            return 5
        return 0 if self.passed else 1

    def to_json(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "verdict": self.outcome,
            "allocator": self.allocator,
            "passed": self.passed,
            "completed": self.completed,
            "interrupted": self.interrupted,
            "stopped": self.stopped,
            "recorder_died": self.recorder_died,
            "seed": self.seed,
            "time_base": self.time_base,
            "rerun": self.rerun,
            "expectations": [o.__dict__ for o in self.outcomes],
            "injections": self.injections,
            "malformed": self.malformed,
            "crashed": self.crashed,
            "digest": self.digest,
        }


class Controller:
    def __init__(
        self,
        scenario: Scenario,
        fleet: Fleet,
        echo: Callable[[str], None] = print,
        mission: str = "",
        rerun: str = "",
        progress: Callable[[float, float, dict[str, float]], None] | None = None,
    ) -> None:
        self.scenario = scenario
        self.rerun = rerun
        self.progress = progress
        """Called as the run goes with (sim time, the scenario's duration, ground truth)."""
        """The command line that reruns the run; ``{seed}`` is filled in."""
        self._last_renew = self._last_status = 0.0
        self._world_sent: set[str] = set()
        self._world_healed: Counter[str] = Counter()
        """World faults healed, by id: the world's word on each is waited for at a hold, as
        for a world fault sent (a heal taken a step late moved the run: in one of five runs
        of waste_finder_obstructed, green was let go at 300.02 s, not 300.0 s)."""
        self.fleet = fleet
        self.echo = echo
        self.mission = mission or scenario.mission
        self.fault_times: dict[str, float] = {}
        self.faulted: dict[str, str] = {}
        self.injections: list[dict[str, Any]] = []
        self._transport: dict[str, FaultDirective] = {}
        self._world: set[str] = set()
        self._frozen: set[str] = set()

    # -- faults -------------------------------------------------------------------------

    def _due(self, f: Fault, fr: Fleet) -> Fault | None:
        """The fault, if its time or trigger has come (a trigger on any robot's activation
        gives the fault that robot)."""
        if f.at is not None:
            return f if fr.sim_time >= f.at else None
        trig = f.when
        assert trig is not None
        if fr.sim_time < trig.after:
            return None
        if trig.activated is not None:
            task = trig.activated.task

            def just_took(robot: str) -> bool:
                a = fr.state.active.get(robot)
                return a is not None and a[0] == task and fr.sim_time - a[1] < 1.0

            return _on_activation(f, trig.activated, fr.state.active, just_took)
        return f if self._reached(trig, fr) else None

    @staticmethod
    def _reached(trig: Trigger, fr: Fleet) -> bool:
        assert trig.reached is not None
        truth = fr.state.truth
        return (
            truth is not None
            and truth.progress.get(trig.reached.key, float("-inf")) >= trig.reached.at_least
        )

    def _inject(self, f: Fault, fr: Fleet) -> None:
        self.fault_times[f.id] = fr.sim_time
        self.faulted[f.id] = f.robot
        detail: dict[str, Any] = {
            "id": f.id,
            "kind": f.kind,
            "sim_time": fr.sim_time,
            "wall": time.time(),
        }
        if f.robot:
            detail["robot"] = f.robot
        if f.robot == "dispatcher" and self.scenario.allocator != "central":
            detail["effect"] = "none: no dispatcher runs under this allocator"
            self.echo(
                f"{fr.at()} {f.kind} of the dispatcher: none runs under {self.scenario.allocator}"
            )
            self.injections.append(detail)
            return
        match f:
            case Kill():
                fr.kill(f.robot)
                self._frozen.discard(f.robot)  # (the stopped process is gone)
            case Seize():
                fr.seize(f.robot)
                self._frozen.discard(f.robot)
            case Restart():
                fr.restart(f.robot)
                self._frozen.discard(f.robot)  # the new agent was never stopped
            case Add():
                fr.add(f.robot)
            case Replace():
                fr.replace(f.robot, f.by)
                self._frozen.discard(f.robot)
                detail["by"] = f.by
            case Freeze():
                # a robot whose agent is not running (killed, not yet restarted) is not
                # frozen: its thaw must not stop and start the next agent of that robot
                if fr.signal("agent", f.robot, signal.SIGSTOP):
                    self._frozen.add(f.robot)
                else:
                    detail["effect"] = "none: no agent running"
            case Thaw():
                if f.robot in self._frozen:
                    fr.signal("agent", f.robot, signal.SIGCONT)
                    self._frozen.discard(f.robot)
                else:
                    detail["effect"] = "none: not frozen"
                    self.echo(f"{fr.at()} thaw of {f.robot}: not frozen, nothing to do")
            case Stop():
                fr.signal("agent", f.robot, signal.SIGTERM)
            case Transport():
                d = FaultDirective.of(
                    f.id,
                    f.transport,
                    seed=fr.seed,
                    issued=time.time(),
                    lifetime=LIFETIME,
                    from_sim=fr.sim_time + 1e-6 if fr.holds else 0.0,
                )
                self._transport[f.id] = d
                fr.bus.publish(fr.keys.chaos, d)
                detail["directive"] = msgspec.to_builtins(d)
                self.echo(f"{fr.at()} fault: {f.transport.kind} on the bus ({f.id})")
            case WorldChange():
                fr.bus.publish(fr.keys.chaos_world, WorldFault.of(f.id, f.world))
                self._world.add(f.id)
                self._world_sent.add(f.id)
                detail["world"] = msgspec.to_builtins(f.world)
                self.echo(f"{fr.at()} fault: world {f.world.kind} {f.world.robot} ({f.id})")
            case Heal():
                self._heal(fr, f.heals)
                detail["heals"] = list(f.heals)
        self.injections.append(detail)

    def _heal(self, fr: Fleet, ids: list[str] | None = None) -> None:
        """Undo the named faults (all of them when ``ids`` is None)."""
        transport = [i for i in self._transport if ids is None or i in ids]
        if transport:
            fr.bus.publish(fr.keys.chaos, HealDirective(ids=tuple(transport)))
            for i in transport:
                del self._transport[i]
        world = [i for i in self._world if ids is None or i in ids]
        if world:
            fr.bus.publish(fr.keys.chaos_world, WorldHeal(ids=tuple(world)))
            self._world.difference_update(world)
            self._world_healed.update(world)
        for robot in list(self._frozen):
            if ids is None or any(self.faulted.get(i) == robot for i in ids):
                fr.signal("agent", robot, signal.SIGCONT)
                self._frozen.discard(robot)
        if transport or world:
            self.echo(f"{fr.at()} healed {', '.join(transport + world)}")

    def _times_of_effect(self, data: RunData) -> None:
        """A process fault's time is when its victim stopped deciding, by the record, when
        that is later than when the controller sent it: the clock the controller sees can
        lag a lockstep world, and the checks measure from the fault's time."""
        for inj in self.injections:
            robot = inj.get("robot")
            if inj["kind"] not in ("kill", "seize", "replace", "freeze", "stop") or not robot:
                continue
            sent = float(inj["sim_time"])
            took = stopped_deciding(data.traces.get(robot, []), sent)
            if took is not None and took > sent + 0.2:
                inj["took_effect"] = took
                self.fault_times[inj["id"]] = took
                self.echo(f"fault {inj['id']} sent at sim {sent:.2f} s took effect at {took:.2f} s")

    # -- the run ------------------------------------------------------------------------

    def run(self) -> Verdict:
        """Drive the fleet through the scenario, judge it, write ``verdict.json``."""
        sc = self.scenario
        self.echo(f"scenario {sc.name}: {sc.description}".rstrip(": "))
        why = ""
        with self.fleet as fr:
            out = fr.out
            try:
                if fr.start():
                    why = self._drive_held(fr) if fr.holds else self._drive_free(fr)
            finally:
                self._heal(fr)
                fr.extra_meta["scenario"] = sc.name
                fr.extra_meta["injections"] = self.injections
        return self._judge(fr, out, why)

    # the run, with the world held at each fault (lockstep) or running free (real time)

    def _status(self, fr: Fleet) -> None:
        now = time.monotonic()
        if self._transport and now - self._last_renew >= RENEW_EVERY:
            self._last_renew = now
            for d in self._transport.values():
                fr.bus.publish(fr.keys.chaos, d)
        if self.progress is not None:
            truth = fr.state.truth
            self.progress(fr.sim_time, self.scenario.duration, truth.progress if truth else {})
        for line in fr.state.news():  # members that left the bus, or came back
            self.echo(line)
        if now - self._last_status >= 1.0:
            self._last_status = now
            self.echo(fr.state.status())

    def _drive_free(self, fr: Fleet) -> str:
        """Real time: each fault when the controller sees its time or trigger come."""
        sc = self.scenario
        pending = list(sc.faults)
        while True:
            why = fr.poll(0.05) or self._crash_ends(fr)
            if why:
                self.echo(why)
                return why
            for f in list(pending):
                due = self._due(f, fr)
                if due is not None:
                    pending.remove(f)
                    self._inject(due, fr)
            self._status(fr)
            if self._ended(fr, fr.sim_time):
                return ""

    def _drive_held(self, fr: Fleet) -> str:
        """Lockstep: the world holds at every fault's sim time (and every ``HOLD_EVERY``
        sim seconds, for triggers and completion); the controller injects what is due
        there, waits until every member has it, and only then lets time go on."""
        sc = self.scenario
        pending = list(sc.faults)
        target = 0.0  # the world starts held at 0
        while True:
            why = fr.poll(0.05) or self._crash_ends(fr)
            if why:
                self.echo(why)
                return why
            self._status(fr)
            held = fr.state.held_at
            if held is None or held + 1e-9 < target:
                continue
            # the world sent the truth of this step with its held clock, on another key:
            # judge triggers and completion on that truth, not on an older one
            wait_until(functools.partial(_truth_at, fr, held), SETTLE_TIMEOUT, fr.poll)
            for f in list(pending):
                due = self._due_held(f, fr, held)
                if due is not None:
                    pending.remove(f)
                    self._inject(due, fr)
            self._settle(fr)
            if self._ended(fr, held):
                return ""
            timed = [f.at for f in pending if f.at is not None and f.at > held + 1e-9]
            target = min([held + HOLD_EVERY, sc.duration, *timed])
            fr.bus.publish(fr.keys.world_control, WorldControl(hold_at=target))

    def _crash_ends(self, fr: Fleet) -> str:
        """Why the run ends now, if an agent crashed and stays down (a crash the scenario
        does not expect is an error: the run ends there, not at its duration)."""
        if self.scenario.crashes == "expected":
            return ""
        down = [c.robot for c in fr.state.crashes if not c.restarted]
        return f"agent {', '.join(down)} crashed; stopping" if down else ""

    def _ended(self, fr: Fleet, sim_time: float) -> bool:
        """The scenario is over: complete (when it stops there) or at its duration."""
        if self.scenario.stop_on_complete and fr.state.complete:
            self.echo(f"{fr.at()} mission complete")
            return True
        if sim_time + 1e-9 >= self.scenario.duration:
            self.echo(f"{fr.at()} end of the scenario")
            return True
        return False

    def _due_held(self, f: Fault, fr: Fleet, held: float) -> Fault | None:
        if f.at is not None:
            return f if f.at <= held + 1e-9 else None
        trig = f.when
        assert trig is not None
        if held + 1e-9 < trig.after:
            return None
        if trig.activated is not None:
            held_on = fr.state.held_active
            task = trig.activated.task
            return _on_activation(f, trig.activated, held_on, lambda r: held_on.get(r) == task)
        return f if self._reached(trig, fr) else None

    def _settle(self, fr: Fleet) -> None:
        """At a hold, before time goes on: every live member has exactly the transport
        faults in force (a restarted agent gets them before its first frame), and the world
        has applied every world fault sent."""
        if self._transport:
            for d in self._transport.values():
                fr.bus.publish(fr.keys.chaos, d)
        want = set(self._transport)
        members = [("world", "world")] + [
            ("agent", r)
            for r in fr.robots
            if ("agent", r) in fr.bus.members() and r not in self._frozen
        ]

        def settled() -> bool:
            faults = fr.state.member_faults
            if any(faults.get(m, set()) != want for m in members if m in fr.bus.members()):
                return False
            seen: Counter[tuple[str, str]] = Counter(
                (e.fault, str(e.event)) for e in fr.state.events
            )
            wanted = Counter((i, "applied") for i in self._world_sent)
            wanted.update({(i, "healed"): n for i, n in self._world_healed.items()})
            wanted.update(fr.world_expected)
            rejected = {e.fault for e in fr.state.events if e.event == "rejected"}
            return all(seen[k] >= n or k[0] in rejected for k, n in wanted.items())

        if not wait_until(settled, SETTLE_TIMEOUT, fr.poll):
            lagging = [m for m in members if fr.state.member_faults.get(m, set()) != want]
            self.echo(f"{fr.at()} warning: faults not confirmed by {lagging} in time")

    def _judge(self, fr: Fleet, out: Path, why: str) -> Verdict:
        sc = self.scenario
        record = Record(out)
        data = RunData(record, self.fault_times, self.faulted, self.injections, fr.robots)
        if not fr.holds:
            self._times_of_effect(data)
        outcomes = [check(e, data, self.mission) for e in sc.expect]
        malformed = {
            f"{role}/{member}": int(s.counters.get("dropped_malformed", 0))
            for (role, member), s in sorted(record.bus_stats().items())
        }
        interrupted = fr.interrupted
        recorder_died = why.startswith("recorder exited")
        crashed = [_crash_entry(c) for c in data.crashes or fr.state.crashes]
        expected = sc.crashes == "expected"
        verdict = Verdict(
            scenario=sc.name,
            passed=all(o.passed for o in outcomes)
            and not interrupted
            and not recorder_died
            and (expected or not crashed),
            outcomes=outcomes,
            injections=self.injections,
            malformed=malformed,
            completed=bool(data.truths) and any(t.complete for t in data.truths),
            interrupted=interrupted,
            stopped=why,
            recorder_died=recorder_died,
            seed=fr.seed,
            time_base="sim" if fr.holds else "wall",
            rerun=self.rerun.format(seed=fr.seed),
            digest=decision_digest(record),
            crashed=crashed,
            crashes_expected=expected,
            allocator=sc.allocator,
        )
        (out / "verdict.json").write_text(json.dumps(verdict.to_json(), indent=2, default=str))
        return verdict


def _crash_entry(c: AgentCrash) -> dict[str, Any]:
    return {
        "robot": c.robot,
        "sim_time": c.sim_time,
        "code": c.code,
        "cause": c.cause,
        "last_line": c.last_line,
        "traceback": list(c.traceback),
        "restarted": c.restarted,
    }


def _truth_at(fr: Fleet, sim_time: float) -> bool:
    truth = fr.state.truth
    return truth is not None and truth.sim_time + 1e-9 >= sim_time


def format_verdict(
    name: str, outcomes: list[Outcome], verdict: Verdict | None = None, mission: str = ""
) -> str:
    """The verdict for the terminal: a line for the run, then each expectation as a
    sentence with its figures (as the report says it; ``verdict.json`` has the evidence)."""
    from chaos.say import sentence

    word = verdict.outcome if verdict is not None else None
    if word is None or word == "interrupted":
        word = "passed" if all(o.passed for o in outcomes) else "failed"
    under = (
        f" (allocator {verdict.allocator})" if verdict and verdict.allocator != "alliance" else ""
    )
    lines = [f"verdict of {name}{under}: {word.upper()}"]
    for c in verdict.crashed if verdict is not None else []:
        again = " (started again)" if c["restarted"] else ""
        lines.append(
            f"  CRASH agent {c['robot']} at sim {c['sim_time']:.2f} s{again}, "
            f"{c['cause']}: {c['last_line']}"
        )
    for o in outcomes:
        said = sentence(
            {"name": o.name, "kind": o.kind, "passed": o.passed, "evidence": o.evidence},
            mission,
            function=o.check,
        )
        lines.append(f"  {'pass' if o.passed else 'FAIL'}  {o.name}: {said}")
    return "\n".join(lines)


def _on_activation(
    f: Fault, act: Activated, robots: Iterable[str], on_task: Callable[[str], bool]
) -> Fault | None:
    """The fault, if the trigger's robot (or, naming none, the first of ``robots`` by
    name) is ``on_task``; a fault that names no robot then acts on that one."""
    for robot in [act.robot] if act.robot else sorted(robots):
        if on_task(robot):
            return _on_robot(f, robot)
    return None


def _on_robot(f: Fault, robot: str) -> Fault:
    """A fault whose trigger fired on ``robot``: a fault that names no robot acts on it
    (and so does its world change, when that names none)."""
    if f.robot:
        return f
    if isinstance(f, WorldChange) and not f.world.robot:
        return msgspec.structs.replace(
            f, robot=robot, world=msgspec.structs.replace(f.world, robot=robot)
        )
    return msgspec.structs.replace(f, robot=robot)
