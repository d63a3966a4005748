"""What ``alliance up`` and ``alliance chaos`` have in common: a scenario, a fleet to run it
on, the one controller loop, then the summary, the verdict and the report."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from alliance_app.colours import named_colour, set_colours
from alliance_app.progress import run_bar
from alliance_app.report import draw
from alliance_app.report_text import summarize
from alliance_app.up import Plan
from alliance_app.view import Live, ViewServer
from alliance_net.mission import Mission
from alliance_net.missions import package_of
from chaos.controller import Controller, Verdict, format_verdict
from chaos.fleet import Fleet
from chaos.scenario import Scenario


def execute(
    scenario: Scenario,
    fleet: Fleet,
    echo: Callable[[str], None],
    mission: Mission,
    *,
    show_verdict: bool = True,
    rerun: str = "",
    view: bool = False,
    report: bool = True,
) -> Verdict:
    """Run ``scenario`` on ``fleet``; print and write the summary, the verdict, the report
    (unless not ``report``). With ``view``, a live browser view follows the run (opened in
    the browser)."""
    server = _start_view(fleet, echo) if view else None
    try:
        with (
            run_bar(
                scenario.name,
                echo,
                duration=scenario.duration,
                ends_on_complete=scenario.stop_on_complete,
                colours=terminal_colours(mission),
            ) as (say, progress),
            _echo_through(fleet, say),
        ):
            verdict = Controller(scenario, fleet, say, mission.name, rerun, progress).run()
    finally:
        if server is not None:
            server.close()
            echo(f"view closed; replay the run with: alliance view {fleet.out}")
    out = fleet.out
    summary = summarize(out, fleet.faults)
    (out / "summary.txt").write_text(summary)
    echo(summary)
    bad = {m: n for m, n in verdict.malformed.items() if n}
    if bad:
        echo(f"malformed messages dropped: {bad}")
    if show_verdict:
        echo(format_verdict(scenario.name, verdict.outcomes, verdict, scenario.mission))
        if verdict.interrupted:
            echo(f"interrupted ({verdict.stopped}): the verdict covers the run until then")
        if verdict.crashed and not verdict.crashes_expected:
            echo(
                "error: an agent crashed (a bug in its behaviors, or a signal no fault sent): "
                f"see {out / 'logs'}"
            )
        if verdict.recorder_died:
            echo(f"{verdict.stopped}: the record ends there")
        echo(f"seed {verdict.seed}; digest {verdict.digest.get('sha256', '')[:16]}")
        if verdict.rerun:
            echo(f"rerun: {verdict.rerun}")
        echo(f"verdict: {out / 'verdict.json'}")
    if report:
        echo(f"report: {draw(out)}")
    else:
        echo(f"report: not drawn (alliance report {out} draws it)")
    return verdict


def terminal_colours(mission: Mission) -> dict[str, str]:
    """The colour of each behavior set (as the report and the view draw it) and of each
    robot named after a colour, for what the terminal prints."""
    robots = mission.robots  # spares too, as the report's scene takes them
    pairs = [(s.name, mission.task_of(s, r)) for r in robots for s in mission.sets_of(r)]
    out = set_colours(pairs, robots)
    out.update({r: c for r in robots if (c := named_colour(r)) is not None})
    return out


@contextlib.contextmanager
def _echo_through(fleet: Any, say: Callable[[str], None]) -> Iterator[None]:
    """While the bar is up, what the fleet itself prints (its faults, crashes, restarts)
    goes through the bar's console too, above the bar."""
    before = getattr(fleet, "echo", None)
    if before is None:
        yield
        return
    fleet.echo = say
    try:
        yield
    finally:
        fleet.echo = before


def _start_view(fleet: Fleet, echo: Callable[[str], None]) -> ViewServer:
    import webbrowser

    endpoint = getattr(fleet, "endpoint", None)
    source = Live(
        fleet.out,
        fleet=getattr(fleet, "name", None) if endpoint else None,
        connect=[endpoint] if endpoint else None,
    )
    server = ViewServer(source).start()
    echo(f"view: {server.url} (live)")
    webbrowser.open(server.url)
    return server


def plan_for(
    scenario: Scenario,
    out: Path | None,
    *,
    restart_recorder: bool = False,
    restart_crashed: bool = False,
    router: bool | None = None,
    secure: bool = False,
) -> Plan:
    """The fleet a scenario runs on when the command line starts it."""
    pkg = package_of(scenario.mission)
    shipped = pkg.knowledge_path() if pkg is not None and scenario.knowledge == "shipped" else None
    return Plan(
        mission=scenario.mission,
        world=scenario.world or None,
        time_scale=scenario.time_scale,
        seed=scenario.seed,
        duration=scenario.duration,
        out=out,
        knowledge=None,  # in the run directory: every run starts from the same knowledge
        seed_knowledge=shipped,
        restart_recorder=restart_recorder,
        restart_crashed=restart_crashed,
        router=router,
        secure=secure,
        allocator=scenario.allocator,
    )
