"""Figures of a run in the style of the papers, drawn from its record.

- ``activity.png``: per robot, the behavior set active over time (tasks on the vertical
  axis, sim time on the horizontal), with the fault times marked;
- ``motivation-<robot>.png``: the motivation of each behavior set over time, the
  threshold θ dashed, resets and acquiescence marked;
- ``progress.png``: the ground truth (the objectives' progress values) over time;
- ``report.html``: the figures, the fault log, the verdict and the summary on one page
  that opens in a browser without a server.
"""

from __future__ import annotations

import html
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from alliance_net.messages import MotivationTrace, WorldTruth
from alliance_net.record import Record


def _faults(directory: Path) -> list[dict[str, Any]]:
    meta = directory / "fleet.json"
    if not meta.exists():
        return []
    data = json.loads(meta.read_text())
    out: list[dict[str, Any]] = data.get("injections") or data.get("faults") or []
    return out


def _mark_faults(ax: Any, faults: list[dict[str, Any]]) -> None:
    for f in faults:
        t = float(f.get("sim_time", 0.0))
        ax.axvline(t, color="crimson", linestyle=":", linewidth=1.2)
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


def draw(directory: str | Path) -> Path:
    """Draw every figure of the run in ``directory``; returns the HTML page's path."""
    d = Path(directory)
    rec = Record(d)
    faults = _faults(d)
    traces: dict[str, list[MotivationTrace]] = defaultdict(list)
    truths: list[WorldTruth] = []
    for _e, m in rec.messages(MotivationTrace, WorldTruth):
        if isinstance(m, MotivationTrace):
            traces[m.robot].append(m)
        elif isinstance(m, WorldTruth):
            truths.append(m)
    figures: list[tuple[str, str]] = []

    # activity: which behavior set each robot had active, over time
    robots = sorted(traces)
    if robots:
        tasks = sorted({s.task for r in robots for m in traces[r] for s in m.trace.sets})
        fig, axes = plt.subplots(
            len(robots),
            1,
            figsize=(10, 1.2 + 1.1 * len(robots) * max(1, len(tasks)) / 2),
            sharex=True,
            squeeze=False,
        )
        for ax, robot in zip(axes[:, 0], robots, strict=True):
            spans: dict[str, list[tuple[float, float]]] = defaultdict(list)
            start: tuple[str, float] | None = None
            for m in traces[robot]:
                t = m.trace
                if start is not None and t.active_task != start[0]:
                    spans[start[0]].append((start[1], t.now - start[1]))
                    start = None
                if start is None and t.active_task is not None:
                    start = (t.active_task, t.now)
            if start is not None:
                spans[start[0]].append((start[1], traces[robot][-1].trace.now - start[1]))
            for i, task in enumerate(tasks):
                ax.broken_barh(spans.get(task, []), (i - 0.35, 0.7), color=f"C{i}")
            ax.set_yticks(range(len(tasks)), tasks)
            ax.set_ylim(-0.6, len(tasks) - 0.4)
            ax.set_ylabel(robot, rotation=0, ha="right", va="center")
            _mark_faults(ax, faults)
            ax.grid(axis="x", alpha=0.3)
        axes[-1, 0].set_xlabel("sim time (s)")
        fig.suptitle("active behavior set per robot")
        fig.tight_layout()
        fig.savefig(d / "activity.png", dpi=110)
        plt.close(fig)
        figures.append(
            ("activity.png", "Active behavior set per robot over time; dotted lines: faults.")
        )

    # motivation per behavior set, threshold dashed
    for robot in robots:
        ms = traces[robot]
        names = [s.name for s in ms[0].trace.sets]
        fig, ax = plt.subplots(figsize=(10, 3.2))
        times = [m.trace.now for m in ms]
        for i, name in enumerate(names):
            ys = [next(s.motivation for s in m.trace.sets if s.name == name) for m in ms]
            ax.plot(times, ys, label=name, color=f"C{i}", linewidth=1)
            resets = [
                (m.trace.now, 0.0)
                for m in ms
                for s in m.trace.sets
                if s.name == name and s.reset_by
            ]
            if resets:
                xs = [x for x, _ in resets]
                ax.scatter(xs, [0.0] * len(xs), marker="v", color=f"C{i}", s=14)
        quits = [
            m.trace.now
            for m in ms
            if m.trace.end_reason is not None
            and m.trace.end_reason.value.startswith(("acquiesce", "tie"))
        ]
        for q in quits:
            ax.axvline(q, color="grey", linestyle="-.", linewidth=0.8)
        theta = ms[0].trace.theta
        ax.axhline(theta, color="black", linestyle="--", linewidth=1, label="θ")
        ax.set_ylim(0, theta * 1.6)
        _mark_faults(ax, faults)
        ax.set_xlabel("sim time (s)")
        ax.set_ylabel("motivation")
        ax.set_title(f"{robot}: motivations (▼ impatience reset, -. acquiescence)")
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
                if k.endswith(("displacement", "heading_error", "progress"))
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

    page = d / "report.html"
    page.write_text(_html(d, figures, faults))
    return page


def _html(d: Path, figures: list[tuple[str, str]], faults: list[dict[str, Any]]) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>run report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
        "img{max-width:100%}pre{background:#f4f4f4;padding:1em;overflow:auto}"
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
            ev = html.escape(json.dumps(e["evidence"], default=str))
            word = "pass" if e["passed"] else "FAIL"
            what = html.escape(e["name"])
            parts.append(f"<li class='{c}'>{word}: {what} <code>{ev}</code></li>")
        parts.append("</ul>")
    if faults:
        parts.append("<h2>Faults</h2><ul>")
        for f in faults:
            at = float(f.get("sim_time", 0))
            parts.append(f"<li>sim {at:.2f} s: {html.escape(json.dumps(f, default=str))}</li>")
        parts.append("</ul>")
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
