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

import json
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import msgspec

from alliance_net.messages import FaultDirective, HealDirective, WorldFault, WorldHeal
from alliance_net.record import Record
from chaos.expectations import Outcome, RunData, check, stopped_deciding
from chaos.fleet import Fleet
from chaos.scenario import (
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
    WorldChange,
)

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

    def to_json(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "passed": self.passed,
            "completed": self.completed,
            "expectations": [o.__dict__ for o in self.outcomes],
            "injections": self.injections,
            "malformed": self.malformed,
        }


class Controller:
    def __init__(
        self,
        scenario: Scenario,
        fleet: Fleet,
        echo: Callable[[str], None] = print,
        mission: str = "",
    ) -> None:
        self.scenario = scenario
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

    def _due(self, f: Fault, fr: Fleet) -> bool:
        if f.at is not None:
            return bool(fr.sim_time >= f.at)
        trig = f.when
        assert trig is not None
        if fr.sim_time < trig.after:
            return False
        if trig.activated is not None:
            a = fr.state.active.get(trig.activated.robot)
            return a is not None and a[0] == trig.activated.task and fr.sim_time - a[1] < 1.0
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
        match f:
            case Kill():
                fr.kill(f.robot)
            case Seize():
                fr.seize(f.robot)
            case Restart():
                fr.restart(f.robot)
            case Replace():
                fr.replace(f.robot, f.by)
                detail["by"] = f.by
            case Freeze():
                fr.signal("agent", f.robot, signal.SIGSTOP)
                self._frozen.add(f.robot)
            case Thaw():
                fr.signal("agent", f.robot, signal.SIGCONT)
                self._frozen.discard(f.robot)
            case Stop():
                fr.signal("agent", f.robot, signal.SIGTERM)
            case Transport():
                d = FaultDirective.of(
                    f.id,
                    f.transport,
                    seed=self.scenario.seed or 0,
                    issued=time.time(),
                    lifetime=LIFETIME,
                )
                self._transport[f.id] = d
                fr.bus.publish(fr.keys.chaos, d)
                detail["directive"] = msgspec.to_builtins(d)
                self.echo(f"{fr.at()} fault: {f.transport.kind} on the bus ({f.id})")
            case WorldChange():
                fr.bus.publish(fr.keys.chaos_world, WorldFault.of(f.id, f.world))
                self._world.add(f.id)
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
        with self.fleet as fr:
            out = fr.out
            pending = list(sc.faults)
            last_status = last_renew = 0.0
            try:
                if fr.start():
                    while True:
                        why = fr.poll(0.05)
                        if why:
                            self.echo(why)
                            break
                        for f in [f for f in pending if self._due(f, fr)]:
                            pending.remove(f)
                            self._inject(f, fr)
                        if self._transport and time.monotonic() - last_renew >= RENEW_EVERY:
                            last_renew = time.monotonic()
                            for d in self._transport.values():
                                fr.bus.publish(fr.keys.chaos, d)
                        if time.monotonic() - last_status >= 1.0:
                            last_status = time.monotonic()
                            self.echo(fr.state.status())
                        if sc.stop_on_complete and fr.state.complete:
                            self.echo(f"{fr.at()} mission complete")
                            break
                        if fr.sim_time >= sc.duration:
                            self.echo(f"{fr.at()} end of the scenario")
                            break
            finally:
                self._heal(fr)
                fr.extra_meta["scenario"] = sc.name
                fr.extra_meta["injections"] = self.injections
        record = Record(out)
        data = RunData(record, self.fault_times, self.faulted, self.injections, fr.robots)
        self._times_of_effect(data)
        outcomes = [check(e, data, self.mission) for e in sc.expect]
        malformed = {
            f"{role}/{member}": int(s.counters.get("dropped_malformed", 0))
            for (role, member), s in sorted(record.bus_stats().items())
        }
        verdict = Verdict(
            scenario=sc.name,
            passed=all(o.passed for o in outcomes),
            outcomes=outcomes,
            injections=self.injections,
            malformed=malformed,
            completed=bool(data.truths) and any(t.complete for t in data.truths),
        )
        (out / "verdict.json").write_text(json.dumps(verdict.to_json(), indent=2, default=str))
        return verdict


def format_verdict(name: str, outcomes: list[Outcome]) -> str:
    lines = [f"verdict of {name}: {'PASSED' if all(o.passed for o in outcomes) else 'FAILED'}"]
    for o in outcomes:
        ev = ", ".join(f"{k}={_fmt(v)}" for k, v in o.evidence.items())
        lines.append(f"  {'pass' if o.passed else 'FAIL'}  {o.name}: {ev}")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return f"{v:.2f}" if isinstance(v, float) else str(v)
