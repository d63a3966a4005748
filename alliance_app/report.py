"""Figures of a run in the style of the papers, drawn from its record.

- ``arena.png`` and ``arena.gif``: the arena from above (:mod:`alliance_app.arena`);
- ``activity.png``: per robot, the behavior set active over time (one row per behavior
  set; sim time on the horizontal), with the faults marked;
- ``motivation-<robot>.png``: the motivation of each behavior set over time, drawn up to
  a little above the threshold θ (dashed) as the papers draw it, each set's active
  intervals shaded, impatience resets and acquiescence marked;
- ``progress.png``: the ground truth (the objectives' measures, with their units and
  targets) over time;
- ``objects.png``: where the objects that moved were;
- ``report.html``: the verdict (each expectation as a sentence with its figures), the
  fault log, the figures and the summary on one page that opens in a browser without a
  server.

Every figure of a run colours a behavior set alike (:attr:`Scene.set_colours`, from
:mod:`alliance_app.colours`), names it alike (its abbreviation, with a key), runs its time
axis from 0 to the run's end, and numbers the faults with a key in words
(:mod:`alliance_app.report_style`).
"""

from __future__ import annotations

import html
import itertools
import json
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import msgspec

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from alliance_app import arena
from alliance_app.report_style import (
    ABSENT_COLOUR,
    FAULT_COLOUR,
    Style,
    colours_in,
    label_colour,
    tag,
)
from alliance_app.scene import faults_of, load_scene
from alliance_net.messages import BusStats, Clock, MotivationTrace, WorldTruth
from alliance_net.record import Record
from alliance_net.worlds.spec import WorldSpec
from chaos.say import facts, number, sentence

DPI = 110
TIME_LABEL = "sim time (s)"
LARGE_TEAM = 12
"""Above this many robots the activity figure gives each robot one row (its active set's
colour), and motivation figures are drawn for this many robots only: those a fault hit,
then those that finished a task, then the rest by name."""
ABSENT_GAP = 1.5
"""Sim seconds without a decision after which a robot's agent counts as not running."""
OBJECT_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d")
"""Objects and objectives (not behavior sets: another palette)."""


# -- faults and absences, on every time axis --------------------------------------------------


def mark_faults(ax: Any, style: Style, numbers: bool = True) -> None:
    """A dotted line at each fault; with ``numbers``, its number just above the axes
    (raised a row when it would touch the one before), the key in :func:`fault_key`."""
    last_x, level = -1.0, 0
    span = style.end or 1.0
    for n, f in enumerate(style.faults, 1):
        t = float(f.get("sim_time", 0.0))
        ax.axvline(t, color=FAULT_COLOUR, linestyle=":", linewidth=1.1, zorder=1.5)
        if not numbers:
            continue
        x = t / span
        # raised a row when touching the one before, at most three rows (a storm of faults
        # has its numbers in the fault table, not in the figure's key)
        level = (level + 1) % 3 if x - last_x < 0.025 else 0
        last_x = x
        ax.annotate(
            str(n),
            xy=(t, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(0, 3 + 12 * level),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=7,
            color=FAULT_COLOUR,
            bbox={"boxstyle": "circle,pad=0.15", "fc": "white", "ec": FAULT_COLOUR, "lw": 0.7},
            annotation_clip=False,
        )


KEYED_FAULTS = 12
"""At most this many faults are said in a figure's key; more are numbered as in the page's
table of faults."""


def key_height(style: Style) -> float:
    """Inches a figure's fault key takes."""
    n = len(style.faults)
    if not n:
        return 0.0
    return 0.35 + (0.17 * -(-n // 3) if n <= KEYED_FAULTS else 0.2)


def fault_key(fig: Figure, style: Style) -> None:
    """The faults in words, numbered as :func:`mark_faults` numbers them, under the figure."""
    if not style.faults:
        return
    if len(style.faults) > KEYED_FAULTS:
        said = (
            f"{len(style.faults)} faults (dotted lines), numbered as in the report's table of "
            "faults"
        )
        blank = Line2D([], [], linestyle="")
        fig.legend([blank], [said], loc="outside lower center", fontsize=7, frameon=False)
        return
    handles = [
        Line2D(
            [],
            [],
            color=FAULT_COLOUR,
            linestyle="",
            marker=f"${n}$",
            markersize=7,
            label=f"{float(f.get('sim_time', 0.0)):.1f} s: {style.fault_words(f)}",
        )
        for n, f in enumerate(style.faults, 1)
    ]
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=min(3, len(handles)),
        fontsize=7,
        title="faults (dotted lines)",
        title_fontsize=7,
        frameon=False,
    )


def absences(ms: Sequence[MotivationTrace], end: float) -> list[tuple[float, float]]:
    """(start, end) of each stretch of the run in which a robot's agent made no decision:
    before its first, between two more than :data:`ABSENT_GAP` apart, after its last."""
    times = [m.trace.now for m in ms]
    if not times:
        return [(0.0, end)]
    out = [(0.0, times[0])] if times[0] > ABSENT_GAP else []
    out += [(a, b) for a, b in itertools.pairwise(times) if b - a > ABSENT_GAP]
    if end - times[-1] > ABSENT_GAP:
        out.append((times[-1], end))
    return out


ABSENT_LOOK: dict[str, Any] = {
    "facecolor": ABSENT_COLOUR,
    "edgecolor": "#c4c4c4",
    "hatch": "//",
    "linewidth": 0,
}


def _shade_absent(ax: Any, gaps: list[tuple[float, float]]) -> None:
    for a, b in gaps:
        ax.axvspan(a, b, zorder=0, **ABSENT_LOOK)


ABSENT_HANDLE = Patch(label="agent not running", **ABSENT_LOOK)


# -- the figures --------------------------------------------------------------------------


def _worth_showing(
    robots: list[str], traces: dict[str, list[MotivationTrace]], faults: Sequence[Any]
) -> list[str]:
    hit = {str(f.get("robot", "")) for f in faults}
    finished = {
        r
        for r in robots
        if any(
            m.trace.end_reason is not None and m.trace.end_reason.value == "done" for m in traces[r]
        )
    }
    return sorted(robots, key=lambda r: (r not in hit, r not in finished, r))[:LARGE_TEAM]


def activity_figure(traces: Mapping[str, list[MotivationTrace]], style: Style) -> Figure | None:
    """Which behavior set each robot had active, over time; a key of the sets' colours
    and abbreviations on the right, the faults' under the figure."""
    robots = sorted(traces)
    if not robots:
        return None
    large = len(robots) > LARGE_TEAM
    rows = 1 if large else max(len(traces[r][0].trace.sets) for r in robots)
    per_robot = 0.35 if large else 0.55 * rows
    fig, axes = plt.subplots(
        len(robots),
        1,
        figsize=(11, 1.6 + per_robot * len(robots) + key_height(style)),
        sharex=True,
        squeeze=False,
        layout="constrained",
    )
    shown: list[str] = []
    absent = False
    for ax, robot in zip(axes[:, 0], robots, strict=True):
        sets = [bs.name for bs in traces[robot][0].trace.sets]
        spans = _active_spans(traces[robot])
        gaps = absences(traces[robot], style.end)
        absent = absent or bool(gaps)
        _shade_absent(ax, gaps)
        for i, name in enumerate(sets):
            row = 0 if large else i
            bars = ax.broken_barh(
                spans.get(name, []), (row - 0.35, 0.7), color=style.colour(name), zorder=2
            )
            tag(bars, name)
            if name not in shown:
                shown.append(name)
        if large:
            ax.set_yticks([])
            ax.set_ylim(-0.6, 0.6)
        else:
            ax.set_yticks(range(len(sets)), [style.short(s) for s in sets], fontsize=8)
            ax.set_ylim(-0.6, len(sets) - 0.4)
        ax.set_ylabel(
            robot, rotation=0, ha="right", va="center", color=label_colour(robot), weight="bold"
        )
        mark_faults(ax, style, numbers=robot == robots[0])
        ax.grid(axis="x", alpha=0.3)
    axes[-1, 0].set_xlim(0, style.end)
    axes[-1, 0].set_xlabel(TIME_LABEL)
    handles: list[Any] = [tag(Patch(color=style.colour(s), label=style.long(s)), s) for s in shown]
    if absent:
        handles.append(ABSENT_HANDLE)
    fig.legend(
        handles=handles,
        loc="outside right upper",
        fontsize=8,
        title="behavior sets",
        title_fontsize=8,
    )
    fault_key(fig, style)
    fig.suptitle("active behavior set per robot")
    return fig


def motivation_figure(robot: str, ms: list[MotivationTrace], style: Style) -> Figure:
    """The motivation of each of a robot's behavior sets, up to a little above θ."""
    names = [s.name for s in ms[0].trace.sets]
    theta = ms[0].trace.theta
    top = theta * 1.15  # the papers plot up to the threshold
    fig, ax = plt.subplots(figsize=(11, 3.8 + key_height(style)), layout="constrained")
    times = [m.trace.now for m in ms]
    spans = _active_spans(ms)
    gaps = absences(ms, style.end)
    _shade_absent(ax, gaps)
    handles: list[Any] = []
    for name in names:
        colour = style.colour(name)
        ys = [min(top, next(s.motivation for s in m.trace.sets if s.name == name)) for m in ms]
        (line,) = ax.plot(times, ys, label=style.long(name), color=colour, linewidth=1)
        handles.append(tag(line, name))
        for start, length in spans.get(name, []):
            span = ax.axvspan(start, start + length, color=colour, alpha=0.12, linewidth=0)
            tag(span, name)
        resets = [m.trace.now for m in ms for s in m.trace.sets if s.name == name and s.reset_by]
        if resets:
            dots = ax.scatter(resets, [top * 0.03] * len(resets), marker="v", color=colour, s=30)
            tag(dots, name)
    quits = [
        m.trace.now
        for m in ms
        if m.trace.end_reason is not None
        and m.trace.end_reason.value.startswith(("acquiesce", "tie"))
    ]
    for q in quits:
        ax.axvline(q, color="#777777", linestyle="-.", linewidth=1.0)
    ax.axhline(theta, color="black", linestyle="--", linewidth=1)
    handles.append(Line2D([], [], color="black", linestyle="--", label="θ (threshold)"))
    handles.append(Patch(color="#999999", alpha=0.3, label="shaded: while the set is active"))
    if any(s.reset_by for m in ms for s in m.trace.sets):
        handles.append(
            Line2D([], [], color="#555555", marker="v", linestyle="", label="impatience reset")
        )
    if quits:
        handles.append(Line2D([], [], color="#777777", linestyle="-.", label="gives up"))
    if gaps:
        handles.append(ABSENT_HANDLE)
    ax.set_ylim(0, top)
    ax.set_xlim(0, style.end)
    mark_faults(ax, style)
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("motivation")
    ax.set_title(f"{robot}: the motivation of each behavior set, up to θ", pad=16)
    fig.legend(handles=handles, loc="outside right upper", fontsize=8)
    fault_key(fig, style)
    return fig


def _unit_of(world: WorldSpec | None) -> Any:
    kinds = {o.name: o for o in world.objectives} if world is not None else {}

    def unit(key: str) -> str:
        name, _, k = key.rpartition(".")
        ob = kinds.get(name)
        if ob is None:
            return "%" if k == "progress" else ""
        return str(ob.units.get(k, ""))

    return unit


def _axis_label(key: str, unit: str) -> str:
    name, _, k = key.rpartition(".")
    what = f"{name}: {k.replace('_', ' ')}"
    return f"{what} ({unit})" if unit else what


def progress_figure(
    truths: list[WorldTruth], world: WorldSpec | None, style: Style
) -> Figure | None:
    """The objectives over time: every one's progress (%) on one axis, then the measures
    behind them (displacement, heading error, distance, delivered), each with its unit
    and, where the world gives it, its target; the completion marked."""
    if not truths:
        return None
    have = {k for t in truths for k in t.progress}
    unit = _unit_of(world)
    progress = [k for k in sorted(have) if k.endswith(".progress")]
    measures = [
        k
        for k in sorted(have)
        if k.rpartition(".")[2] in ("displacement", "heading_error", "distance", "delivered")
    ]
    if not progress and not measures:
        return None
    targets = _targets(world)
    panels = ([progress] if progress else []) + [[k] for k in measures]
    fig, axes = plt.subplots(
        len(panels),
        1,
        figsize=(11, 1.8 * len(panels) + 1.0 + key_height(style)),
        sharex=True,
        squeeze=False,
        layout="constrained",
    )
    ts = [t.sim_time for t in truths]
    done = next((t.sim_time for t in truths if t.complete), None)
    for n, (ax, keys) in enumerate(zip(axes[:, 0], panels, strict=True)):
        for i, key in enumerate(keys):
            u = unit(key)
            scale = 100.0 if u == "%" else 1.0
            ys = [scale * t.progress.get(key, float("nan")) for t in truths]
            colour = OBJECT_COLOURS[i % len(OBJECT_COLOURS)] if len(keys) > 1 else "#1f1f1f"
            label = key.rpartition(".")[0] if keys is progress else None
            ax.plot(ts, ys, color=colour, label=label, linewidth=1.3)
        if keys is progress:
            whose = f"{keys[0].rpartition('.')[0]}: " if len(keys) == 1 else ""
            ax.set_ylabel(f"{whose}progress (%)", fontsize=8)
            ax.set_ylim(-3, 105)
            ax.axhline(100, color="#3f7f30", linestyle="--", linewidth=0.9)
            if len(keys) > 1:
                ax.legend(
                    loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, title="objective"
                )
        else:
            key = keys[0]
            ax.set_ylabel(_axis_label(key, unit(key)), fontsize=8)
            for lo, hi, what in targets.get(key, []):
                for y in (lo, hi):
                    if y is not None:
                        ax.axhline(y, color="#3f7f30", linestyle="--", linewidth=0.9)
                ax.text(
                    1.0,
                    hi if hi is not None else lo,
                    f" {what}",
                    transform=ax.get_yaxis_transform(),
                    fontsize=7,
                    color="#3f7f30",
                    va="center",
                )
        if done is not None:
            ax.axvline(done, color="#3f7f30", linewidth=1.2)
        mark_faults(ax, style, numbers=n == 0)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlim(0, style.end)
    axes[-1, 0].set_xlabel(TIME_LABEL)
    said = f"complete at {done:.1f} s (solid green line)" if done is not None else "not complete"
    fig.suptitle(f"the mission's ground truth: {said}; dashed green: the objective's target")
    fault_key(fig, style)
    return fig


def _targets(world: WorldSpec | None) -> dict[str, list[tuple[float | None, float | None, str]]]:
    """Key → (low, high, words) of each bound an objective of the world puts on it."""
    out: dict[str, list[tuple[float | None, float | None, str]]] = {}
    for ob in world.objectives if world is not None else []:
        kind = getattr(ob, "kind", "")
        if kind == "displace":
            out[f"{ob.name}.displacement"] = [(None, ob.distance, f"goal {ob.distance:g} m")]
            if ob.max_heading_error < 180:
                bound = ob.max_heading_error
                out[f"{ob.name}.heading_error"] = [(-bound, bound, f"within ±{bound:g}°")]
        elif kind == "travel":
            out[f"{ob.name}.distance"] = [(None, ob.distance, f"goal {ob.distance:g} m")]
    return out


def objects_figure(scene: Any, style: Style) -> Figure | None:
    """x and y over time of every object (not robot) that moved 20 cm or more, at most 12
    of them; None when none did. The key stands beside the axes."""
    robots = {r.id for r in scene.world.robots} if scene.world is not None else set()
    tracks: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    for t, frame in zip(scene.times, scene.frames, strict=False):
        for name, b in frame.items():
            if name not in robots:
                tracks[name].append((t, b.x, b.y))
    moved = [
        n
        for n, pts in tracks.items()
        if max(abs(p[1] - pts[0][1]) + abs(p[2] - pts[0][2]) for p in pts) >= 0.2
    ]
    moved = sorted(moved)[:12]
    if not moved:
        return None
    fig, axes = plt.subplots(
        2, 1, figsize=(11, 5.4 + key_height(style)), sharex=True, layout="constrained"
    )
    for i, name in enumerate(moved):
        pts = tracks[name]
        colour = OBJECT_COLOURS[i % len(OBJECT_COLOURS)]
        style_ = "-" if i < len(OBJECT_COLOURS) else "--"
        for ax, k in zip(axes, (1, 2), strict=True):
            ax.plot([p[0] for p in pts], [p[k] for p in pts], label=name, color=colour, ls=style_)
    for n, (ax, label) in enumerate(zip(axes, ("x (m)", "y (m)"), strict=True)):
        ax.set_ylabel(label)
        mark_faults(ax, style, numbers=n == 0)
        ax.grid(alpha=0.3)
    axes[0].set_xlim(0, style.end)
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="outside right upper",
        fontsize=7,
        title="object",
        title_fontsize=7,
    )
    fig.suptitle("objects that moved: position over time")
    axes[-1].set_xlabel(TIME_LABEL)
    fault_key(fig, style)
    return fig


# -- the page -------------------------------------------------------------------------------


@dataclass
class Drawn:
    """What :func:`draw_report` made: the page, and each figure's colours by behavior set
    (read back from the figure's artists; the animation's, as it drew them)."""

    page: Path
    colours: dict[str, dict[str, set[str]]] = field(default_factory=dict)
    time_axes: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    """Each figure's sim-time axes (their limits, seconds)."""
    style: Style | None = None


def draw(directory: str | Path) -> Path:
    """Draw every figure of the run in ``directory``; returns the HTML page's path."""
    return draw_report(directory).page


def draw_report(directory: str | Path) -> Drawn:
    """Draw every figure of the run in ``directory`` and its HTML page."""
    d = Path(directory)
    rec = Record(d)
    faults = faults_of(d)
    traces: dict[str, list[MotivationTrace]] = defaultdict(list)
    truths: list[WorldTruth] = []
    stats: dict[tuple[str, str], BusStats] = {}  # each member's last counters
    for _e, m in rec.messages(MotivationTrace, WorldTruth, BusStats):
        if isinstance(m, MotivationTrace):
            traces[m.robot].append(m)
        elif isinstance(m, WorldTruth):
            truths.append(m)
        elif isinstance(m, BusStats):
            stats[(m.role, m.id)] = m
    scene = load_scene(d)
    ends = [
        scene.end,
        *(ms[-1].trace.now for ms in traces.values() if ms),
        *(t.sim_time for t in truths[-1:]),
        *(float(f.get("sim_time", 0.0)) for f in faults),
    ]
    style = Style(scene.set_colours, _labels(d), max(ends) or 1.0, faults)
    drawn = Drawn(d / "report.html", style=style)
    figures: list[tuple[str, str]] = []

    def save(fig: Figure | None, name: str, caption: str) -> None:
        if fig is None:
            return
        drawn.colours[name] = colours_in(fig)
        drawn.time_axes[name] = [
            (float(a), float(b))
            for ax in fig.axes
            if ax.get_xlabel() == TIME_LABEL
            for a, b in [ax.get_xlim()]
        ]
        fig.savefig(d / name, dpi=DPI)
        plt.close(fig)
        figures.append((name, caption))

    key = " (the key names the sets the figures abbreviate)" if style.abbreviates else ""
    save(
        arena.snapshots(scene, style),
        "arena.png",
        "The arena from above at the start, at faults and takeovers, and at the end; each "
        "robot's trail and body in the colour of the behavior set it had active there" + key,
    )
    used = arena.animation(scene, d / "arena.gif", style)
    if used is not None:
        drawn.colours["arena.gif"] = {s: {c} for s, c in used.items()}
        figures.append(("arena.gif", "The whole run from above (animated)."))
    robots = sorted(traces)
    save(
        activity_figure(traces, style),
        "activity.png",
        "Active behavior set per robot over time; numbered dotted lines: the faults" + key + ".",
    )
    for robot in robots if len(robots) <= LARGE_TEAM else _worth_showing(robots, traces, faults):
        save(
            motivation_figure(robot, traces[robot], style),
            f"motivation-{robot}.png",
            f"Motivation of each behavior set of {robot}; θ dashed.",
        )
    save(
        progress_figure(truths, scene.world, style),
        "progress.png",
        "Ground truth of the mission's progress, with the objectives' targets.",
    )
    save(
        objects_figure(scene, style),
        "objects.png",
        "Where the objects that moved were (x and y over time): what the robots carried or "
        "shoved on their way.",
    )
    done = next((t.sim_time for t in truths if t.complete), None)
    mission = _mission_sentence(truths, done, scene.world)
    drawn.page.write_text(
        _html(d, figures, faults, stats, foreign_control(rec), style, mission, scene.world)
    )
    return drawn


def _mission_sentence(truths: list[WorldTruth], done: float | None, world: WorldSpec | None) -> str:
    """Whether the mission was complete, and how far each objective got."""
    if not truths:
        return "The record holds no ground truth of the mission."
    last = truths[-1]
    unit = _unit_of(world)
    parts = []
    for key in sorted(k for k in last.progress if k.endswith(".progress")):
        name = key.rpartition(".")[0]
        said = f"{name} {number(last.progress[key], '%')}"
        disp = last.progress.get(f"{name}.displacement")
        ob = next((o for o in world.objectives if o.name == name), None) if world else None
        if disp is not None and ob is not None and getattr(ob, "kind", "") == "displace":
            said += f" ({number(disp, unit(name + '.displacement'))} of {ob.distance:g} m)"
        delivered, total = (
            last.progress.get(f"{name}.delivered"),
            last.progress.get(f"{name}.total"),
        )
        if delivered is not None and total is not None:
            said += f" ({delivered:.0f} of {total:.0f} delivered)"
        parts.append(said)
    where = f": {'; '.join(parts)}" if parts else ""
    if done is not None:
        return f"The mission was complete at {done:.1f} s{where}."
    return f"The mission was not complete when the run ended at {last.sim_time:.1f} s{where}."


def _labels(d: Path) -> dict[str, str]:
    """The names the figures give behavior sets: the mission package's ``labels`` (the
    paper's abbreviations); a set it does not name goes by its own name."""
    from alliance_net.missions import package_of

    try:
        pkg = package_of(_mission_of(d))
    except (OSError, ValueError):
        return {}
    return dict(pkg.labels) if pkg is not None else {}


def _mission_of(d: Path) -> str:
    meta = d / "fleet.json"
    try:
        data = json.loads(meta.read_text()) if meta.exists() else {}
    except (OSError, ValueError):
        return ""
    return str(data.get("mission", ""))


def _active_spans(ms: list[MotivationTrace]) -> dict[str, list[tuple[float, float]]]:
    """(start, length) of each interval during which each behavior set was active."""
    spans: dict[str, list[tuple[float, float]]] = defaultdict(list)
    start: tuple[str, float] | None = None
    for m in ms:
        t = m.trace
        if start is not None and t.active != start[0]:
            spans[start[0]].append((start[1], t.now - start[1]))
            start = None
        if start is None and t.active is not None:
            start = (t.active, t.now)
    if start is not None and ms:
        spans[start[0]].append((start[1], ms[-1].trace.now - start[1]))
    return spans


def _figure(v: Any) -> str:
    """A value, as a person reads it: floats rounded, long lists cut."""
    if isinstance(v, bool) or v is None:
        return {True: "yes", False: "no", None: "none"}[v]
    if isinstance(v, float):
        return f"{v:.2f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.3g}"
    if isinstance(v, list | tuple):
        shown = ", ".join(_figure(x) for x in v[:8])
        return f"[{shown}{', …' if len(v) > 8 else ''}]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_figure(x)}" for k, x in v.items()) + "}"
    return str(v)


def _check_of(scenario: str, mission: str) -> dict[str, str]:
    """Expectation title → its predicate's function, from the scenario (for a verdict
    written before verdicts named it)."""
    from alliance_net.mission import load_mission_file
    from chaos.scenario import Predicate, load_scenario

    try:
        sc = load_scenario(scenario, load_mission_file(mission) if mission else None)
    except Exception:  # a scenario no longer shipped: the evidence fact by fact
        return {}
    return {e.title: e.function for e in sc.expect if isinstance(e, Predicate)}


def _expectation_html(e: dict[str, Any], mission: str, unit: Any, checks: Mapping[str, str]) -> str:
    c = "pass" if e["passed"] else "fail"
    word = "pass" if e["passed"] else "FAIL"
    function = str(e.get("check") or checks.get(e["name"], ""))
    said = sentence(e, mission, unit, function)
    out = [
        f"<li class='{c}'><b>{word}</b>: {html.escape(e['name'])}. "
        f"<span class='said'>{html.escape(said)}</span>"
    ]
    rows = facts(e.get("evidence") or {})
    if rows:
        out.append("<details><summary>figures</summary><table>")
        for what, value, records in rows:
            out.append(f"<tr><th>{html.escape(what)}</th><td>{html.escape(value)}")
            if records:
                out.append(_records_html(records))
            out.append("</td></tr>")
        out.append("</table></details>")
    out.append("</li>")
    return "".join(out)


def _records_html(records: list[dict[str, Any]]) -> str:
    cols = list(dict.fromkeys(k for r in records for k in r))
    head = "".join(f"<th>{html.escape(str(k))}</th>" for k in cols)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_figure(r.get(k)))}</td>" for k in cols) + "</tr>"
        for r in records
    )
    return f"<table class='rows'><tr>{head}</tr>{body}</table>"


def _counters(stats: dict[tuple[str, str], BusStats]) -> list[tuple[str, int, int, int, int]]:
    """(member, received, malformed, lost to faults, refused) from the members' last bus
    stats; refused: in another robot's name, from a robot the mission does not know, or
    stamped in the future."""
    return [
        (
            f"{role} {member}",
            st.counters.get("received", 0),
            sum(st.malformed.values()),
            st.counters.get("lost_to_faults", 0),
            sum(n for k, n in st.counters.items() if k.startswith("refused_")),
        )
        for (role, member), st in sorted(stats.items())
    ]


CONTROLLERS = ("launcher",)
"""Senders of the fleet's own control messages: the launcher's controller; an attached
controller is ``chaos-<pid>``."""
CONTROL_KEYS = ("chaos/transport", "chaos/world", "world/control")


def foreign_control(rec: Record) -> list[tuple[float, str, str, str]]:
    """(sim time, sender, key, what) of every control message (fault and heal directives,
    world faults, world control) that the chaos controller did not send: a rogue's faults.
    The sender is the one the message names (members are not authenticated)."""
    out: list[tuple[float, str, str, str]] = []
    sim = 0.0
    control = {rec.keys.key(k) for k in CONTROL_KEYS}
    clock = rec.keys.clock
    for e, m in rec.decoded():
        if e.kind != "msg" or (e.key not in control and e.key != clock):
            continue
        if e.key == clock:
            if isinstance(m, Clock):
                sim = max(sim, m.sim_time)
            continue
        if e.sender in CONTROLLERS or e.sender.startswith("chaos-"):
            continue
        what = "undecodable" if m is None else _figure(msgspec.to_builtins(m))
        out.append((sim, e.sender, rec.keys.relative(e.key), what))
    return out


def _html(
    d: Path,
    figures: list[tuple[str, str]],
    faults: list[dict[str, Any]],
    stats: dict[tuple[str, str], BusStats],
    foreign: list[tuple[float, str, str, str]] | None = None,
    style: Style | None = None,
    mission_said: str = "",
    world: WorldSpec | None = None,
) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>run report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
        "img{max-width:100%}pre{background:#f4f4f4;padding:1em;overflow:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;"
        "text-align:left;font-size:90%;vertical-align:top}"
        "li{margin:0.4em 0}.said{color:#222}details{margin:0.2em 0 0.2em 1em}"
        "summary{color:#555;cursor:pointer;font-size:90%}table.rows{margin-top:4px}"
        ".pass b{color:green}.fail b{color:crimson}"
        ".pass{color:green}.fail{color:crimson}</style></head><body>",
        f"<h1>Run {html.escape(d.name)}</h1>",
    ]
    mission = _mission_of(d)
    unit = _unit_of(world)
    verdict_path = d / "verdict.json"
    if verdict_path.exists():
        v = json.loads(verdict_path.read_text())
        cls = "pass" if v["passed"] else "fail"
        word = "PASSED" if v["passed"] else "FAILED"
        name = html.escape(v["scenario"])
        parts.append(f"<h2>Verdict of {name}: <span class='{cls}'>{word}</span></h2>")
        expectations = v.get("expectations") or []
        if mission_said:
            expects_done = any(e.get("kind") == "mission_complete" for e in expectations)
            aside = (
                ""
                if expects_done or "not complete" not in mission_said
                else " This scenario does not expect the mission to be complete: its "
                "verdict is about the expectations below."
            )
            parts.append(f"<p>{html.escape(mission_said + aside)}</p>")
        checks = (
            _check_of(str(v["scenario"]), mission)
            if any(e.get("kind") == "predicate" and not e.get("check") for e in expectations)
            else {}
        )
        parts.append("<ul>")
        for e in expectations:
            parts.append(_expectation_html(e, mission, unit, checks))
        parts.append("</ul>")
        run_facts = []
        if v.get("seed") is not None:
            run_facts.append(f"seed {html.escape(str(v['seed']))}")
        digest = (v.get("digest") or {}).get("sha256")
        if digest:
            run_facts.append(f"decision digest {html.escape(str(digest)[:16])}")
        if v.get("interrupted"):
            run_facts.append("interrupted: the verdict covers the run until then")
        if run_facts:
            parts.append(f"<p>{'; '.join(run_facts)}</p>")
        if v.get("rerun"):
            parts.append(f"<p>Rerun: <code>{html.escape(str(v['rerun']))}</code></p>")
    elif mission_said:
        parts.append(f"<p>{html.escape(mission_said)}</p>")
    if faults:
        parts.append(
            "<h2>Faults</h2><table><tr><th>no.</th><th>sim time (s)</th><th>fault</th>"
            "<th>robot</th><th>what</th><th>detail</th></tr>"
        )
        for n, f in enumerate(faults, 1):
            at = float(f.get("sim_time", 0))
            rest = {
                k: x
                for k, x in f.items()
                if k
                not in ("sim_time", "kind", "robot", "wall", "wall_time", "t", "directive", "world")
                and x not in (None, "")
            }
            words = style.fault_words(f) if style is not None else ""
            parts.append(
                f"<tr><td>{n}</td><td>{at:.2f}</td>"
                f"<td>{html.escape(str(f.get('kind', '')))}</td>"
                f"<td>{html.escape(str(f.get('robot') or ''))}</td>"
                f"<td>{html.escape(words)}</td>"
                f"<td>{html.escape(_figure(rest))}</td></tr>"
            )
        parts.append("</table>")
    if foreign:
        parts.append(
            "<h2>Control messages not from the chaos controller</h2>"
            f"<p class='fail'>{len(foreign)} fault, heal or world-control messages came from "
            "others than the chaos controller (by the sender they name):</p>"
            "<table><tr><th>sim time (s)</th><th>sender</th><th>key</th><th>message</th></tr>"
        )
        for t, sender, key, what in foreign[:200]:
            parts.append(
                f"<tr><td>{t:.2f}</td><td>{html.escape(sender)}</td><td>{html.escape(key)}</td>"
                f"<td>{html.escape(what)}</td></tr>"
            )
        parts.append("</table>")
    counters = _counters(stats)
    if counters:
        parts.append(
            "<h2>Bus counters</h2><table><tr><th>member</th><th>received</th>"
            "<th>malformed, dropped</th><th>lost to faults</th>"
            "<th>refused (spoofed, unknown robot, from the future)</th></tr>"
        )
        for member, got, bad, lost, refused in counters:
            parts.append(
                f"<tr><td>{html.escape(member)}</td><td>{got}</td><td>{bad}</td><td>{lost}</td>"
                f"<td>{refused}</td></tr>"
            )
        parts.append("</table>")
    for name, caption in figures:
        cap = html.escape(caption)
        parts.append(
            f"<figure><img src='{name}' alt='{cap}'><figcaption>{cap}</figcaption></figure>"
        )
    summary = d / "summary.txt"
    if summary.exists():
        parts.append(f"<h2>Summary</h2><pre>{html.escape(summary.read_text())}</pre>")
    parts.append("</body></html>")
    return "\n".join(parts)
