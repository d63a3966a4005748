"""Progress bars for long work, on a terminal only (logs and pipes get plain lines).

:func:`run_bar` shows a run's sim time against its duration and the mission's progress
measure (the ground-truth keys ending in ``progress``); :func:`count_bar` counts finished
runs of a battery. Both hand back an ``echo`` that prints above the bar, so the usual
status lines stay readable.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

Echo = Callable[[str], None]


def wanted(stream: Any = None) -> bool:
    stream = stream if stream is not None else sys.stdout
    return bool(getattr(stream, "isatty", lambda: False)())


def _bar(*middle: TextColumn) -> tuple[Progress, Echo]:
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

    def say(line: str) -> None:
        console.print(line, markup=False, highlight=False)

    return bar, say


@contextlib.contextmanager
def run_bar(
    label: str, echo: Echo, on: bool | None = None
) -> Iterator[tuple[Echo, Callable[[float, float, dict[str, float]], None] | None]]:
    """(echo, progress callback) for one run; without a terminal, (echo, None)."""
    if not (wanted() if on is None else on):
        yield echo, None
        return
    bar, say = _bar(
        TextColumn("sim {task.completed:6.1f} / {task.total:.0f} s"),
        TextColumn("{task.fields[measure]}"),
    )
    task = bar.add_task(label, total=1.0, measure="")

    def update(sim: float, duration: float, truth: dict[str, float]) -> None:
        measure = "  ".join(
            f"{k} {100 * v:.0f} %" for k, v in sorted(truth.items()) if k.endswith("progress")
        )
        bar.update(task, completed=min(sim, duration), total=duration, measure=measure)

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
