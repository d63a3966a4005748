"""One colour per behavior set, the same in every figure, the animation, the live view and
the terminal.

A task gets a base colour from :data:`PALETTE`, in the order of the sorted task names; the
sets of one task get shades of it (the first the base itself, the next darker, then
lighter, and so on), so that a reader sees the task first and the set second. A palette
colour that looks like a robot's name (a robot called ``green`` or ``gold``) is skipped,
so that no robot is drawn in a colour another robot is named after; that robot's own name
colour (:func:`named_colour`) marks its label instead.

Everything here is pure: the same sets give the same colours in every process.
"""

from __future__ import annotations

import colorsys
from collections.abc import Iterable, Mapping, Sequence

PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#bcbd22",
    "#7f7f7f",
)
"""Task colours, in order (matplotlib's default cycle, grey moved last)."""
IDLE_COLOUR = "#9a9a9a"
"""A robot with no behavior set active."""
UNKNOWN_COLOUR = "#444444"
"""A set or task the run does not name."""

NAMED = {
    "red": "#d62728",
    "green": "#2ca02c",
    "blue": "#1f77b4",
    "yellow": "#e6c619",
    "gold": "#d4a017",
    "orange": "#ff7f0e",
    "purple": "#9467bd",
    "violet": "#8a5cd6",
    "pink": "#e377c2",
    "magenta": "#d62fbf",
    "cyan": "#17becf",
    "teal": "#1a9e96",
    "brown": "#8c564b",
    "grey": "#7f7f7f",
    "gray": "#7f7f7f",
    "black": "#222222",
    "white": "#f2f2f2",
    "silver": "#b5b5b5",
    "lime": "#7ccd3c",
    "olive": "#8f8f2a",
    "navy": "#23367a",
    "maroon": "#7a1f2b",
    "amber": "#f0a30a",
    "crimson": "#c7203f",
}
"""Colour words a robot may be named by, and the colour each is drawn in."""

_HUE_NEAR = 0.075
"""Two saturated colours whose hues are within this (of a turn) look like one colour."""


def named_colour(robot: str) -> str | None:
    """The colour a robot is named after (``green``, ``r-gold``, ``Red_2``), or None."""
    for word in robot.lower().replace("_", "-").split("-"):
        if word in NAMED:
            return NAMED[word]
    return None


def _hls(colour: str) -> tuple[float, float, float]:
    h = colour.lstrip("#")
    r, g, b = (int(h[i : i + 2], 16) / 255 for i in (0, 2, 4))
    return colorsys.rgb_to_hls(r, g, b)


def _hex(h: float, lightness: float, s: float) -> str:
    r, g, b = colorsys.hls_to_rgb(h, min(0.92, max(0.08, lightness)), s)
    return "#" + "".join(f"{round(v * 255):02x}" for v in (r, g, b))


def looks_like(a: str, b: str) -> bool:
    """Whether two colours would be read as the same named colour: near hues when both
    are saturated, near lightness when both are grey."""
    ha, la, sa = _hls(a)
    hb, lb, sb = _hls(b)
    if sa < 0.2 or sb < 0.2:
        return sa < 0.2 and sb < 0.2 and abs(la - lb) < 0.2
    d = abs(ha - hb)
    return min(d, 1 - d) < _HUE_NEAR


def task_colours(tasks: Iterable[str], robots: Iterable[str] = ()) -> dict[str, str]:
    """A base colour for each task (sorted by name), skipping palette colours that look
    like a robot's name or like the idle grey; when every palette colour is skipped, the
    palette cycles. More tasks than colours: the palette again, lighter each round."""
    names = [c for c in (named_colour(r) for r in robots) if c is not None]
    free = [p for p in PALETTE if not any(looks_like(p, n) for n in [*names, IDLE_COLOUR])] or list(
        PALETTE
    )
    n = len(free)
    return {t: shade(free[i % n], 2 * (i // n)) for i, t in enumerate(sorted(set(tasks)))}


def shade(colour: str, k: int) -> str:
    """The k-th shade of a colour: 0 the colour, then darker, lighter, darker still..."""
    if k == 0:
        return colour
    h, lightness, s = _hls(colour)
    step = (k + 1) // 2 * 0.14
    return _hex(h, lightness - step if k % 2 else lightness + step, s)


def set_colours(
    sets: Mapping[str, Sequence[tuple[str, str]]] | Iterable[tuple[str, str]],
    robots: Iterable[str] = (),
) -> dict[str, str]:
    """The colour of each behavior set, from (set, task) pairs, or from each robot's
    (set, task) pairs (a :class:`~alliance_app.scene.Scene`'s ``sets``): the sets of a
    task, sorted by name, get the shades of the task's colour."""
    pairs = [p for ps in sets.values() for p in ps] if isinstance(sets, Mapping) else list(sets)
    robot_names = list(robots) + (list(sets) if isinstance(sets, Mapping) else [])
    task_of = {name: task for name, task in pairs}
    base = task_colours(task_of.values(), robot_names)
    out: dict[str, str] = {}
    for task, colour in base.items():
        for k, name in enumerate(sorted(n for n, t in task_of.items() if t == task)):
            out[name] = shade(colour, k)
    return out
