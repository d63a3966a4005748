"""What a run leaves for other tools: the MCAP export, the arena snapshots and animation.

One real box_seize run (the session's ``seize_run``, a fleet of processes started through
the command line) is the record; the export is read back with the mcap reader and compared with the record
message by message.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import msgspec
from PIL import Image

from alliance_app.export import expected_payloads, read_back
from alliance_app.scene import load_scene
from alliance_net.messages import MotivationTrace
from alliance_net.record import Record, read_entries

APP = (sys.executable, "-m", "alliance_app")


def test_the_export_holds_every_entry_of_the_record_at_its_sim_time(
    seize_run: Path, tmp_path: Path
) -> None:
    target = tmp_path / "run.mcap"
    proc = subprocess.run(
        [*APP, "export", str(seize_run), "--mcap", str(target)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    got = read_back(target)
    total = sum(len(v) for v in got.values())
    assert last == f"exported {total} messages on {_channels(target)} channels"

    want = expected_payloads(seize_run)
    entries = sum(1 for _ in read_entries(seize_run))
    assert sum(len(v) for v in want.values()) == entries
    timed = 0
    for topic, items in want.items():
        assert len(got.get(topic, [])) == len(items), topic
        for (log_ns, encoding, data), item in zip(got[topic], items, strict=True):
            if isinstance(item, tuple):  # a membership change
                body = json.loads(data)
                assert (body["kind"], body["key"]) == item[1:]
            elif isinstance(item, bytes):
                assert encoding == "msgpack" and data == item
            else:
                assert encoding == "json"
                assert json.loads(data) == _plain(msgspec.to_builtins(item))
                sim = item.trace.now if isinstance(item, MotivationTrace) else None
                sim = getattr(item, "sim_time", sim)
                if isinstance(sim, int | float):
                    assert log_ns == round(sim * 1e9)
                    timed += 1
    assert timed > entries / 2  # most messages carry their own sim time

    # the Foxglove channels: a scene and a transform per world snapshot
    scene = load_scene(seize_run)
    assert len(got["/foxglove/scene"]) == len(scene.frames) > 100
    assert len(got["/foxglove/tf"]) == len(scene.frames)
    assert {enc for _, enc, _ in got["/foxglove/scene"]} == {"protobuf"}


def _plain(x: Any) -> Any:
    """JSON's view of a message: lists for tuples, null for a non-finite float (an IR ray
    that sees nothing reads inf)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _channels(path: Path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return len(summary.channels)


def test_an_export_of_a_record_with_a_malformed_message_keeps_its_bytes(
    seize_run: Path, tmp_path: Path
) -> None:
    import shutil

    from alliance_app.export import export
    from alliance_net.record import RecordWriter

    copy = tmp_path / "run"
    shutil.copytree(seize_run, copy)
    rec = Record(copy)
    bad_key = rec.keys.key("robot/r2-left/activity")
    w = RecordWriter(copy)
    w.append("msg", bad_key, "r2-left", b"\xc1 not msgpack")
    w.close()
    done = export(copy, tmp_path / "bad.mcap")
    assert done.undecoded == 1
    raw = [d for _, enc, d in read_back(tmp_path / "bad.mcap")["/" + bad_key] if enc == "msgpack"]
    assert raw == [b"\xc1 not msgpack"]


def test_the_report_has_arena_snapshots_and_an_animation(seize_run: Path) -> None:
    snap = seize_run / "arena.png"
    gif = seize_run / "arena.gif"
    assert snap.exists() and gif.exists()
    with Image.open(gif) as im:
        assert im.n_frames > 10
    page = (seize_run / "report.html").read_text()
    assert "arena.png" in page and "arena.gif" in page

    scene = load_scene(seize_run)
    labels = [label for _, label in scene.moments()]
    assert labels[0] == "start" and labels[-1] == "end"
    assert "seize r2-right" in labels
    # the survivor takes over the seized robot's end: a takeover moment
    assert any("r2-left takes over" in label for label in labels)
    # world.json holds the world the run was in
    world = msgspec.json.decode((seize_run / "world.json").read_bytes())
    assert {r["id"] for r in world["robots"]} >= {"r2-left", "r2-right"}


def test_the_report_shows_control_messages_that_the_controller_did_not_send(
    seize_run: Path, tmp_path: Path
) -> None:
    import shutil

    from alliance_app.report import draw, foreign_control
    from alliance_net.codec import encode
    from alliance_net.messages import FaultDirective, Scope, WorldControl
    from alliance_net.record import RecordWriter

    assert foreign_control(Record(seize_run)) == []  # the controller's own are not listed
    assert "not from the chaos controller" not in (seize_run / "report.html").read_text()
    copy = tmp_path / "run"
    shutil.copytree(seize_run, copy)
    rec = Record(copy)
    w = RecordWriter(copy)
    forged = FaultDirective(
        id="mute", kind="drop", probability=1.0, scope=Scope(keys="world/*/sense"), lifetime=60
    )
    w.append("msg", rec.keys.chaos, "rogue", encode(forged))
    w.append("msg", rec.keys.world_control, "rogue", encode(WorldControl(paused=True)))
    w.close()
    found = foreign_control(Record(copy))
    assert [(sender, key) for _t, sender, key, _w in found] == [
        ("rogue", "chaos/transport"),
        ("rogue", "world/control"),
    ]
    page = draw(copy).read_text()
    assert "2 fault, heal or world-control messages came from others" in page
    assert "rogue" in page and "world/*/sense" in page


def test_the_summary_warns_of_an_agent_whose_traffic_never_reached_the_record(
    seize_run: Path, tmp_path: Path
) -> None:
    import shutil

    from alliance_app.report_text import missing_traffic, summarize

    assert missing_traffic(seize_run, Record(seize_run)) == []
    copy = tmp_path / "run"
    shutil.copytree(seize_run, copy)
    meta = json.loads((copy / "fleet.json").read_text())
    meta["processes"].append({"role": "agent", "id": "r9", "pid": 1, "argv": []})
    (copy / "fleet.json").write_text(json.dumps(meta))
    text = summarize(copy)
    assert "warning: no message of agent r9 reached the record" in text
    assert "r2-left reached" not in text
