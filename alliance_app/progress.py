"""Progress bars for long work, on a terminal only (logs and pipes get plain lines).

:func:`run_bar` shows a run's sim time against its duration and the mission's progress
measure (the ground-truth keys ending in ``progress``); :func:`count_bar` counts finished
runs of a battery. Both hand back an ``echo`` that prints above the bar (through the bar's
own console, so that a line never lands inside the bar), so the usual status lines stay
readable; :func:`run_bar`'s colours each behavior set and each robot named after a colour
in what it prints (:mod:`alliance_app.colours`).
"""

from __future__ import annotations

import contextlib
import math
import re
import sys
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.text import Text

Echo = Callable[[str], None]

WORD_STYLES = {"CRASHED": "bold red", "cut off": "bold yellow", "gone": "dim", "idle": "dim"}
"""How what the status line says of a robot that is not working is printed (after the
robot's name and a colon)."""


def wanted(stream: Any = None) -> bool:
    stream = stream if stream is not None else sys.stdout
    return bool(getattr(stream, "isatty", lambda: False)())


def colourer(colours: Mapping[str, str]) -> Callable[[str], Text]:
    """A line as rich text, each of the names of ``colours`` (behavior sets, robots) in its
    colour wherever it stands as a whole name, and the words of :data:`WORD_STYLES`."""
    styles = {name: c for name, c in colours.items() if name}
    names = sorted(styles, key=len, reverse=True)  # a longer name first: "a-far" before "a"
    either = "|".join(map(re.escape, names)) or "(?!)"
    pattern = re.compile(r"(?<![\w.-])(" + either + r")(?![\w-])")
    said = re.compile(r"(?<=: )(" + "|".join(map(re.escape, WORD_STYLES)) + r")(?= \||$)")

    def paint(line: str) -> Text:
        text = Text(line)
        for m in pattern.finditer(line):
            text.stylize(styles[m.group(1)], m.start(), m.end())
        for m in said.finditer(line):
            text.stylize(WORD_STYLES[m.group(1)], m.start(), m.end())
        return text

    return paint


def _bar(*middle: TextColumn, colours: Mapping[str, str] | None = None) -> tuple[Progress, Echo]:
    """A transient bar (label, bar, ``middle``, time elapsed) and an echo printing above it."""
    console = Console()
    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        *middle,
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )
    paint = colourer(colours) if colours is not None else Text

    def say(line: str) -> None:
        console.print(paint(line), highlight=False)

    return bar, say


def run_fraction(
    sim: float, duration: float, truth: Mapping[str, float], ends_on_complete: bool
) -> float:
    """How far a run is, from 0 to 1 (never more): its sim time against its duration, and
    for a run that ends when the mission completes, the mission's progress too (the least
    of its ``progress`` keys), whichever is further."""
    parts = [sim / duration] if math.isfinite(duration) and duration > 0 else [0.0]
    measures = [v for k, v in truth.items() if k.endswith("progress") and math.isfinite(v)]
    if ends_on_complete and measures:
        parts.append(min(measures))
    return min(1.0, max(0.0, *parts))


def sim_text(sim: float, duration: float, ends_on_complete: bool) -> str:
    """``sim 20.0 / 120 s``; ``sim 20.0 s, at most 900`` for a run that ends when the
    mission completes; ``sim 20.0 s`` for a run with no end."""
    if not math.isfinite(duration):
        return f"sim {sim:6.1f} s"
    if ends_on_complete:
        return f"sim {sim:6.1f} s, at most {duration:.0f}"
    return f"sim {sim:6.1f} / {duration:.0f} s"


def measure_text(truth: Mapping[str, float]) -> str:
    """The mission's progress keys as percentages, each between 0 and 100 %."""
    return "  ".join(
        f"{k} {100 * min(1.0, max(0.0, v)):.0f} %"
        for k, v in sorted(truth.items())
        if k.endswith("progress") and math.isfinite(v)
    )


@contextlib.contextmanager
def run_bar(
    label: str,
    echo: Echo,
    on: bool | None = None,
    *,
    duration: float = math.inf,
    ends_on_complete: bool = False,
    colours: Mapping[str, str] | None = None,
) -> Iterator[tuple[Echo, Callable[[float, float, dict[str, float]], None] | None]]:
    """(echo, progress callback) for one run of at most ``duration`` sim seconds, which
    ends early when the mission completes if ``ends_on_complete``; without a terminal,
    (echo, None). The bar never goes past full: it fills with sim time and, for a run that
    ends on completion, with the mission's progress (:func:`run_fraction`); ``colours``:
    names (sets, robots) to print in colour."""
    if not (wanted() if on is None else on):
        yield echo, None
        return
    bar, say = _bar(
        TextColumn("{task.fields[sim]}"),
        TextColumn("{task.fields[measure]}"),
        colours=colours,
    )
    task = bar.add_task(label, total=1.0, sim=sim_text(0.0, duration, ends_on_complete), measure="")

    def update(sim: float, duration: float, truth: dict[str, float]) -> None:
        bar.update(
            task,
            completed=run_fraction(sim, duration, truth, ends_on_complete),
            sim=sim_text(sim, duration, ends_on_complete),
            measure=measure_text(truth),
        )

    with bar:
        yield say, update


@contextlib.contextmanager
def count_bar(label: str, total: int, echo: Echo) -> Iterator[tuple[Echo, Callable[[], None]]]:
    """(echo, advance) for a battery of ``total`` runs; a no-op bar without a terminal."""
    if not wanted():
        yield echo, lambda: None
        return
    bar, say = _bar(TextColumn("{task.completed:.0f} of {task.total:.0f} runs"))
    task = bar.add_task(label, total=total)
    with bar:
        yield say, lambda: bar.advance(task)
