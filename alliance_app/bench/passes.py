"""Pass counts: each scenario over many seeds, optionally under a CPU hog.

``alliance bench passes [SCENARIO ...] --seeds 101-120 [--hog]`` runs every named scenario
(by default every shipped one) once per seed through the command line, each run a whole
fleet of processes, and counts the runs that pass. With ``--hog`` a busy loop runs on every
core for the whole battery. One line is printed a run, then one line a scenario,
``<scenario>: <passed> of <runs> passed``, and last ``passes: <passed> of <runs> runs``.
Runs draw no report; with ``--out``, where the runs are kept, a run that fails has its
report drawn after it (``alliance report``), to look at.
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from alliance_app.bench.replay import APP, cpu_hog, one_run
from alliance_app.progress import count_bar


def parse_seeds(text: str) -> list[int]:
    """``"101-120"``, ``"5,31,41"`` or a mix of both, in the order given."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            if sep:
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                seeds.extend(range(a, b + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(
                f"--seeds: {part!r} is not a seed or a range of seeds (e.g. 101-120 or 5,31)"
            ) from None
    if not seeds:
        raise ValueError("--seeds: no seed given (e.g. 101-120 or 5,31)")
    return seeds


@dataclass
class Tally:
    scenario: str
    passed: list[int] = field(default_factory=list)
    failed: list[tuple[int, int]] = field(default_factory=list)  # (seed, exit status)
    walls: list[float] = field(default_factory=list)

    @property
    def runs(self) -> int:
        return len(self.passed) + len(self.failed)


def _completed(verdict: dict[str, object]) -> str:
    """``, complete at sim N s`` from the verdict's completion expectation, if it has one."""
    expectations = verdict.get("expectations")
    for e in expectations if isinstance(expectations, list) else []:
        evidence = e.get("evidence", {}) if isinstance(e, dict) else {}
        done = evidence.get("completed_at") if isinstance(evidence, dict) else None
        if isinstance(done, int | float):
            return f", complete at sim {done:.1f} s"
    return ""


def passes(
    scenarios: Sequence[str],
    seeds: Sequence[int],
    hog: bool,
    echo: Callable[[str], None] = print,
    out: Path | None = None,
) -> list[Tally]:
    """Run every scenario at every seed; the tallies, in the order of ``scenarios``."""
    tallies = [Tally(s) for s in scenarios]
    with (
        tempfile.TemporaryDirectory(prefix="passes-") as tmp,
        cpu_hog(hog),
        count_bar("passes", len(seeds) * len(tallies), echo) as (say, advance),
    ):
        root = out or Path(tmp)
        for seed in seeds:
            for tally in tallies:
                run_dir = root / f"{Path(tally.scenario).stem}-{seed}"
                code, wall, verdict = one_run(
                    tally.scenario, run_dir, "--seed", str(seed), "--no-report"
                )
                tally.walls.append(wall)
                ok = code == 0 and bool(verdict.get("passed"))
                if ok:
                    tally.passed.append(seed)
                else:
                    tally.failed.append((seed, code))
                state = "PASSED" if ok else f"FAILED (exit {code})"
                if not ok and out is not None and (run_dir / "record.bin").exists():
                    drawn = subprocess.run(
                        [*APP, "report", str(run_dir)], capture_output=True, check=False
                    )
                    if drawn.returncode == 0:
                        state += f", report {run_dir / 'report.html'}"
                advance()
                say(
                    f"{Path(tally.scenario).stem:18s} seed {seed:<6d} {wall:6.1f} s wall  {state}"
                    f"{_completed(verdict)}"
                )
    for tally in tallies:
        tail = ""
        if tally.failed:
            tail = " (failed at seed " + ", ".join(str(s) for s, _ in tally.failed) + ")"
        echo(f"{Path(tally.scenario).stem}: {len(tally.passed)} of {tally.runs} passed{tail}")
    total = sum(t.runs for t in tallies)
    good = sum(len(t.passed) for t in tallies)
    echo(f"passes: {good} of {total} runs{' under a CPU hog on every core' if hog else ''}")
    return tallies
