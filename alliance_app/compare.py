"""ALLIANCE against the alternatives: the same scenarios, seeds and faults under each
allocator, in lockstep, measured the same way.

``alliance compare SCENARIO... --allocators alliance,auction,central --seeds 1-5 [--hog]``
runs every scenario under every allocator and seed (each a whole fleet of processes,
through ``alliance chaos``), then measures each run from its record and verdict:

- **passed**: every expectation of the scenario held (and no agent crashed);
- **completion**: the sim time at which the mission was first complete (none: never);
- **takeover**: after the scenario's first fault that takes a robot off its task (kill,
  seize, replace, freeze, stop), the sim seconds until the task it was on (or was on
  last: a task done in turns may have been between turns) is active on another robot
  (none: never, or no such fault);
- **messages**: allocation messages per robot per sim second, everything an allocator
  sends: ALLIANCE's activity broadcasts, the auction's announcements, bids, awards,
  heartbeats and releases, the robots' states and the dispatcher's orders;
- **idle**: the share of the robots' ticks with no behavior set active.

It prints one table (a row per scenario and allocator: pass rate, medians of completion
and takeover, means of messages and idle), writes it as ``compare.csv`` beside one row a
run (``runs.csv``), draws ``compare.png``, and ends with the line
``compare: <runs> runs; alliance <a> passed, auction <b> passed, central <c> passed``.
"""

from __future__ import annotations

import csv
import json
import statistics
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from alliance_app.bench.replay import cpu_hog, one_run
from alliance_app.progress import count_bar
from alliance_net.core.allocation import ALLOCATORS
from alliance_net.messages import Activity, Allocation, MotivationTrace, WorldTruth
from alliance_net.record import Record

TAKES_OFF = ("kill", "seize", "replace", "freeze", "stop")
"""The faults after which a robot no longer works on its task."""


@dataclass
class RunMeasure:
    scenario: str
    allocator: str
    seed: int
    passed: bool
    completion: float | None
    takeover: float | None
    messages: float
    idle: float
    wall: float
    digest: str


def measure(directory: Path, scenario: str, allocator: str, seed: int, wall: float) -> RunMeasure:
    """One run's figures, from its record and verdict."""
    verdict = json.loads((directory / "verdict.json").read_text())
    record = Record(directory)
    completion = None
    end = 0.0
    for _e, m in record.messages(WorldTruth):
        assert isinstance(m, WorldTruth)
        end = max(end, m.sim_time)
        if m.complete and completion is None:
            completion = m.sim_time
    robots: set[str] = set()
    ticks = idle = 0
    for _e, m in record.messages(MotivationTrace):
        assert isinstance(m, MotivationTrace)
        robots.add(m.robot)
        ticks += 1
        idle += m.trace.active is None
    # ALLIANCE's traffic is its activity broadcasts; a baseline's, its Allocation messages
    # (its robots' activity then goes to the observers only, not to the teammates)
    kind = Activity if allocator == "alliance" else Allocation
    sent = sum(1 for _e, m in record.messages(kind) if isinstance(m, kind))
    messages = sent / max(1, len(robots)) / end if end > 0 else 0.0
    return RunMeasure(
        scenario=scenario,
        allocator=allocator,
        seed=seed,
        passed=bool(verdict.get("passed")),
        completion=completion,
        takeover=takeover(record, verdict.get("injections", [])),
        messages=messages,
        idle=idle / ticks if ticks else 0.0,
        wall=wall,
        digest=str(verdict.get("digest", {}).get("sha256", ""))[:16],
    )


def takeover(record: Record, injections: Sequence[dict[str, object]]) -> float | None:
    """Sim seconds from the first fault that takes a robot off its task to that task's
    activation on another robot (None: no such fault, or never taken over)."""
    first = next((i for i in injections if i.get("kind") in TAKES_OFF and i.get("robot")), None)
    if first is None:
        return None
    victim = str(first["robot"])
    at = float(str(first.get("took_effect", first["sim_time"])))
    spans = record.spans()
    on = [s for s in spans if s.robot == victim and s.start <= at + 1e-6]
    if not on:
        return None
    task = on[-1].task  # what it was doing, or did last (a task done in turns)
    # (a teammate already on the task when the fault came took it over at once)
    later = [
        max(0.0, s.start - at)
        for s in spans
        if s.task == task and s.robot != victim and s.end >= at
    ]
    return round(min(later), 3) if later else None


@dataclass
class Row:
    scenario: str
    allocator: str
    runs: int
    pass_rate: float
    completion: float | None
    takeover: float | None
    messages: float
    idle: float


def _median(values: list[float | None]) -> float | None:
    got = [v for v in values if v is not None]
    return statistics.median(got) if got else None


def summarize(measures: list[RunMeasure]) -> list[Row]:
    rows = []
    keys = dict.fromkeys((m.scenario, m.allocator) for m in measures)
    for scenario, allocator in keys:
        ms = [m for m in measures if (m.scenario, m.allocator) == (scenario, allocator)]
        rows.append(
            Row(
                scenario=scenario,
                allocator=allocator,
                runs=len(ms),
                pass_rate=sum(m.passed for m in ms) / len(ms),
                completion=_median([m.completion for m in ms]),
                takeover=_median([m.takeover for m in ms]),
                messages=statistics.fmean(m.messages for m in ms),
                idle=statistics.fmean(m.idle for m in ms),
            )
        )
    return rows


def _fmt(v: float | None, unit: str = "") -> str:
    return "-" if v is None else f"{v:.1f}{unit}"


def table(rows: list[Row]) -> list[str]:
    head = (
        f"{'scenario':22} {'allocator':9} {'runs':>4} {'passed':>6} {'completion':>10} "
        f"{'takeover':>8} {'msg/robot/s':>11} {'idle':>5}"
    )
    out = [head]
    for r in rows:
        out.append(
            f"{r.scenario:22} {r.allocator:9} {r.runs:4d} {r.pass_rate:6.0%} "
            f"{_fmt(r.completion, ' s'):>10} {_fmt(r.takeover, ' s'):>8} "
            f"{r.messages:11.2f} {r.idle:5.0%}"
        )
    return out


def draw(rows: list[Row], path: Path) -> Path:
    """Completion time, takeover latency and messages per scenario, a bar per allocator."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = list(dict.fromkeys(r.scenario for r in rows))
    allocators = list(dict.fromkeys(r.allocator for r in rows))
    colours = {"alliance": "#1f77b4", "auction": "#ff7f0e", "central": "#2ca02c"}
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.2))
    panels: tuple[tuple[str, Callable[[Row], float | None]], ...] = (
        ("pass rate (%)", lambda r: 100 * r.pass_rate),
        ("median completion (sim s)", lambda r: r.completion),
        ("median takeover after the first fault (sim s)", lambda r: r.takeover),
        ("allocation messages per robot per s", lambda r: r.messages),
    )
    width = 0.8 / max(1, len(allocators))
    for ax, (title, value) in zip(axes, panels, strict=True):
        for k, a in enumerate(allocators):
            xs: list[float] = []
            ys: list[float] = []
            for i, sc in enumerate(scenarios):
                r = next((r for r in rows if r.scenario == sc and r.allocator == a), None)
                v = value(r) if r is not None else None
                if v is not None:
                    xs.append(i + (k - (len(allocators) - 1) / 2) * width)
                    ys.append(v)
            ax.bar(xs, ys, width, label=a, color=colours.get(a))
        ax.set_title(title, fontsize=10)
        ax.set_xticks(range(len(scenarios)), scenarios, rotation=25, ha="right", fontsize=8)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, title="allocator", loc="lower center", ncol=len(allocators))
    fig.tight_layout(rect=(0.0, 0.1, 1.0, 1.0))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def parse_seeds(text: str) -> list[int]:
    """``1-5``, ``1,3,7`` or ``4``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(part)]
        except ValueError:
            raise ValueError(f"--seeds {text!r}: expected 1-5, 1,3,7 or 4") from None
    if not out:
        raise ValueError(f"--seeds {text!r}: no seeds")
    return out


def compare(
    scenarios: list[str],
    allocators: list[str],
    seeds: list[int],
    out: Path,
    hog: bool = False,
    echo: Callable[[str], None] = print,
) -> list[Row]:
    unknown = [a for a in allocators if a not in ALLOCATORS]
    if unknown:
        raise ValueError(f"--allocators: each one of {list(ALLOCATORS)}, not {unknown}")
    out.mkdir(parents=True, exist_ok=True)
    measures: list[RunMeasure] = []
    plan = [(s, a, seed) for s in scenarios for a in allocators for seed in seeds]
    with count_bar("compare", len(plan), echo) as (say, advance):
        for n, (scenario, allocator, seed) in enumerate(plan):
            run_dir = out / Path(scenario).stem / allocator / f"seed-{seed}"
            extra = ["--no-report", "--seed", str(seed), "--allocator", allocator]
            with cpu_hog(hog and n % 2 == 0):
                code, wall, verdict = one_run(scenario, run_dir, *extra)
            advance()
            if not verdict:
                say(f"{scenario} {allocator} seed {seed}: no verdict (exit {code}); see {run_dir}")
                continue
            m = measure(run_dir, Path(scenario).stem, allocator, seed, wall)
            measures.append(m)
            say(
                f"{m.scenario} {allocator} seed {seed}: {'passed' if m.passed else 'FAILED'}, "
                f"complete at {_fmt(m.completion, ' s')}, takeover {_fmt(m.takeover, ' s')}, "
                f"{m.messages:.2f} msg/robot/s, {wall:.0f} s wall"
            )
    rows = summarize(measures)
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(RunMeasure.__dataclass_fields__))
        w.writeheader()
        w.writerows(asdict(m) for m in measures)
    with open(out / "compare.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(Row.__dataclass_fields__))
        w.writeheader()
        w.writerows(asdict(r) for r in rows)
    for line in table(rows):
        echo(line)
    echo(f"table: {out / 'compare.csv'} (each run: {out / 'runs.csv'})")
    echo(f"figure: {draw(rows, out / 'compare.png')}")
    passed = {a: sum(m.passed for m in measures if m.allocator == a) for a in allocators}
    counts = ", ".join(f"{a} {passed[a]} passed" for a in allocators)
    echo(f"compare: {len(plan)} runs; {counts}")
    return rows
