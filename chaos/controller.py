"""Run a scenario against a fleet, then judge what the team did.

The controller starts the fleet through the launcher (:class:`~alliance_net.up.FleetRun`),
injects each fault of the timeline when its time or trigger comes (process faults by
signal, transport faults as directives on ``chaos/transport`` that it renews while they
last, world faults on ``chaos/world``), logs every injection, heals everything at the end
(also when interrupted; directives expire by themselves if the controller itself dies),
and checks the expectations against the record. ``DIR/verdict.json`` holds every
expectation with its evidence; the exit status is 0 exactly when all hold.
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec

from alliance_net.messages import (
    FaultDirective,
    HealDirective,
    WorldFault,
    WorldHeal,
    WorldTruth,
)
from alliance_net.record import Record
from alliance_net.report_text import summarize
from alliance_net.up import FleetRun, Plan
from chaos.expectations import Outcome, RunData, check, stopped_deciding
from chaos.scenario import Fault, Scenario

RENEW_EVERY = 1.0
"""Wall seconds between renewals of the transport directives in force."""
LIFETIME = 5.0
"""Wall seconds a transport directive lives unless renewed."""


class Controller:
    def __init__(
        self,
        scenario: Scenario,
        out: Path | None = None,
        echo: Callable[[str], None] = print,
        attach: Path | None = None,
    ) -> None:
        self.scenario = scenario
        self.attach = attach
        self.echo = echo
        self.plan = Plan(
            mission=scenario.mission,
            time_scale=scenario.time_scale,
            seed=scenario.seed,
            duration=scenario.duration,
            out=out,
            knowledge=out / "knowledge" if out is not None else Path("knowledge"),
        )
        self.fault_times: dict[str, float] = {}
        self.faulted: dict[str, str] = {}
        self.injections: list[dict[str, Any]] = []
        self._transport: dict[str, FaultDirective] = {}
        self._world: set[str] = set()
        self._frozen: set[str] = set()

    # -- faults -------------------------------------------------------------------------

    def _due(self, f: Fault, fr: Any) -> bool:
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

    def _inject(self, f: Fault, fr: Any) -> None:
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
        if f.kind == "kill":
            fr.kill(f.robot)
        elif f.kind == "seize":
            fr.seize(f.robot)
        elif f.kind == "restart":
            fr.restart(f.robot)
        elif f.kind == "replace":
            fr.replace(f.robot, f.by)
            detail["by"] = f.by
        elif f.kind == "freeze":
            fr.signal("agent", f.robot, signal.SIGSTOP)
            self._frozen.add(f.robot)
        elif f.kind == "thaw":
            fr.signal("agent", f.robot, signal.SIGCONT)
            self._frozen.discard(f.robot)
        elif f.kind == "stop":
            fr.signal("agent", f.robot, signal.SIGTERM)
        elif f.kind == "transport":
            t = f.transport
            assert t is not None
            d = FaultDirective(
                id=f.id,
                kind=t.kind,
                scope=t.scope,
                probability=t.probability,
                burst=t.burst,
                delay=t.delay,
                jitter=t.jitter,
                groups=tuple(tuple(g) for g in t.groups),
                seed=self.scenario.seed or 0,
                issued=time.time(),
                lifetime=LIFETIME,
            )
            self._transport[f.id] = d
            fr.bus.publish(fr.keys.chaos, d)
            detail["directive"] = msgspec.to_builtins(d)
            self.echo(f"{fr.at()} fault: {t.kind} on the bus ({f.id})")
        elif f.kind == "world":
            w = f.world
            assert w is not None
            fr.bus.publish(
                fr.keys.chaos_world,
                WorldFault(
                    id=f.id,
                    kind=w.kind,
                    robot=w.robot,
                    sensor=w.sensor,
                    amount=w.amount,
                    body_type=w.body_type,
                    position=w.position,
                    heading=w.heading,
                ),
            )
            self._world.add(f.id)
            detail["world"] = msgspec.to_builtins(w)
            self.echo(f"{fr.at()} fault: world {w.kind} {w.robot} ({f.id})")
        else:  # heal
            self._heal(fr, f.heals)
        self.injections.append(detail)

    def _heal(self, fr: Any, ids: list[str] | None = None) -> None:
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

    def run(self) -> int:
        sc = self.scenario
        self.echo(f"scenario {sc.name}: {sc.description}".rstrip(": "))
        fleet: Any
        if self.attach is not None:
            from chaos.attach import AttachedFleet

            fleet = AttachedFleet(self.attach, self.echo)
        else:
            fleet = FleetRun(self.plan, self.echo)
        with fleet as fr:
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
        if self.attach is not None:
            seen = fr.state.truth
            if seen is not None:
                _wait_for_record(out, seen.sim_time, 10.0)
        record = Record(out)
        data = RunData(record, self.fault_times, self.faulted)
        self._times_of_effect(data)
        outcomes = [check(e, data) for e in sc.expect]
        verdict = {
            "scenario": sc.name,
            "passed": all(o.passed for o in outcomes),
            "expectations": [o.__dict__ for o in outcomes],
            "injections": self.injections,
        }
        (out / "verdict.json").write_text(json.dumps(verdict, indent=2, default=str))
        summary = summarize(out, fr.faults)
        (out / "summary.txt").write_text(summary)
        self.echo(summary)
        self.echo(format_verdict(sc.name, outcomes))
        self.echo(f"verdict: {out / 'verdict.json'}")
        from chaos.report import draw

        self.echo(f"report: {draw(out)}")
        return 0 if verdict["passed"] else 1


def _wait_for_record(out: Path, sim_time: float, timeout: float) -> bool:
    """Until the record (written by a fleet's recorder, flushed twice a second) holds the
    ground truth of ``sim_time``, or ``timeout`` wall seconds pass."""
    deadline = time.monotonic() + timeout
    while True:
        latest = max(
            (m.sim_time for _e, m in Record(out).messages(WorldTruth) if isinstance(m, WorldTruth)),
            default=-1.0,
        )
        if latest >= sim_time or time.monotonic() >= deadline:
            return latest >= sim_time
        time.sleep(0.1)


def format_verdict(name: str, outcomes: list[Outcome]) -> str:
    lines = [f"verdict of {name}: {'PASSED' if all(o.passed for o in outcomes) else 'FAILED'}"]
    for o in outcomes:
        ev = ", ".join(f"{k}={_fmt(v)}" for k, v in o.evidence.items())
        lines.append(f"  {'pass' if o.passed else 'FAIL'}  {o.name}: {ev}")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return f"{v:.2f}" if isinstance(v, float) else str(v)
