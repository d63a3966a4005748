"""Replays: the same scenario and seed, run after run, must decide the same way.

``alliance bench replay SCENARIO --runs N [--hog]`` runs the scenario N times through the
command line (each a whole fleet of processes, no report drawn) and compares the decision
digests of the verdicts; with ``--hog`` every other run, the first included (3 of 5), has
a busy loop on every core, started before the run and stopped after it. ``alliance bench
lockstep`` measures what the lockstep barrier and the holds cost: the wall time of runs
with them against runs without (the lockstep of earlier versions), alternately.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from alliance_app.progress import count_bar
from alliance_net.launcher import die_with_parent

APP = (sys.executable, "-m", "alliance_app")


@contextlib.contextmanager
def cpu_hog(on: bool = True) -> Iterator[list[int]]:
    """A busy loop on every core while the block runs (ended by its pids after it, and by
    the kernel if this process dies first)."""
    procs = []
    if on:
        for _ in range(os.cpu_count() or 1):
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-c", "while True: pass"],
                    start_new_session=True,
                    preexec_fn=lambda: die_with_parent(signal.SIGKILL),
                )
            )
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:
            p.kill()
            p.wait(timeout=30)


def one_run(scenario: str, out: Path, *extra: str) -> tuple[int, float, dict[str, object]]:
    """Run a scenario once; (exit status, wall seconds, its verdict)."""
    t0 = time.monotonic()
    proc = subprocess.run(
        [*APP, "chaos", scenario, "--out", str(out), *extra],
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    wall = time.monotonic() - t0
    verdict_path = out / "verdict.json"
    verdict = json.loads(verdict_path.read_text()) if verdict_path.exists() else {}
    return proc.returncode, wall, verdict


def replay(
    scenario: str,
    runs: int,
    hog: bool,
    seed: int | None = None,
    echo: Callable[[str], None] = print,
    out: Path | None = None,
) -> list[str]:
    """The digests of ``runs`` runs (printing one line a run); the last line printed is
    ``replay digests: <distinct> distinct of <N> runs``."""
    extra = ["--no-report"] if seed is None else ["--no-report", "--seed", str(seed)]
    digests = []
    with (
        tempfile.TemporaryDirectory(prefix="replay-") as tmp,
        count_bar("replay", runs, echo) as (say, advance),
    ):
        root = out or Path(tmp)
        for i in range(runs):
            loaded = hog and i % 2 == 0
            with cpu_hog(loaded):
                code, wall, verdict = one_run(scenario, root / f"run-{i + 1}", *extra)
            digest = verdict.get("digest", {})
            sha = str(digest.get("sha256", "")) if isinstance(digest, dict) else ""
            digests.append(sha)
            state = "PASSED" if verdict.get("passed") else f"FAILED (exit {code})"
            advance()
            say(
                f"run {i + 1}: {'hog ' if loaded else '    '}{wall:6.1f} s wall, {state}, "
                f"seed {verdict.get('seed')}, digest {sha[:16]}"
            )
    echo(f"replay digests: {len(set(digests))} distinct of {runs} runs")
    return digests
