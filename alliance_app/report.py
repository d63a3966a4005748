"""Figures of a run in the style of the papers, drawn from its record.

- ``activity.png``: per robot, the behavior set active over time (one row per behavior
  set, coloured by its task; sim time on the horizontal), with the fault times marked;
- ``motivation-<robot>.png``: the motivation of each behavior set over time, drawn up to
  a little above the threshold θ (dashed) as the papers draw it, each set's active
  intervals shaded, impatience resets and acquiescence marked;
- ``progress.png``: the ground truth (the objectives' progress values) over time;
- ``report.html``: the figures, the fault log, the verdict and the summary on one page
  that opens in a browser without a server.
"""

from __future__ import annotations

import html
import json
from collections import defaultdict
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import matplotlib
import msgspec

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Patch

from alliance_app import arena
from alliance_app.scene import faults_of, load_scene
from alliance_net.messages import BusStats, Clock, MotivationTrace, WorldTruth
from alliance_net.record import Record


def _mark_faults(ax: Any, faults: list[dict[str, Any]], labels: bool = True) -> None:
    for f in faults:
        t = float(f.get("sim_time", 0.0))
        ax.axvline(t, color="crimson", linestyle=":", linewidth=1.2)
        if not labels:
            continue
        label = f"{f.get('kind')} {f.get('robot', '')}".strip()
        ax.text(
            t,
            1.0,
            " " + label,
            color="crimson",
            fontsize=7,
            va="top",
            rotation=90,
            transform=ax.get_xaxis_transform(),
        )


LARGE_TEAM = 12
"""Above this many robots the activity figure gives each robot one row (its active set's
colour), and motivation figures are drawn for this many robots only: those a fault hit,
then those that finished a task, then the rest by name."""


def _worth_showing(
    robots: list[str], traces: dict[str, list[MotivationTrace]], faults: list[dict[str, Any]]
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


def draw(directory: str | Path) -> Path:
    """Draw every figure of the run in ``directory``; returns the HTML page's path."""
    d = Path(directory)
    rec = Record(d)
    faults = faults_of(d)
    label = _labels(d)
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
    figures: list[tuple[str, str]] = []

    # activity: which behavior set each robot had active, over time
    robots = sorted(traces)
    if robots:
        tasks = sorted({s.task for r in robots for m in traces[r] for s in m.trace.sets})
        colour = {task: f"C{i}" for i, task in enumerate(tasks)}
        large = len(robots) > LARGE_TEAM
        rows = 1 if large else max(len(traces[r][0].trace.sets) for r in robots)
        fig, axes = plt.subplots(
            len(robots),
            1,
            figsize=(10, 1.2 + (0.35 * len(robots) if large else 1.1 * len(robots) * rows / 2)),
            sharex=True,
            squeeze=False,
        )
        for ax, robot in zip(axes[:, 0], robots, strict=True):
            sets = [(bs.name, bs.task) for bs in traces[robot][0].trace.sets]
            spans = _active_spans(traces[robot])
            for i, (name, task) in enumerate(sets):
                row = 0 if large else i
                ax.broken_barh(spans.get(name, []), (row - 0.35, 0.7), color=colour[task])
            if large:
                ax.set_yticks([])
                ax.set_ylim(-0.6, 0.6)
            else:
                ax.set_yticks(range(len(sets)), [label(name) for name, _ in sets], fontsize=8)
                ax.set_ylim(-0.6, len(sets) - 0.4)
            ax.set_ylabel(robot, rotation=0, ha="right", va="center")
            # a large team's rows are too low for the labels: only the top row has them
            _mark_faults(ax, faults, labels=not large or robot == robots[0])
            ax.grid(axis="x", alpha=0.3)
        axes[-1, 0].set_xlabel("sim time (s)")
        if large:
            handles = [Patch(color=colour[t], label=label(t)) for t in tasks]
            fig.legend(handles=handles, loc="upper right", fontsize=7, ncol=min(5, len(tasks)))
        fig.suptitle("active behavior set per robot")
        fig.tight_layout()
        fig.savefig(d / "activity.png", dpi=110)
        plt.close(fig)
        figures.append(
            ("activity.png", "Active behavior set per robot over time; dotted lines: faults.")
        )

    # motivation per behavior set, threshold dashed
    for robot in robots if len(robots) <= LARGE_TEAM else _worth_showing(robots, traces, faults):
        ms = traces[robot]
        names = [s.name for s in ms[0].trace.sets]
        theta = ms[0].trace.theta
        top = theta * 1.15  # the papers plot up to the threshold
        fig, ax = plt.subplots(figsize=(10, 3.4))
        times = [m.trace.now for m in ms]
        spans = _active_spans(ms)
        for i, name in enumerate(names):
            ys = [min(top, next(s.motivation for s in m.trace.sets if s.name == name)) for m in ms]
            ax.plot(times, ys, label=label(name), color=f"C{i}", linewidth=1)
            for start, length in spans.get(name, []):
                ax.axvspan(start, start + length, color=f"C{i}", alpha=0.12, linewidth=0)
            resets = [
                m.trace.now for m in ms for s in m.trace.sets if s.name == name and s.reset_by
            ]
            if resets:
                ax.scatter(resets, [top * 0.03] * len(resets), marker="v", color=f"C{i}", s=30)
        quits = [
            m.trace.now
            for m in ms
            if m.trace.end_reason is not None
            and m.trace.end_reason.value.startswith(("acquiesce", "tie"))
        ]
        for q in quits:
            ax.axvline(q, color="black", linestyle="-.", linewidth=1.0)
            ax.text(q, top, " gives up", fontsize=7, va="top", rotation=90)
        ax.axhline(theta, color="black", linestyle="--", linewidth=1, label="θ")
        ax.set_ylim(0, top)
        _mark_faults(ax, faults)
        ax.set_xlabel("sim time (s)")
        ax.set_ylabel("motivation")
        ax.set_title(
            f"{robot}: motivations up to θ (shaded: active; ▼ impatience reset; -. gives up)"
        )
        ax.legend(loc="upper right", fontsize=7)
        fig.tight_layout()
        fig.savefig(d / f"motivation-{robot}.png", dpi=110)
        plt.close(fig)
        figures.append(
            (f"motivation-{robot}.png", f"Motivation of each behavior set of {robot}; θ dashed.")
        )

    # ground truth
    if truths:
        keys = sorted(
            {
                k
                for t in truths
                for k in t.progress
                if k.endswith(("displacement", "heading_error", "distance", "progress"))
            }
        )
        fig, axes = plt.subplots(
            len(keys), 1, figsize=(10, 1.6 * len(keys) + 0.6), sharex=True, squeeze=False
        )
        ts = [t.sim_time for t in truths]
        for ax, key in zip(axes[:, 0], keys, strict=True):
            ax.plot(ts, [t.progress.get(key, float("nan")) for t in truths], color="C0")
            ax.set_ylabel(key, fontsize=8)
            _mark_faults(ax, faults)
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("sim time (s)")
        fig.tight_layout()
        fig.savefig(d / "progress.png", dpi=110)
        plt.close(fig)
        figures.append(("progress.png", "Ground truth of the mission's progress."))

    # the arena: snapshots at the moments that matter, and an animation of the whole run
    scene = load_scene(d)
    if _object_tracks(scene, faults, d / "objects.png"):
        figures.append(
            (
                "objects.png",
                "Where the objects that moved were (x and y over time): what the robots "
                "carried or shoved on their way.",
            )
        )
    if arena.snapshots(scene, d / "arena.png") is not None:
        figures.insert(
            0,
            (
                "arena.png",
                "The arena from above at the start, at faults and takeovers, and at the end; "
                "each robot's trail is coloured by the task of its active behavior set.",
            ),
        )
    if arena.animation(scene, d / "arena.gif") is not None:
        figures.insert(1, ("arena.gif", "The whole run from above (animated)."))

    page = d / "report.html"
    page.write_text(_html(d, figures, faults, stats, foreign_control(rec)))
    return page


def _object_tracks(scene: Any, faults: list[dict[str, Any]], path: Path) -> bool:
    """Draw x and y over time of every object (not robot) that moved 20 cm or more, at
    most 12 of them; False when none did."""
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
        return False
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.2), sharex=True)
    for i, name in enumerate(moved):
        pts = tracks[name]
        for ax, k in zip(axes, (1, 2), strict=True):
            ax.plot([p[0] for p in pts], [p[k] for p in pts], label=name, color=f"C{i % 10}")
    for ax, label in zip(axes, ("x (m)", "y (m)"), strict=True):
        ax.set_ylabel(label)
        _mark_faults(ax, faults)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=7, ncol=4)
    axes[0].set_title("objects that moved: position over time")
    axes[-1].set_xlabel("sim time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _labels(d: Path) -> Callable[[str], str]:
    """The names the figures give behavior sets: the mission package's ``labels`` (the
    paper's abbreviations), else the sets' own names."""
    from alliance_net.missions import package_of

    meta = d / "fleet.json"
    labels: Mapping[str, str] = {}
    try:
        data = json.loads(meta.read_text()) if meta.exists() else {}
        pkg = package_of(str(data.get("mission", "")))
        if pkg is not None:
            labels = pkg.labels
    except (OSError, ValueError):
        pass
    return lambda name: labels.get(name, name)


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
    """A value of the evidence, as a person reads it: floats rounded, long lists cut."""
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


def _sentence(e: dict[str, Any]) -> str:
    ev = e.get("evidence") or {}
    facts = "; ".join(f"{k.replace('_', ' ')} {_figure(v)}" for k, v in ev.items())
    return f"{e['name']}" + (f" ({facts})" if facts else "")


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
) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>run report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
        "img{max-width:100%}pre{background:#f4f4f4;padding:1em;overflow:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;"
        "text-align:left;font-size:90%}"
        ".pass{color:green}.fail{color:crimson}</style></head><body>",
        f"<h1>Run {html.escape(d.name)}</h1>",
    ]
    verdict_path = d / "verdict.json"
    if verdict_path.exists():
        v = json.loads(verdict_path.read_text())
        cls = "pass" if v["passed"] else "fail"
        word = "PASSED" if v["passed"] else "FAILED"
        name = html.escape(v["scenario"])
        parts.append(f"<h2>Verdict of {name}: <span class='{cls}'>{word}</span></h2><ul>")
        for e in v["expectations"]:
            c = "pass" if e["passed"] else "fail"
            word = "pass" if e["passed"] else "FAIL"
            parts.append(f"<li class='{c}'>{word}: {html.escape(_sentence(e))}</li>")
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
    if faults:
        parts.append(
            "<h2>Faults</h2><table><tr><th>sim time (s)</th><th>fault</th>"
            "<th>robot</th><th>detail</th></tr>"
        )
        for f in faults:
            at = float(f.get("sim_time", 0))
            rest = {
                k: x
                for k, x in f.items()
                if k not in ("sim_time", "kind", "robot", "wall", "wall_time", "t")
                and x not in (None, "")
            }
            parts.append(
                f"<tr><td>{at:.2f}</td><td>{html.escape(str(f.get('kind', '')))}</td>"
                f"<td>{html.escape(str(f.get('robot') or ''))}</td>"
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
