"""The colour of each behavior set: one per set, shades of its task's colour, and never a
colour another robot is named after."""

from __future__ import annotations

from alliance_app.colours import (
    IDLE_COLOUR,
    PALETTE,
    looks_like,
    named_colour,
    set_colours,
    task_colours,
)


def test_each_set_has_its_own_colour_and_sets_of_one_task_share_its_hue() -> None:
    sets = {
        "r1": [("push-left", "push"), ("push-right", "push"), ("report", "report")],
        "r2": [("push-left", "push"), ("push-right", "push")],
    }
    colours = set_colours(sets)
    assert set(colours) == {"push-left", "push-right", "report"}
    assert len(set(colours.values())) == 3
    base = task_colours(["push", "report"])
    assert colours["push-left"] == base["push"]
    assert looks_like(colours["push-right"], base["push"])
    assert not looks_like(colours["report"], base["push"])
    assert IDLE_COLOUR not in colours.values()


def test_the_same_sets_get_the_same_colours_in_any_order() -> None:
    a = set_colours([("b", "t2"), ("a", "t1"), ("c", "t1")])
    b = set_colours([("c", "t1"), ("a", "t1"), ("b", "t2")])
    assert a == b


def test_no_robot_is_drawn_in_a_colour_another_robot_is_named_after() -> None:
    robots = ["red", "green", "gold"]
    tasks = [f"task{i}" for i in range(5)]
    colours = task_colours(tasks, robots)
    for robot in robots:
        named = named_colour(robot)
        assert named is not None
        for c in colours.values():
            assert not looks_like(c, named), (robot, c)
    # without those names the palette is used in order
    assert list(task_colours(tasks).values()) == list(PALETTE[:5])


def test_a_colour_word_anywhere_in_a_robot_name_counts() -> None:
    assert named_colour("r2-Green") == named_colour("green")
    assert named_colour("scout") is None


def test_no_task_is_drawn_in_the_idle_grey_and_many_tasks_do_not_repeat_a_colour() -> None:
    tasks = [f"watch-a{k}" for k in range(1, 13)]
    colours = task_colours(tasks)
    assert len(set(colours.values())) == len(tasks)
    for c in colours.values():
        assert not looks_like(c, IDLE_COLOUR), c
