"""``alliance trials``: a mission run trial after trial, its L-ALLIANCE knowledge carried over.

Each trial is a lockstep run of the mission (or of a scenario, its faults in every trial)
on a fleet of real processes, from the same world and the same seed. The robots' learned
knowledge lives in ``DIR/knowledge`` and goes on from one trial to the next, so what the
team has learned is the only thing that differs between trials. After each trial the
command prints what the team did: completion time, which robot did which task and for how
long, takeovers and acquiescences. At the end it draws ``learning.png`` and ``trials.html``
and compares the last trial with the best plan of a central allocator that knows the task
times the trials measured (the mission package's ``optimum`` check, when it has one).
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from html import escape
from pathlib import Path
from typing import Any

import msgspec

from alliance_net.errors import ConfigError
from alliance_net.messages import WorldFaultSpec, WorldTruth
from alliance_net.mission import Mission
from alliance_net.missions import package_of
from alliance_net.record import ActiveSpan, Record
from chaos.scenario import MissionComplete, Scenario, WorldChange, check_against, load_checked

TOGETHER = 2.0
"""Sim seconds two robots may both be on a task before one yields: a simultaneous start
that R4 settles at once is no takeover."""
ACQUIESCE = ("acquiesce_psi", "acquiesce_lambda")


@dataclass
class Trial:
    """What one trial's record says the team did."""

    number: int
    directory: str
    completed: bool
    time: float
    """Completion time (sim s), or the trial's end when it did not complete."""
    work: dict[str, dict[str, float]]
    """robot → task → sim seconds it had a behavior set of that task active."""
    sets: dict[str, dict[str, float]]
    """robot → behavior set → sim seconds active."""
    takeovers: int
    """Activations of a task that another robot was working on (beyond a simultaneous
    start)."""
    acquiescences: int
    """Activations given up through ψ or λ."""
    degraded: str = ""
    """The sensor fault imposed in this trial (``--degrade``), if any."""


@dataclass
class Trials:
    mission: str
    scenario: str
    formulas: str
    trials: list[Trial] = field(default_factory=list)
    optimum: dict[str, Any] | None = None


@dataclass(frozen=True)
class Degrade:
    """``ROBOT:SENSOR@K``: the robot's sensor dead from trial K on."""

    robot: str
    sensor: str
    start: int

    @staticmethod
    def parse(text: str) -> Degrade:
        who, sep, when = text.rpartition("@")
        robot, sep2, sensor = who.partition(":")
        if not (sep and sep2 and robot and sensor and when.isdigit() and int(when) >= 1):
            raise ValueError(
                f"--degrade {text!r}: expected ROBOT:SENSOR@TRIAL, such as green:ir:side@3"
            )
        return Degrade(robot, sensor, int(when))


def analyze(number: int, directory: Path, degraded: str = "") -> Trial:
    """The figures of one trial from its record."""
    record = Record(directory)
    done_at: float | None = None
    last = 0.0
    for _e, m in record.messages(WorldTruth):
        assert isinstance(m, WorldTruth)
        last = max(last, m.sim_time)
        if m.complete and done_at is None:
            done_at = m.sim_time
    end = done_at if done_at is not None else last
    spans = [s for s in record.spans() if s.start <= end]
    work: dict[str, dict[str, float]] = {}
    sets: dict[str, dict[str, float]] = {}
    for s in spans:
        length = min(s.end, end) - s.start
        w = work.setdefault(s.robot, {})
        w[s.task] = round(w.get(s.task, 0.0) + length, 2)
        b = sets.setdefault(s.robot, {})
        b[s.behavior_set] = round(b.get(s.behavior_set, 0.0) + length, 2)
    return Trial(
        number=number,
        directory=str(directory),
        completed=done_at is not None,
        time=round(end, 2),
        work=work,
        sets=sets,
        takeovers=_takeovers(spans),
        acquiescences=sum(1 for s in spans if s.reason in ACQUIESCE),
        degraded=degraded,
    )


def _takeovers(spans: list[ActiveSpan]) -> int:
    n = 0
    for s in spans:
        if any(
            o.robot != s.robot
            and o.task == s.task
            and o.start < s.start - TOGETHER
            and o.end > s.start + TOGETHER
            for o in spans
        ):
            n += 1
    return n


def trial_scenario(target: str, scenario: str | None, seed: int | None) -> tuple[Scenario, Mission]:
    """The scenario every trial runs: the named one, or the mission's own (no fault, until
    completion or the package's ``trial_duration``)."""
    if scenario is not None:
        sc, m = load_checked(scenario, seed)
        if target not in (sc.mission, m.name):
            raise ConfigError(scenario, "mission", f"mission {target!r}, not {sc.mission!r}")
    else:
        from robot_agent.mission import load_mission

        m = load_mission(target)
        pkg = package_of(m.name)
        duration = pkg.trial_duration if pkg is not None else 900.0
        sc = Scenario(
            name=f"{m.name}-trial",
            mission=target,
            duration=duration,
            description=f"a trial of {m.name}",
            seed=seed,
            time_scale=0.0,
            stop_on_complete=True,
            expect=[MissionComplete(name="the mission completes")],
        )
        check_against(sc, m, "alliance trials")
    return msgspec.structs.replace(sc, time_scale=0.0, stop_on_complete=True), m


def with_degrade(sc: Scenario, d: Degrade) -> Scenario:
    fault = WorldChange(
        id=f"degrade-{d.robot}",
        at=0.0,
        robot=d.robot,
        world=WorldFaultSpec(kind="sensor_off", robot=d.robot, sensor=d.sensor),
    )
    return msgspec.structs.replace(sc, faults=[fault, *sc.faults])


def run(
    target: str,
    n: int,
    out: Path,
    echo: Callable[[str], None],
    *,
    scenario: str | None = None,
    seed: int | None = None,
    formulas: str = "mission",
    degrade: Degrade | None = None,
    from_shipped: bool = False,
) -> Trials:
    """Run ``n`` trials into ``out`` (trial-01, ...), knowledge in ``out/knowledge``."""
    from alliance_app.up import FleetRun, Plan
    from chaos.controller import Controller

    sc, m = trial_scenario(target, scenario, seed)
    m = m.with_formulas(formulas)
    if degrade is not None and degrade.robot not in m.robots:
        raise ValueError(f"--degrade: {degrade.robot!r} is not a robot of {m.name} {m.robots}")
    pkg = package_of(m.name)
    if any(out.glob("trial-*")) or (out / "knowledge").exists():
        raise ValueError(
            f"{out} already holds trials (a record would go on in the same file and the "
            "knowledge would not start afresh): give another --out, or remove it"
        )
    out.mkdir(parents=True, exist_ok=True)
    knowledge = out / "knowledge"
    result = Trials(mission=m.name, scenario=sc.name, formulas=formulas)
    quiet: Callable[[str], None] = lambda _line: None  # noqa: E731
    for i in range(1, n + 1):
        this = sc
        degraded = ""
        if degrade is not None and i >= degrade.start:
            this = with_degrade(sc, degrade)
            degraded = f"{degrade.robot}:{degrade.sensor}"
        directory = out / f"trial-{i:02d}"
        plan = Plan(
            mission=sc.mission,
            fleet=f"{m.name}-trial{i:02d}-{directory.resolve().parent.name}"[:60],
            time_scale=0.0,
            seed=sc.seed,
            duration=sc.duration,
            out=directory,
            knowledge=knowledge,
            seed_knowledge=pkg.knowledge_path() if (from_shipped and i == 1 and pkg) else None,
            formulas=formulas,
        )
        fleet = FleetRun(plan, m, quiet)
        verdict = Controller(this, fleet, quiet, m.name).run()
        if verdict.interrupted:
            raise RuntimeError(f"trial {i} interrupted ({verdict.stopped})")
        t = analyze(i, directory, degraded)
        result.trials.append(t)
        echo(format_trial(t))
    result.optimum = optimum_of(m.name, [Path(t.directory) for t in result.trials])
    (out / "trials.json").write_text(json.dumps(asdict(result), indent=1))
    figure = draw_learning(result, out / "learning.png")
    page = write_page(result, out / "trials.html", figure)
    echo(f"figure: {figure}")
    echo(f"page: {page}")
    kept = (result.optimum or {}).get("reporter_only")
    if kept:
        echo(
            f"optimal with {kept['reporter']} only reporting, as in the last trial: "
            f"{kept['time']:.1f} s"
        )
    echo(summary_line(result))
    return result


def optimum_of(mission: str, directories: list[Path]) -> dict[str, Any] | None:
    """The mission package's ``optimum(records)`` over the trials, if it defines one."""
    pkg = package_of(mission)
    if pkg is None or not pkg.checks:
        return None
    module = importlib.import_module(pkg.checks)
    fn = getattr(module, "optimum", None)
    if fn is None:
        return None
    result: dict[str, Any] | None = fn([Record(d) for d in directories])
    return result


def format_trial(t: Trial) -> str:
    state = "complete" if t.completed else "NOT complete"
    lines = [
        f"trial {t.number}: {state} at {t.time:.1f} s; takeovers {t.takeovers}, "
        f"acquiescences {t.acquiescences}" + (f"; degraded {t.degraded}" if t.degraded else "")
    ]
    tasks = sorted({task for w in t.work.values() for task in w})
    width = max((len(r) for r in t.work), default=5)
    lines.append("  " + "robot".ljust(width) + "".join(f"  {task:>16}" for task in tasks))
    for robot in sorted(t.work):
        row = "".join(f"  {t.work[robot].get(task, 0.0):>15.1f}s" for task in tasks)
        lines.append("  " + robot.ljust(width) + row)
    return "\n".join(lines)


def summary_line(r: Trials) -> str:
    if not r.trials:
        return "trial completion: no trials"
    first, last = r.trials[0].time, r.trials[-1].time
    best = r.optimum["time"] if r.optimum else math.nan
    return f"trial completion: first {first:.1f} s, last {last:.1f} s, optimal {best:.1f} s"


def _kept_split(kept: dict[str, Any] | None) -> str:
    """The optimal plan in which the last trial's reporter only reports, as a paragraph."""
    if not kept:
        return ""
    return (
        "<p>"
        + escape(
            f"With {kept['reporter']} only reporting, as in the last trial: "
            f"{kept['time']:.1f} s, objects {kept.get('assignment')}"
        )
        + "</p>"
    )


def draw_learning(r: Trials, path: Path) -> Path:
    """Completion time per trial (and the optimum), and each robot's time per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    trials = r.trials
    robots = sorted({robot for t in trials for robot in t.work})
    tasks = sorted({task for t in trials for w in t.work.values() for task in w})
    colours = {task: f"C{i}" for i, task in enumerate(tasks)}
    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(10.5, 6.5), sharex=True, gridspec_kw={"height_ratios": [1, 1.4]}
    )
    xs = [t.number for t in trials]
    top.plot(xs, [t.time for t in trials], "o-", color="black", label="completion")
    for t in trials:
        if not t.completed:
            top.plot([t.number], [t.time], "x", color="red", markersize=10)
    if r.optimum:
        top.axhline(r.optimum["time"], ls="--", color="grey", label="optimal plan")
    top.set_ylabel("sim s")
    top.set_title(f"{r.mission}: {len(trials)} trials ({r.scenario}, {r.formulas} formulas)")
    top.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    top.set_ylim(bottom=0)
    n = max(1, len(robots))
    w = 0.8 / n
    for j, robot in enumerate(robots):
        base = [0.0] * len(trials)
        pos = [t.number - 0.4 + w * (j + 0.5) for t in trials]
        for task in tasks:
            vals = [t.work.get(robot, {}).get(task, 0.0) for t in trials]
            bottom.bar(pos, vals, w * 0.9, bottom=base, color=colours[task], edgecolor="white")
            base = [b + v for b, v in zip(base, vals, strict=True)]
        for p, b in zip(pos, base, strict=True):
            bottom.text(p, b, robot, rotation=90, fontsize=6, ha="center", va="bottom")
    handles = [Rectangle((0, 0), 1, 1, color=colours[task]) for task in tasks]
    bottom.legend(handles, tasks, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    bottom.set_ylabel("sim s on each task")
    bottom.set_xlabel("trial")
    bottom.set_xticks(xs)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_page(r: Trials, path: Path, figure: Path) -> Path:
    rows = []
    for t in r.trials:
        split = "; ".join(
            f"{escape(robot)}: "
            + ", ".join(f"{escape(task)} {v:.0f} s" for task, v in sorted(w.items()) if v >= 0.5)
            for robot, w in sorted(t.work.items())
        )
        rows.append(
            f"<tr><td>{t.number}</td><td>{'yes' if t.completed else 'no'}</td>"
            f"<td>{t.time:.1f}</td><td>{t.takeovers}</td><td>{t.acquiescences}</td>"
            f"<td>{escape(t.degraded)}</td><td>{split}</td>"
            f"<td><a href='{escape(Path(t.directory).name)}/report.html'>report</a></td></tr>"
        )
    opt = ""
    if r.optimum:
        opt = (
            "<h2>The optimal plan</h2><p>"
            + escape(f"{r.optimum['time']:.1f} s: finder {r.optimum.get('finder')}, ")
            + escape(f"reporter {r.optimum.get('reporter')}, objects {r.optimum.get('assignment')}")
            + "</p>"
            + _kept_split(r.optimum.get("reporter_only"))
            + "<pre>"
            + escape(json.dumps(r.optimum.get("task_times", {}), indent=1))
            + "</pre>"
        )
    html = f"""<!doctype html><meta charset="utf-8"><title>{escape(r.mission)} trials</title>
<style>body{{font-family:sans-serif;margin:2em}}
td,th{{padding:2px 8px;border-bottom:1px solid #ddd}} table{{border-collapse:collapse}}</style>
<h1>{escape(r.mission)}: {len(r.trials)} trials</h1>
<p>scenario {escape(r.scenario)}; δ_fast formulas: {escape(r.formulas)}.
{escape(summary_line(r))}</p>
<img src="{escape(figure.name)}" alt="completion time per trial">
<table><tr><th>trial</th><th>complete</th><th>time (s)</th><th>takeovers</th>
<th>acquiescences</th><th>degraded</th><th>sim s on each task</th><th></th></tr>
{"".join(rows)}</table>{opt}
"""
    path.write_text(html)
    return path
