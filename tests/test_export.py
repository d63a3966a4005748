"""What a run leaves for other tools: the MCAP export, the arena snapshots and animation.

One real box_seize run (the session's ``seize_run``, a fleet of processes started through
the command line) is the record; the export is read back with the mcap reader and compared
with the record message by message, its structure checked as ``mcap doctor`` checks it,
its JSON messages validated against their schemas and its Foxglove messages decoded
(tests/mcap_check.py). The hazardous waste run's export is checked in
tests/test_chaos.py, on the run that test makes anyway.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import msgspec
import pytest
from mcap.reader import make_reader
from PIL import Image

from alliance_app.export import PROFILE, expected_payloads, read_back
from alliance_app.scene import load_scene
from alliance_net.messages import MotivationTrace
from alliance_net.record import Record, read_entries
from tests.mcap_check import check_messages, decoded, doctor, latest_at

APP = (sys.executable, "-m", "alliance_app")
FOXGLOVE = ("/foxglove/layout", "/foxglove/scene", "/foxglove/trails", "/foxglove/ir")


@pytest.fixture(scope="module")
def seize_mcap(seize_run: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The box_seize run exported through the command line (under a second): the file and
    what the command printed."""
    target = tmp_path_factory.mktemp("export") / "run.mcap"
    proc = subprocess.run(
        [*APP, "export", str(seize_run), "--mcap", str(target)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return target, proc.stdout


def _epoch(path: Path) -> int:
    with open(path, "rb") as f:
        run = {m.name: m.metadata for m in make_reader(f).iter_metadata()}["alliance.run"]
    return int(run["sim_epoch_ns"])


def test_the_export_holds_every_entry_of_the_record_at_its_sim_and_wall_times(
    seize_run: Path, seize_mcap: tuple[Path, str]
) -> None:
    target, printed = seize_mcap
    last = printed.strip().splitlines()[-1]
    got = read_back(target)
    total = sum(len(v) for v in got.values())
    assert last == f"exported {total} messages on {_channels(target)} channels"

    want = expected_payloads(seize_run)
    entries = list(read_entries(seize_run))
    assert sum(len(v) for v in want.values()) == len(entries)
    epoch = _epoch(target)  # sim time 0 on the wall clock: the record's first entry
    assert epoch == round(entries[0].t * 1e9)
    timed = 0
    for topic, items in want.items():
        assert len(got.get(topic, [])) == len(items), topic
        for (log_ns, pub_ns, encoding, data), (wall, item) in zip(got[topic], items, strict=True):
            assert pub_ns == round(wall * 1e9)  # when the recorder received it
            assert log_ns >= epoch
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
                    assert log_ns == epoch + round(sim * 1e9)
                    timed += 1
    assert timed > len(entries) / 2  # most messages carry their own sim time

    meta = json.loads((seize_run / "fleet.json").read_text())
    started = min(p["started"] for p in meta["processes"])
    ended = (seize_run / "record.bin").stat().st_mtime
    scene = load_scene(seize_run)
    with open(target, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == PROFILE
        times = [(m.log_time, m.publish_time) for _s, _c, m in reader.iter_messages()]
        run = {m.name: m.metadata for m in reader.iter_metadata()}["alliance.run"]
        attached = {a.name: a.data for a in reader.iter_attachments()}
    # dated by the run's wall clock (not 1970), running on sim time
    assert all(started - 1 <= pub / 1e9 <= ended + 1 for _, pub in times)
    assert times[0][0] == epoch
    assert abs(times[-1][0] - (epoch + scene.end * 1e9)) < 1e9
    assert [t for t, _ in times] == sorted(t for t, _ in times)
    assert (run["mission"], run["scenario"]) == ("box_pushing", "box_seize")
    assert attached["world.json"] == (seize_run / "world.json").read_bytes()

    # the Foxglove channels: a scene, IR rays and transforms per world snapshot
    assert len(got["/foxglove/scene"]) == len(scene.frames) > 100
    assert len(got["/foxglove/ir"]) == len(got["/foxglove/tf"]) == len(scene.frames)
    assert len(got["/foxglove/layout"]) == 1
    assert len(scene.frames) // 25 <= len(got["/foxglove/trails"]) <= len(scene.frames) // 25 + 2
    assert {enc for t in FOXGLOVE for _, _, enc, _ in got[t]} == {"protobuf"}
    # each at the sim time of its world snapshot
    assert [log for log, _, _, _ in got["/foxglove/scene"]] == [
        epoch + round(t * 1e9) for t in scene.times
    ]


def test_the_export_is_well_formed_and_every_message_fits_its_schema(
    seize_mcap: tuple[Path, str],
) -> None:
    """About 3 s: jsonschema takes about 0.4 ms a message."""
    target, _ = seize_mcap
    diagnosis = doctor(target)
    assert diagnosis.errors == []
    assert diagnosis.warnings == [f"header profile {PROFILE!r} is not a well-known profile"]
    checked = check_messages(target)
    assert checked.violations == []
    json_messages = sum(
        1 for v in read_back(target).values() for _, _, enc, _ in v if enc == "json"
    )
    assert checked.json == json_messages > 5000
    assert checked.protobuf > 1500


def test_the_doctor_finds_log_times_out_of_order(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "bad.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        cid = w.register_channel(topic="/t", message_encoding="json", schema_id=0)
        for t in (2, 1):
            w.add_message(channel_id=cid, log_time=t, publish_time=t, data=b"{}")
        w.finish()  # type: ignore[no-untyped-call]
    assert doctor(path).errors == ["log time 1 before the previous one 2"]


def _sim(entity: Any) -> float:
    return float({kv.key: kv.value for kv in entity.metadata}["sim_time"])


def test_a_seized_robot_is_deleted_from_the_scene_at_the_seize(
    seize_run: Path, seize_mcap: tuple[Path, str]
) -> None:
    target, _ = seize_mcap
    fault = json.loads((seize_run / "fleet.json").read_text())["faults"][0]
    assert (fault["kind"], fault["robot"]) == ("seize", "r2-right")
    scene = decoded(target, "/foxglove/scene")
    present = ["r2-right" in {e.id for e in m.entities} for _, m in scene]
    at = present.index(False)
    assert at > 0 and not any(present[at:])  # in the scene until the seize, never after
    log_ns, update = scene[at]
    deleted = {(d.type, d.id) for d in update.deletions}
    matching = type(update.deletions[0]).MATCHING_ID
    assert deleted == {(matching, "r2-right"), (matching, "r2-right/trail")}
    sim = _sim(update.entities[0])
    assert fault["sim_time"] <= sim <= fault["sim_time"] + 0.5  # the first snapshot after it
    assert _sim(scene[at - 1][1].entities[0]) < fault["sim_time"]
    assert log_ns == _epoch(target) + round(sim * 1e9)
    # its IR rays go at the same snapshot, its trail at once from the trails topic
    rays = dict(decoded(target, "/foxglove/ir"))[log_ns]
    assert [(d.type, d.id) for d in rays.deletions] == [(matching, "r2-right/ir")]
    assert "r2-right/ir" not in {e.id for e in rays.entities}
    trails = [(t, m) for t, m in decoded(target, "/foxglove/trails") if t >= log_ns]
    assert trails[0][0] == log_ns
    assert [(d.type, d.id) for d in trails[0][1].deletions] == [(matching, "r2-right/trail")]
    for _t, m in trails:
        assert "r2-right/trail" not in {e.id for e in m.entities}
    assert all(not m.deletions for _t, m in trails[1:])


def test_a_seek_to_the_middle_finds_the_layout_the_robots_their_trails_and_rays(
    seize_run: Path, seize_mcap: tuple[Path, str]
) -> None:
    target, _ = seize_mcap
    with open(target, "rb") as f:
        stats = make_reader(f).get_summary()
    assert stats is not None and stats.statistics is not None
    mid = (stats.statistics.message_start_time + stats.statistics.message_end_time) // 2
    found = {topic: latest_at(target, topic, mid) for topic in FOXGLOVE}
    assert all(v is not None for v in found.values()), found
    layout = {e.id: e for e in found["/foxglove/layout"][1].entities}  # type: ignore[index]
    world = json.loads((seize_run / "world.json").read_text())
    for z in world["zones"]:
        zone = layout[f"zone/{z['name']}"]
        assert [t.text for t in zone.texts] == [z["name"]]
        (cube,) = zone.cubes
        assert (cube.size.x, cube.size.y) == tuple(z["size"])
    (outline,) = layout["walls"].lines  # box_pushing has no inner walls: the arena's outline
    corners = {(p.x, p.y) for p in outline.points}
    assert corners == {(0, 0), (8, 0), (8, 5), (0, 5)}

    scene = load_scene(seize_run)
    _, update = found["/foxglove/scene"]  # type: ignore[misc]
    entities = {e.id: e for e in update.entities}
    sim = _sim(entities["r2-left"])
    assert abs(sim - scene.times[scene.frame_index(sim)]) < 1e-6
    assert sim > 30.0  # the middle of the sim time, after the seize
    assert "box" in entities and not entities["box"].texts

    # the trail so far: the trails topic up to its last message, the scene from there on
    _, trails = found["/foxglove/trails"]  # type: ignore[misc]
    (old,) = [e for e in trails.entities if e.id == "r2-left/trail"]
    recent = entities["r2-left/trail"]
    joined = [*old.lines[0].points, *(recent.lines[0].points[1:] if recent.lines else [])]
    assert len(old.lines[0].points) > 20
    here = scene.frames[scene.frame_index(sim)]["r2-left"]
    assert math.hypot(joined[-1].x - here.x, joined[-1].y - here.y) < 0.011
    # IR rays: two points a ray (R-2: eight rays), from the body
    _, rays = found["/foxglove/ir"]  # type: ignore[misc]
    (ray_entity,) = [e for e in rays.entities if e.id == "r2-left/ir"]
    assert len(ray_entity.lines[0].points) == 16
    for p in ray_entity.lines[0].points[::2]:
        assert math.hypot(p.x - here.x, p.y - here.y) < 0.3


def _hex(c: Any) -> str:
    return "#" + "".join(f"{round(v * 255):02x}" for v in (c.r, c.g, c.b))


def test_each_robot_has_the_colour_and_label_of_its_active_set(
    seize_run: Path, seize_mcap: tuple[Path, str]
) -> None:
    target, _ = seize_mcap
    scene = load_scene(seize_run)
    seen = set()
    for _, update in decoded(target, "/foxglove/scene"):
        for e in update.entities:
            if e.id not in scene.sets:  # an object, a trail
                continue
            active = scene.active_at(e.id, _sim(e))
            assert _hex(e.cubes[0].color) == scene.colour_of_set(active), (e.id, active)
            assert e.texts[0].text == f"{e.id}: {active or '-'}"
            seen.add(active)
    assert len(seen - {None}) >= 2 and None in seen  # sets of two tasks, and idle
    assert len({scene.colour_of_set(a) for a in seen}) == len(seen)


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
    got = read_back(tmp_path / "bad.mcap")["/" + bad_key]
    raw = [d for _, _, enc, d in got if enc == "msgpack"]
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
