"""The browser view, in a real browser: a recorded run replayed, and a live fleet followed.

Headless Chromium loads the page that ``alliance view`` serves; the page's own state (its
``#view-state`` element, written each time it draws) says where it drew each robot and
which behavior set it labels each robot with, and that is checked against the record.
Screenshots go to ``test-output/`` (or ``$ALLIANCE_TEST_OUTPUT``).
"""

from __future__ import annotations

import contextlib
import json
import os
import selectors
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from alliance_app.scene import fault_label, load_scene
from alliance_net.waiting import wait_until
from tests.browser import page_state, screenshot
from tests.fleet_helpers import finish, meta, start_up

APP = (sys.executable, "-m", "alliance_app")


def _first_line(proc: subprocess.Popen[str], timeout: float) -> str:
    assert proc.stdout is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if sel.select(timeout=0.5):
            return proc.stdout.readline()
        assert proc.poll() is None, f"alliance view exited with {proc.returncode}"
    raise AssertionError("alliance view printed nothing")


@contextlib.contextmanager
def _view(*args: str) -> Iterator[tuple[subprocess.Popen[str], str]]:
    proc = subprocess.Popen(
        [*APP, "view", *args, "--no-open"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        line = _first_line(proc, 120.0)
        assert line.startswith("view: http://"), line
        yield proc, line.split()[1]
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
        if proc.stdout is not None:
            proc.stdout.close()


def _get(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=30) as r:
        return json.loads(r.read())


def test_a_replay_draws_the_robots_where_the_record_has_them(seize_run: Path) -> None:
    scene = load_scene(seize_run)
    with _view(str(seize_run)) as (_proc, url):
        # before the seize, at the takeover, after it
        for t in (12.0, 27.5, 75.0):
            state = page_state(f"{url}?t={t}&robot=r2-left")
            assert state["loaded"] and not state["live"]
            assert state["t"] == t
            i = scene.frame_index(t)
            assert state["frame"] == i and state["frame_t"] == scene.times[i]
            frame = scene.frames[i]
            drawn = state["robots"]
            assert set(drawn) == {b for b in frame if scene.is_robot(frame[b])}
            for robot, d in drawn.items():
                b = frame[robot]
                assert (d["x"], d["y"], d["heading"]) == (
                    round(b.x, 4),
                    round(b.y, 4),
                    round(b.heading, 4),
                )
            for robot, label in state["labels"].items():
                assert label == scene.active_at(robot, t), (robot, t)
        # the seized robot is gone from the arena after 20 s, its teammate took its end
        late = page_state(f"{url}?t=75")
        assert "r2-right" not in late["robots"]
        takeover = next(t for t, label in scene.moments() if "r2-left takes over" in label)
        then = page_state(f"{url}?t={takeover:.2f}")
        assert scene.task_of("r2-left", then["labels"]["r2-left"]) == "push-right"
        shot = screenshot(f"{url}?t=27.5&robot=r2-left", "view-replay.png")
        assert shot.stat().st_size > 10_000


def _inside(box: list[float], canvas: list[int]) -> bool:
    x, y, w, h = box
    return x >= 0 and y >= 0 and x + w <= canvas[0] and y + h <= canvas[1]


def _apart(a: list[float], b: list[float]) -> bool:
    return a[0] + a[2] <= b[0] or b[0] + b[2] <= a[0] or a[1] + a[3] <= b[1] or b[1] + b[3] <= a[1]


def test_a_replay_opens_on_its_first_frame_and_plays(seize_run: Path) -> None:
    scene = load_scene(seize_run)
    assert scene.times[0] > 0  # no snapshot at t = 0: the page must not wait for one
    first = scene.frames[0]
    with _view(str(seize_run)) as (_proc, url):
        state = page_state(url)
        assert state["loaded"] and not state["live"] and not state["follow_shown"]
        assert state["frame"] == 0 and state["frame_t"] == scene.times[0]
        assert set(state["robots"]) == {b for b in first if scene.is_robot(first[b])} != set()
        for robot, d in state["robots"].items():
            b = first[robot]
            assert [d["x"], d["y"]] == [round(b.x, 4), round(b.y, 4)]
        assert not state["playing"] and state["button"] == "play"
        # every label inside the canvas, none over another
        boxes = [d["box"] for d in state["drawn_labels"].values()]
        assert len(boxes) == len(state["robots"])
        assert all(_inside(b, state["canvas"]) for b in boxes)
        assert all(_apart(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
        # the set names of each motivation chart's legend do not overlap
        for robot, entries in state["chart_legends"].items():
            rects = [e[1:] for e in entries]
            assert len(rects) == len(scene.sets[robot])
            assert all(_apart(a, b) for i, a in enumerate(rects) for b in rects[i + 1 :]), robot
        # ?play=1 plays: time goes on, and the button says so
        played = page_state(f"{url}?play=1", budget_ms=6000)
        assert played["playing"] and played["button"] == "pause"
        assert played["t"] > scene.times[0] + 1.0, played["t"]
        assert played["frame"] == scene.frame_index(played["t"]) > 0


def test_a_replay_shows_the_reports_colours_faults_and_mission_events(seize_run: Path) -> None:
    scene = load_scene(seize_run)
    with _view(str(seize_run)) as (_proc, url):
        page = _get(url + "events?since=0")
        assert page["colours"]["sets"] == scene.set_colours
        assert page["colours"]["idle"] == scene.colour_of_set(None)
        assert page["colours"]["named"] == {}  # no robot of box_pushing is named after a colour
        t = 75.0
        state = page_state(f"{url}?t={t}")
        assert state["set_colours"] == scene.set_colours
        for robot in state["robots"]:
            assert state["fills"][robot] == scene.colour_of_set(scene.active_at(robot, t))
        texts = [line["text"] for line in state["log"]]
        # the fault in words, its id apart (not glued on)
        assert "fault: seize r2-right" in texts, texts
        assert "r2-right left" in texts
        # the mission's own events (box_pushing's "pushed"), each once, up to the page's time
        pushed = [line for line in state["log"] if line["cls"] == "mission"]
        sent = [e for e in scene.mission_events if e[2] == "pushed" and e[0] <= t]
        assert pushed and sum(line["count"] for line in pushed) == len(sent)
        assert all(line["text"].split(":")[1].split()[0] == "pushed" for line in pushed)


@pytest.mark.slow
def test_a_live_view_follows_a_running_fleet(tmp_path: Path) -> None:
    out = tmp_path / "live"
    proc = start_up(out, "--duration", "60", "--time-scale", "2")
    try:
        assert wait_until(lambda: meta(out).get("state") == "running", 120.0), meta(out)
        with _view("--attach", str(out)) as (_view_proc, url):
            status = url + "status"
            assert wait_until(lambda: _get(status)["frames"] >= 25, 120.0)
            # a question about what has not happened yet is answered as soon as it has
            now = _get(url + "status")["events"]
            asked = time.monotonic()
            news = _get(f"{url}events?since={now}&wait=3")
            assert news["live"] and news["events"], news
            assert time.monotonic() - asked < 3.0
            state = page_state(url, budget_ms=6000)
            assert state["live"] and state["loaded"] and state["follow_shown"]
            assert state["frames"] >= 25 and state["t"] > 0
            shot = screenshot(url, "view-live.png", budget_ms=4000)
            assert shot.stat().st_size > 10_000
            # the page drew what the server had at that frame, and labelled each robot
            # with the set active at the page's time in the events it had read
            assert state["t"] == state["frame_t"]  # following live: the newest frame
            events = _get(url + "events?since=0")["events"][: state["events"]]
            frames = [e for e in events if e["k"] == "frame"]
            assert len(frames) == state["frames"]
            seen = frames[state["frame"]]
            assert seen["t"] == state["frame_t"]
            for robot, d in state["robots"].items():
                assert [d["x"], d["y"], d["heading"]] == seen["bodies"][robot]
            for robot, label in state["labels"].items():
                changes = [
                    e["set"]
                    for e in events
                    if e["k"] == "active" and e["robot"] == robot and e["t"] <= state["t"]
                ]
                assert label == (changes[-1] if changes else None), robot
        code, text = finish(proc)
        assert code in (0, 1) and "report:" in text, text  # 1: not complete in 60 s
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=60)
    # and what the server had live is what the recorder recorded at that sim time
    scene = load_scene(out)
    i = scene.times.index(state["frame_t"])
    for robot, d in state["robots"].items():
        b = scene.frames[i][robot]
        assert (d["x"], d["y"], d["heading"]) == (round(b.x, 4), round(b.y, 4), round(b.heading, 4))


def test_a_fault_reads_as_words_with_its_id_apart() -> None:
    assert fault_label({"id": "seize-right", "kind": "seize", "robot": "r2-right"}) == (
        "seize r2-right"
    )
    assert fault_label({"id": "spare", "kind": "add", "robot": "r4"}) == "add r4"
    assert fault_label({"id": "swap", "kind": "replace", "robot": "r1", "by": "r5"}) == (
        "replace r1 by r5"
    )
    split = {"id": "split", "kind": "transport", "directive": {"kind": "partition"}}
    assert fault_label(split) == "partition on the bus"
    block = {"id": "b", "kind": "world", "world": {"kind": "block_sensor", "robot": "green"}}
    assert fault_label(block) == "world block_sensor green"
    assert fault_label({"id": "join", "kind": "heal", "heals": ["split"]}) == "heal split"
    thaw = {"id": "t", "kind": "thaw", "robot": "r1", "effect": "none: not frozen"}
    assert fault_label(thaw) == "thaw r1 (none: not frozen)"
