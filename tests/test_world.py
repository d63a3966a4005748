"""The world simulation: physics, sensors against known geometry, effectors, faults."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest

from alliance_net.errors import ConfigError
from alliance_net.messages import ActuatorCommand, WorldFault
from alliance_net.worlds.spec import find_world, load_world, world_from_data
from world_server.world import World


def open_world(**extra: Any) -> World:
    """A 6 x 4 m empty arena with one R-2 at (1, 2) facing +x, plus what ``extra`` adds."""
    data: dict[str, Any] = {
        "name": "test",
        "arena": {"width": 6.0, "height": 4.0},
        "robots": [{"id": "r1", "body": "R-2", "position": [1.0, 2.0], "heading": 0.0}],
    }
    for k, v in extra.items():
        data[k] = v
    return World(world_from_data(data, "<test>"))


def drive(w: World, seconds: float, **speeds: tuple[float, float]) -> None:
    end = w.sim_time + seconds
    while w.sim_time < end - 1e-9:
        for rid, (left, right) in speeds.items():
            w.command(ActuatorCommand(robot=rid, left=left, right=right))
        w.step()


# -- physics --------------------------------------------------------------------------


def test_a_robot_drives_the_distance_its_wheel_speeds_imply() -> None:
    w = open_world()
    drive(w, 5.0, r1=(0.2, 0.2))
    x, y = w.robots["r1"].body.position
    assert x - 1.0 == pytest.approx(1.0, abs=0.03)  # 0.2 m/s for 5 s
    assert y == pytest.approx(2.0, abs=0.01)


def test_a_robot_turns_as_its_wheel_speeds_imply() -> None:
    w = open_world()
    drive(w, 2.0, r1=(-0.1, 0.1))
    r = w.robots["r1"]
    expected = 0.2 / r.type.track * 2.0
    assert r.body.angle == pytest.approx(expected, rel=0.05)
    assert r.body.position.x == pytest.approx(1.0, abs=0.02)


def push_box(pattern: str, seconds: float = 40.0) -> tuple[float, float]:
    """Push the box of the box pushing world in short pushes; (displacement, max |heading error|)."""
    w = World(find_world("box_pushing"))
    worst = 0.0
    while w.sim_time < seconds:
        phase = int(w.sim_time // 1.5)
        pushing = {"both": {"r2-left", "r2-right"}, "left": {"r2-left"}}.get(
            pattern, {"r2-left"} if phase % 2 == 0 else {"r2-right"}
        )
        for rid in w.robots:
            v = 0.1 if rid in pushing else 0.0
            w.command(ActuatorCommand(robot=rid, left=v, right=v))
        w.step()
        worst = max(worst, abs(w.truth().progress["box.heading_error"]))
    truth = w.truth().progress
    return truth["box.displacement"], worst


def test_a_box_pushed_alternately_at_both_ends_advances_with_bounded_heading_error() -> None:
    displacement, worst = push_box("alternate")
    assert displacement > 1.5
    assert worst < 10.0


def test_a_box_pushed_at_one_end_only_turns() -> None:
    displacement, worst = push_box("left", seconds=10.0)
    assert worst > 30.0
    assert displacement < 0.8


def test_one_robot_cannot_move_the_long_box_from_its_middle() -> None:
    spec = find_world("box_pushing")
    w = World(spec)
    w.remove_robot("r2-right")
    r = w.robots["r2-left"]
    r.body.position = (1.64, 2.5)
    r.control.position = (1.64, 2.5)
    drive(w, 4.0, **{"r2-left": (0.2, 0.2)})
    assert w.truth().progress["box.displacement"] < 0.02


def test_same_seed_and_commands_give_the_same_run() -> None:
    def run(seed: int) -> tuple[Any, ...]:
        w = World(find_world("box_pushing"), seed=seed)
        frames = []
        for i in range(200):
            for rid in w.robots:
                w.command(ActuatorCommand(robot=rid, left=0.1 + 0.01 * (i % 3), right=0.1))
            w.step()
            frames += w.frames_due()
        return tuple(w.truth().progress.items()), tuple(frames)

    assert run(3) == run(3)
    assert run(3)[1] != run(4)[1]  # the noise differs; the physics does not depend on it
    assert run(3)[0] == run(4)[0]


# -- sensors ------------------------------------------------------------------------------


def test_ir_ray_reads_the_distance_to_a_wall_within_its_noise() -> None:
    w = open_world()
    r = w.robots["r1"]
    r.body.position = (5.7, 2.0)  # front 0.3 m - 0.175 m = 0.125 m from the wall at x = 6
    names = [ray.name for ray in r.type.sensors.ir]
    i = names.index("finger:left")
    ray = r.type.sensors.ir[i]
    readings = [w.frame("r1").ir[i] for _ in range(400)]
    true = 6.0 - 0.025 - (5.7 + ray.offset[0])  # wall half-thickness 0.025
    mean = sum(readings) / len(readings)
    assert mean == pytest.approx(true, abs=0.005)
    sd = math.sqrt(sum((x - mean) ** 2 for x in readings) / len(readings))
    assert sd == pytest.approx(ray.noise * true, rel=0.25)


def test_nothing_in_range_reads_infinity_and_a_disabled_sensor_reads_nothing() -> None:
    w = open_world()
    r = w.robots["r1"]
    r.body.position = (0.2, 2.0)  # back to the left wall: side and front rays see nothing
    names = [ray.name for ray in r.type.sensors.ir]
    frame = w.frame("r1")
    assert frame.ir[names.index("front:left")] == math.inf
    r.body.position = (3.0, 3.75)  # left side 0.225 m from the top wall
    near = w.frame("r1").ir[names.index("side:left:front")]
    assert near < 0.3
    ev = w.apply_fault(WorldFault(id="blue", kind="sensor_off", robot="r1", sensor="ir:side"))
    assert ev.event == "applied"
    frame = w.frame("r1")
    assert all(frame.ir[i] == math.inf for i, n in enumerate(names) if n.startswith("side"))
    assert frame.ir[names.index("side:left:front")] == math.inf


def test_break_beam_fires_with_an_object_in_the_gripper_and_the_gripper_holds_it() -> None:
    w = open_world(
        objects=[
            {
                "name": "can",
                "kind": "spill",
                "position": [1.25, 2.0],
                "size": [0.06, 0.06],
                "graspable": True,
            }
        ]
    )
    assert w.frame("r1").beam is True
    w.command(ActuatorCommand(robot="r1", left=0.0, right=0.0, gripper="close"))
    assert w.robots["r1"].held is not None
    drive(w, 3.0, r1=(-0.15, -0.15))  # back away: the can comes along
    can = w.objects["can"].body.position
    assert can.x < 1.0
    w.command(ActuatorCommand(robot="r1", left=0.0, right=0.0, gripper="open"))
    assert w.robots["r1"].held is None and w.frame("r1").extra == {}


def test_bump_reports_the_side_of_the_contact() -> None:
    w = open_world()
    w.robots["r1"].body.position = (5.5, 2.0)
    drive(w, 2.0, r1=(0.2, 0.2))
    assert w.frame("r1").bump == (True, False, False, False)


def test_pose_is_noisy_and_zones_are_virtual_sensors() -> None:
    w = open_world(
        zones=[{"name": "home", "kind": "start", "center": [1.0, 2.0], "size": [1.0, 1.0]}]
    )
    poses = [w.frame("r1").pose for _ in range(300)]
    xs = [p.x for p in poses if p is not None]
    assert sum(xs) / len(xs) == pytest.approx(1.0, abs=0.01)
    assert max(xs) - min(xs) > 0.05
    assert w.frame("r1").zones == ("home",)


def test_frames_come_at_the_body_types_rate_stamped_with_sim_time() -> None:
    w = open_world()
    frames = []
    for _ in range(100):  # 2 s at 50 Hz
        w.step()
        frames += w.frames_due()
    assert len(frames) == 20  # 10 Hz
    assert [f.seq for f in frames] == list(range(1, 21))
    gaps = {round(b.sim_time - a.sim_time, 6) for a, b in itertools.pairwise(frames)}
    assert gaps == {0.1}


# -- effectors and faults -------------------------------------------------------------------------


def test_a_robot_whose_commands_stop_stops_in_place() -> None:
    w = open_world()
    drive(w, 1.0, r1=(0.2, 0.2))
    x_at_silence = w.robots["r1"].body.position.x
    for _ in range(100):  # 2 s with no command
        w.step()
    stopped = w.robots["r1"].body.position.x
    assert stopped - x_at_silence < 0.2 * 0.5 + 0.03  # at most the command timeout of motion
    for _ in range(50):
        w.step()
    assert w.robots["r1"].body.position.x == pytest.approx(stopped, abs=1e-3)


def test_weaken_hold_and_heal() -> None:
    w = open_world()
    assert (
        w.apply_fault(WorldFault(id="w", kind="weaken", robot="r1", amount=0.5)).event == "applied"
    )
    drive(w, 2.0, r1=(0.2, 0.2))
    assert w.robots["r1"].body.position.x - 1.0 == pytest.approx(0.2, abs=0.02)
    w.heal(("w",))
    w.apply_fault(WorldFault(id="h", kind="hold", robot="r1"))
    x = w.robots["r1"].body.position.x
    drive(w, 2.0, r1=(0.2, 0.2))
    assert w.robots["r1"].body.position.x == pytest.approx(x, abs=0.005)
    [ev] = w.heal(("h",))
    assert (ev.event, ev.fault) == ("healed", "h")
    drive(w, 1.0, r1=(0.2, 0.2))
    assert w.robots["r1"].body.position.x > x + 0.15


def test_noise_fault_adds_noise_and_heals() -> None:
    w = open_world()
    w.robots["r1"].body.position = (5.7, 2.0)
    names = [ray.name for ray in w.robots["r1"].type.sensors.ir]
    i = names.index("finger:left")

    def spread() -> float:
        xs = [w.frame("r1").ir[i] for _ in range(300)]
        m = sum(xs) / len(xs)
        return math.sqrt(sum((x - m) ** 2 for x in xs) / len(xs))

    quiet = spread()
    w.apply_fault(
        WorldFault(id="n", kind="sensor_noise", robot="r1", sensor="ir:finger", amount=0.2)
    )
    assert spread() > 5 * quiet
    w.heal(("n",))
    assert spread() < 2 * quiet


def test_remove_and_add_bodies() -> None:
    w = World(find_world("box_pushing"))
    assert "genghis" not in w.robots  # a spare
    ev = w.apply_fault(WorldFault(id="out", kind="remove_body", robot="r2-right"))
    assert ev.event == "applied" and "r2-right" not in w.robots
    ev = w.apply_fault(WorldFault(id="in", kind="add_body", robot="genghis"))
    assert ev.event == "applied" and w.robots["genghis"].type.name == "Genghis-II"
    ev = w.apply_fault(
        WorldFault(id="in2", kind="add_body", robot="x9", body_type="Nomad", position=(6.0, 1.0))
    )
    assert ev.event == "applied"
    assert w.apply_fault(WorldFault(id="in", kind="hold", robot="x9")).event == "rejected"
    assert w.apply_fault(WorldFault(id="bad", kind="hold", robot="nobody")).event == "rejected"
    healed = w.heal()
    assert {e.fault for e in healed} == {"out", "in", "in2"}
    assert set(w.robots) == {"r2-left", "r2-right"}


def test_truth_reports_box_progress_and_completion() -> None:
    w = World(find_world("box_pushing"))
    t = w.truth()
    assert t.progress["box.displacement"] == 0.0 and not t.complete
    box = w.objects["box"].body
    box.position = (4.1, 2.5)
    t = w.truth()
    assert t.progress["box.displacement"] == pytest.approx(2.1)
    assert t.complete
    assert t.progress["box.progress"] == 1.0  # bounded: not 105 %


def test_box_progress_is_whole_exactly_when_the_box_is_delivered_into_the_goal() -> None:
    """Progress and completion say one thing: 100 % is complete, and a complete box lies
    in the goal zone the report draws; short of it, the progress is the share of the way."""
    w = World(find_world("box_pushing"))
    box = w.objects["box"].body
    seen = []
    for x, turned in ((3.0, 0.0), (3.9, 0.0), (4.05, 0.0), (5.5, 0.0), (1.5, 0.0), (4.5, 40.0)):
        box.position = (x, 2.5)
        box.angle = math.radians(90.0 + turned)
        t = w.truth()
        seen.append((t.progress["box.progress"], t.complete, w.in_zone((x, 2.5), "goal")))
    assert seen[0][0] == pytest.approx(0.5) and not seen[0][1] and not seen[0][2]
    assert seen[1][0] == pytest.approx(0.95) and not seen[1][1] and not seen[1][2]
    assert seen[2] == (1.0, True, True)
    assert seen[3] == (1.0, True, True)  # pushed beyond the distance: still 100 %
    assert seen[4][0] == 0.0 and not seen[4][1]  # pushed back: not negative
    # far enough but turned more than the objective allows: not complete, not 100 %
    assert seen[5][0] < 1.0 and not seen[5][1]


# -- the world file -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "field", "expected"),
    [
        ('name = "x"\nrobots = []\n', "arena", "required"),
        ('name = "x"\nrobots = []\n[arena]\nwidth = -1\nheight = 2\n', "arena.width", "> 0.0"),
        (
            'name = "x"\n[arena]\nwidth = 2\nheight = 2\n[[robots]]\nid = "a"\nbody = "R-9"\nposition = [1, 1]\n',
            "robots[0].body",
            "one of the body types",
        ),
        (
            'name = "x"\n[arena]\nwidth = 2\nheight = 2\n[[robots]]\nid = "a"\nbody = "R-2"\nposition = [5, 1]\n',
            "robots[0].position",
            "inside",
        ),
        (
            'name = "x"\nrobots = []\ncolour = 1\n[arena]\nwidth = 2\nheight = 2\n',
            "colour",
            "no such field",
        ),
        ('name = "x"\nrobots = [\n', "$", "valid TOML"),
        (
            'name = "x"\nrobots = []\n[arena]\nwidth = 2\nheight = 2\n[[objectives]]\nkind = "push_box"\nobject = "nope"\n',
            "objectives[0].object",
            "name of one of the objects",
        ),
        (
            'name = "x"\nrobots = []\n[arena]\nwidth = 2\nheight = 2\n[[zones]]\nname = "z"\nkind = "report"\ncenter = [1, 1]\nsize = [1, 1]\n[[objectives]]\nkind = "report"\nzone = "z"\n',
            "objectives[0].event",
            "the kind of the mission event",
        ),
        (
            'name = "x"\nrobots = []\n[arena]\nwidth = 2\nheight = 2\n[[objectives]]\nkind = "travel"\n',
            "objectives[0].distance",
            "above 0",
        ),
    ],
)
def test_a_malformed_world_file_fails_with_file_field_and_expectation(
    tmp_path: Path, text: str, field: str, expected: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_world(path)
    assert info.value.source == str(path)
    assert info.value.field == field
    assert expected in info.value.expected


def test_unknown_shipped_world_lists_the_shipped_ones() -> None:
    with pytest.raises(ConfigError, match="box_pushing"):
        find_world("no-such-world")


def test_the_fast_ray_cast_agrees_with_pymunks_public_query() -> None:
    import random

    import pymunk

    from world_server.raycast import make_caster

    w = World(find_world("box_pushing"))
    cast = make_caster(w.space)
    rng = random.Random(5)
    hits = 0
    for _ in range(2000):
        a = (rng.uniform(0, 8), rng.uniform(0, 5))
        b = (rng.uniform(0, 8), rng.uniform(0, 5))
        f = pymunk.ShapeFilter(group=rng.randrange(0, 3))
        ref = w.space.segment_query_first(a, b, 0.0, f)
        got = cast(a, b, f)
        if ref is None:
            assert got is None
        else:
            hits += 1
            assert got == pytest.approx(ref.alpha, abs=1e-12)
    assert hits > 100


def test_a_barrier_blocks_except_at_its_opening_and_delivery_is_counted() -> None:
    w = open_world(
        barriers=[
            {"start": [3.0, 0.0], "end": [3.0, 4.0], "openings": [{"at": 3.0, "width": 0.6}]}
        ],
        zones=[{"name": "goal", "kind": "goal", "center": [5.0, 3.0], "size": [1.0, 1.0]}],
        objects=[
            {
                "name": "spill1",
                "kind": "spill",
                "position": [1.5, 1.0],
                "size": [0.06, 0.06],
                "graspable": True,
            },
            {
                "name": "spill2",
                "kind": "spill",
                "position": [5.0, 3.0],
                "size": [0.06, 0.06],
                "graspable": True,
            },
            {
                "name": "bin",
                "kind": "bin",
                "position": [5.5, 1.0],
                "size": [0.4, 0.4],
                "static": True,
            },
        ],
        objectives=[{"kind": "deliver", "name": "spills", "objects": "spill", "zone": "goal"}],
    )
    r = w.robots["r1"]
    names = [ray.name for ray in r.type.sensors.ir]
    front = names.index("front:left")
    r.body.position = (2.6, 1.0)  # facing the barrier at x = 3
    assert w.frame("r1").ir[front] < 0.3
    r.body.position = (2.6, 2.97)  # facing the opening (y 2.7 .. 3.3)
    assert w.frame("r1").ir[front] == math.inf
    r.body.position = (5.0, 1.0)  # facing the static bin
    assert w.frame("r1").ir[front] < 0.3
    t = w.truth()
    assert (t.progress["spills.delivered"], t.progress["spills.total"], t.complete) == (
        1.0,
        2.0,
        False,
    )
    w.objects["spill1"].body.position = (5.2, 3.2)
    assert w.truth().complete


def test_a_body_that_comes_back_numbers_its_frames_on() -> None:
    """Frame numbers of one robot never repeat, even across a removal and a re-add (an
    agent ignores a frame number it has seen)."""
    w = World(find_world("box_pushing"))
    seqs = []
    for _ in range(3):
        seqs.append(w.frame("r2-left").seq)
    w.apply_fault(WorldFault(id="out", kind="remove_body", robot="r2-left"))
    w.heal(("out",))
    seqs.append(w.frame("r2-left").seq)
    assert seqs == sorted(set(seqs)) and len(seqs) == 4


def test_a_spill_grows_and_shrinks_and_heals_back() -> None:
    w = open_world(
        objects=[
            {
                "name": "can",
                "kind": "spill",
                "position": [3.0, 2.0],
                "size": [0.1, 0.1],
                "mass": 0.3,
                "graspable": True,
            },
            {
                "name": "can2",
                "kind": "spill",
                "position": [1.25, 2.0],
                "size": [0.1, 0.1],
                "graspable": True,
            },
        ],
        zones=[{"name": "goal", "kind": "goal", "center": [5.0, 2.0], "size": [1.0, 1.0]}],
        objectives=[{"kind": "deliver", "name": "spill", "objects": "spill", "zone": "goal"}],
    )
    assert w.truth().progress["spill.total"] == 2.0
    grow = WorldFault(id="g", kind="add_object", object="can3", like="can", position=(5.0, 2.1))
    assert w.apply_fault(grow).event == "applied"
    assert w.objects["can3"].spec.mass == 0.3 and w.objects["can3"].spec.graspable
    assert w.truth().progress["spill.total"] == 3.0
    assert w.truth().progress["spill.delivered"] == 1.0  # it appeared inside the goal
    again = WorldFault(id="g2", kind="add_object", object="can3", like="can", position=(1, 1))
    assert w.apply_fault(again).event == "rejected"
    # an object held in a gripper is let go when it is taken away
    w.command(ActuatorCommand(robot="r1", left=0.0, right=0.0, gripper="close"))
    assert w.robots["r1"].held is w.objects["can2"]
    shrink = WorldFault(id="s", kind="remove_object", object="can2")
    assert w.apply_fault(shrink).event == "applied"
    assert "can2" not in w.objects and w.robots["r1"].held is None
    assert w.truth().progress["spill.total"] == 2.0
    drive(w, 1.0)  # the physics goes on without it
    assert w.apply_fault(WorldFault(id="x", kind="remove_object", object="nope")).event == (
        "rejected"
    )
    w.heal(("s", "g"))
    assert "can2" in w.objects and "can3" not in w.objects
    assert w.truth().progress["spill.total"] == 2.0


def test_a_report_objective_is_met_by_a_report_from_inside_its_zone_only() -> None:
    w = open_world(
        zones=[{"name": "desk", "kind": "report", "center": [3.0, 2.0], "size": [0.6, 0.6]}],
        objectives=[{"kind": "report", "name": "report", "zone": "desk", "event": "report"}],
    )
    assert not w.truth().complete and w.truth().progress["report.reported"] == 0.0
    assert w.hear_event("r1", "report", 1.0) is None  # r1 stands at (1, 2): outside
    assert w.hear_event("nobody", "report", 1.0) is None
    drive(w, 10.0, r1=(0.2, 0.2))  # 2 m along +x: into the zone
    assert w.hear_event("r1", "done", 11.0) is None  # another kind of event
    assert not w.truth().complete
    assert w.hear_event("r1", "report", 11.0) == "report report"
    assert w.hear_event("r1", "report", 12.0) is None  # met once
    assert w.truth().complete and w.truth().progress["report.progress"] == 1.0


def test_travel_measures_the_distance_driven_in_a_zone_and_a_measure_does_not_hold_completion() -> (
    None
):
    w = open_world(
        zones=[
            {"name": "west", "kind": "area", "center": [1.5, 2.0], "size": [3.0, 4.0]},
            {"name": "desk", "kind": "report", "center": [0.5, 0.5], "size": [1.0, 1.0]},
        ],
        objectives=[
            {"kind": "travel", "name": "west", "zone": "west", "distance": 1.0, "required": False},
            {"kind": "report", "name": "report", "zone": "desk", "event": "report"},
        ],
    )
    drive(w, 15.0, r1=(0.2, 0.2))  # from x = 1 to x = 4: 2 m of it in the west half
    far = w.truth().progress["west.distance"]
    assert 1.7 < far < 2.3, far
    assert w.truth().progress["west.progress"] == 1.0
    assert not w.truth().complete  # the measure is met, the report is not: not complete
