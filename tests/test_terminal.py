"""What the launcher prints while a run goes: the progress bar and the status lines.

A run in a pseudo-terminal (so that the bar is live) is read back through a small terminal
emulator: every line a user is left with must be whole (no status line glued onto the
bar). A robot the launcher stopped, or whose liveliness token went, is shown as such, not
as idle; the bar's totals are the run's.
"""

from __future__ import annotations

import math
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from alliance_app.colours import named_colour, set_colours
from alliance_app.progress import colourer, measure_text, run_fraction, sim_text
from alliance_app.runs import terminal_colours
from alliance_net.messages import Activity, WorldControl
from alliance_net.mission import load_mission_file
from alliance_net.watch import FleetWatch
from tests.fleet_helpers import finish, meta, start_up

APP = (sys.executable, "-m", "alliance_app")
ESCAPE = re.compile(r"\x1b\[([0-9;?]*)([A-Za-z])|([\r\n])|([^\x1b\r\n]+)")


def screen(raw: str) -> list[str]:
    """The lines a terminal is left with after ``raw`` (carriage returns, line feeds,
    erase line, cursor up; colours and other sequences dropped)."""
    rows: list[list[str]] = [[]]
    r = c = 0
    for m in ESCAPE.finditer(raw):
        if m.group(2):
            if m.group(2) == "K" and m.group(1) == "2":
                rows[r] = []
            elif m.group(2) == "A":
                r = max(0, r - int(m.group(1) or 1))
        elif m.group(3) == "\r":
            c = 0
        elif m.group(3) == "\n":
            r, c = r + 1, 0
            if r == len(rows):
                rows.append([])
        else:
            text = m.group(4)
            line = rows[r]
            line.extend(" " * max(0, c - len(line)))
            line[c : c + len(text)] = list(text)
            c += len(text)
    return ["".join(row).rstrip() for row in rows]


def in_a_terminal(*args: str, timeout: float = 300.0) -> tuple[int, str]:
    """``alliance ARGS`` with a pseudo-terminal for its output; (exit status, raw output)."""
    main, child = pty.openpty()
    env = {**os.environ, "COLUMNS": "160", "LINES": "40", "COLORTERM": "truecolor"}
    env.pop("NO_COLOR", None)
    proc = subprocess.Popen([*APP, *args], stdout=child, stderr=child, env=env)
    os.close(child)
    chunks: list[bytes] = []
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([main], [], [], 0.5)
            if ready:
                try:
                    data = os.read(main, 65536)
                except OSError:  # the child's side closed: all read
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(main)
    return code, b"".join(chunks).decode("utf-8", "replace")


def test_the_bar_never_goes_past_its_total() -> None:
    # box_partition: the box's progress measure reads 1.4 (pushed past the goal)
    assert run_fraction(50.0, 200.0, {"box.progress": 1.4}, ends_on_complete=False) == 0.25
    assert run_fraction(250.0, 200.0, {}, ends_on_complete=False) == 1.0
    assert measure_text({"box.progress": 1.36, "box.x": 4.0}) == "box.progress 100 %"
    # waste: ends on completion, at 335 s of at most 900: the mission's progress fills it
    assert run_fraction(300.0, 900.0, {"spill.progress": 0.9}, ends_on_complete=True) == 0.9
    assert run_fraction(335.0, 900.0, {"spill.progress": 1.0}, ends_on_complete=True) == 1.0
    assert run_fraction(10.0, math.inf, {}, ends_on_complete=True) == 0.0
    assert sim_text(0.0, 120.0, False) == "sim    0.0 / 120 s"
    assert sim_text(335.0, 900.0, True) == "sim  335.0 s, at most 900"
    assert sim_text(12.0, math.inf, True) == "sim   12.0 s"


def test_the_terminal_has_the_reports_colours() -> None:
    mission = load_mission_file("hazardous_waste")
    colours = terminal_colours(mission)
    pairs = {r: [(s.name, s.task) for s in mission.sets_of(r)] for r in mission.starting_robots}
    for name, colour in set_colours(pairs).items():
        assert colours[name] == colour
    assert colours["green"] == named_colour("green")
    line = colourer(colours)("[sim 5.00 s] green: move-spill-left | blue: gone")
    spans = {line.plain[s.start : s.end]: str(s.style) for s in line.spans}
    assert spans["move-spill-left"] == colours["move-spill-left"]
    assert spans["green"] == colours["green"]
    assert spans["gone"] == "dim"
    # a set's name inside another name is not coloured
    assert colourer({"push-left": "#1f77b4"})("push-left-far").spans == []


def test_the_status_line_names_sets_and_shows_who_is_gone() -> None:
    watch = FleetWatch(robots=["r1", "r2", "r3"])
    watch.sim_time = 10.0
    watch.on_activity(
        Activity(robot="r1", task="push-left", behavior_set="push-left-far", sim_time=10.0)
    )
    watch.on_activity(
        Activity(robot="r2", task="push-right", behavior_set="push-right", sim_time=10.0)
    )
    watch.on_activity(
        Activity(robot="r3", task="push-right", behavior_set="push-right", sim_time=10.0)
    )
    for r in ("r1", "r2", "r3"):
        watch.on_join("agent", r)
    assert watch.news() == []  # a first join is no news
    status = watch.status()
    assert "r1: push-left-far (push-left)" in status and "r2: push-right" in status
    # r2 seized: the launcher stopped it, then its token went
    watch.on_control(WorldControl(gone=("r2",)))
    watch.on_leave("agent", "r2")
    # r3 cut off: its token went, and no one said it was stopped
    watch.sim_time = 11.0
    watch.on_leave("agent", "r3")
    assert watch.news() == [
        "[sim   10.00 s] r2 left the bus (stopped by a fault)",
        "[sim   11.00 s] r3 left the bus: cut off, or its process ended (its liveliness "
        "token is gone)",
    ]
    watch.sim_time = 30.0  # every broadcast stale by now
    assert watch.doing("r1") == "idle"
    assert watch.doing("r2") == "gone" and watch.doing("r3") == "cut off"
    watch.on_join("agent", "r3")
    assert watch.news() == ["[sim   30.00 s] r3 is back on the bus"]
    assert watch.doing("r3") == "idle"
    # a restarted agent is no longer stopped
    watch.on_control(WorldControl(started=("r2",)))
    watch.on_join("agent", "r2")
    assert watch.doing("r2") == "idle"


def test_a_live_bar_and_the_status_lines_do_not_mix(tmp_path: Path) -> None:
    out = tmp_path / "seize"
    code, raw = in_a_terminal("chaos", "box_seize", "--out", str(out), "--no-report")
    lines = screen(raw)
    text = "\n".join(lines)
    assert code == 0, text
    assert "━" in raw  # the bar was drawn
    # the bar is transient: none of it is left, and no line was glued onto it
    assert not any("━" in ln or "0:00:" in ln for ln in lines), text
    status = [ln for ln in lines if ln.startswith("[sim ")]
    assert any(ln.endswith("fault: r2-right seized (killed, body removed)") for ln in status)
    assert any(ln.endswith("r2-right left the bus (stopped by a fault)") for ln in status), text
    late = [ln for ln in status if "r2-right:" in ln and float(ln[5:12]) > 21.0]
    assert late and all("r2-right: gone" in ln for ln in late), text
    # the bar's total is the scenario's duration from the start
    assert "sim    0.0 / 120 s" in raw and "/ 1 s" not in raw
    # sets in their colours (true colour: the report's hex values). Which sets a status
    # line catches depends on when it is drawn (a lockstep run is over in seconds, and a
    # line may find every robot between two sets): every set printed is checked here, and
    # the colouring itself in test_the_terminal_has_the_reports_colours
    colours = terminal_colours(load_mission_file("box_pushing"))
    printed = re.findall(r"\x1b\[38;2;(\d+);(\d+);(\d+)m([a-z-]+)\x1b\[0m", raw)
    sets = [(name, rgb) for *rgb, name in printed if name in colours]
    for name, rgb in sets:
        assert "#" + "".join(f"{int(v):02x}" for v in rgb) == colours[name], (name, rgb)


def _read_until(proc: subprocess.Popen[str], lines: list[str], done: re.Pattern[str]) -> bool:
    """Read ``proc``'s output into ``lines`` until a line matches ``done`` (True) or the
    output ends (False)."""
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
        if done.search(line):
            return True
    return False


@pytest.mark.slow
def test_a_robot_cut_off_the_bus_is_shown_so_until_it_comes_back(tmp_path: Path) -> None:
    out = tmp_path / "cut"
    proc = start_up(out, "box_pushing", "--duration", "40", "--time-scale", "1")
    lines: list[str] = []
    try:
        # under way: a status line at 3 s of sim time or later
        assert _read_until(proc, lines, re.compile(r"^\[sim +([3-9]|\d\d+)\.\d+ s\] r2")), lines
        [agent] = [p for p in meta(out)["processes"] if p["id"] == "r2-right"]
        os.kill(agent["pid"], signal.SIGSTOP)  # silent: its token goes after a lease
        try:
            time.sleep(4.0)  # how long it stays stopped: several leases (1 s)
        finally:
            os.kill(agent["pid"], signal.SIGCONT)
        code, rest = finish(proc)
        lines += rest.splitlines()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=60)
    text = "\n".join(lines)
    cut = next(i for i, ln in enumerate(lines) if "r2-right left the bus: cut off" in ln)
    back = next(i for i, ln in enumerate(lines) if "r2-right is back on the bus" in ln)
    assert cut < back, text
    said = [m.group(1) for ln in lines[cut + 1 : back] if (m := DOING.search(ln))]
    assert said and all(s == "cut off" for s in said), text
    after = [m.group(1) for ln in lines[back:] if (m := DOING.search(ln))]
    assert "cut off" not in after, text
    assert code in (0, 1), text


DOING = re.compile(r"^\[sim [^]]*\] .*\br2-right: ([^|]+?)(?: \||$)")
"""What a status line says of r2-right."""
