"""Top-down pictures of a run: snapshots at the moments that matter, and an animation.

:func:`snapshots` draws one panel per moment (the start, the faults, the takeovers, the
end; at most :data:`MAX_PANELS`, spread over the run when there are more) into
``arena.png``: walls, zones, objects, each robot with its heading, and each robot's trail
since the start coloured by the task of the behavior set it had active there.
:func:`animation` writes ``arena.gif`` of the whole run with Pillow, at most
:data:`MAX_FRAMES` frames.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.collections import LineCollection
from matplotlib.patches import Polygon, Rectangle
from PIL import Image, ImageDraw

from alliance_app.colours import IDLE_COLOUR
from alliance_app.scene import Scene, corners, layout

MAX_PANELS = 12
MAX_FRAMES = 150


def pick_moments(scene: Scene, most: int = MAX_PANELS) -> list[tuple[float, str]]:
    """The start, the end, and up to ``most - 2`` of the moments between, evenly chosen."""
    moments = scene.moments()
    if len(moments) <= most:
        return moments
    inner = moments[1:-1]
    step = len(inner) / (most - 2)
    chosen = [inner[int(i * step)] for i in range(most - 2)]
    return [moments[0], *chosen, moments[-1]]


def _trail(scene: Scene, robot: str, upto: int) -> list[tuple[float, float, str]]:
    """(x, y, colour) of a robot at every snapshot up to index ``upto``."""
    out = []
    for t, frame in zip(scene.times[: upto + 1], scene.frames[: upto + 1], strict=False):
        b = frame.get(robot)
        if b is None:
            continue
        task = scene.task_of(robot, scene.active_at(robot, t))
        out.append((b.x, b.y, scene.colour_of_task(task) if task else IDLE_COLOUR))
    return out


def _draw_panel(ax: Any, scene: Scene, t: float, title: str) -> None:
    lay = layout(scene.world)
    arena = lay["arena"]
    if arena:
        ax.add_patch(
            Rectangle((0, 0), arena["width"], arena["height"], fill=False, lw=1.5, color="k")
        )
    for z in lay["zones"]:
        (cx, cy), (w, h) = z["center"], z["size"]
        ax.add_patch(Rectangle((cx - w / 2, cy - h / 2), w, h, color="#cfe8cf", lw=0))
    for wall in lay["walls"]:
        (x0, y0), (x1, y1) = wall["from"], wall["to"]
        ax.plot([x0, x1], [y0, y1], color="k", lw=2)
    for fixed in lay["fixed"]:
        ax.add_patch(Polygon(fixed["corners"], closed=True, color="#777777", lw=0))
    i = scene.frame_index(t)
    frame = scene.frames[i] if scene.frames else {}
    for body in frame.values():
        length, width = scene.size_of(body)
        pts = corners(body.x, body.y, body.heading, length, width)
        if scene.is_robot(body):
            trail = _trail(scene, body.id, i)
            if len(trail) > 1:  # one collection of segments, each the colour of its end
                steps = list(itertools.pairwise(trail))
                ax.add_collection(
                    LineCollection(
                        [[(xa, ya), (xb, yb)] for (xa, ya, _), (xb, yb, _c) in steps],
                        colors=[c for _a, (_x, _y, c) in steps],
                        linewidths=1.6,
                        capstyle="round",
                    )
                )
            task = scene.task_of(body.id, scene.active_at(body.id, t))
            colour = scene.colour_of_task(task) if task else IDLE_COLOUR
            ax.add_patch(Polygon(pts, closed=True, color=colour, ec="k", lw=0.6))
            nose = (
                body.x + math.cos(body.heading) * length * 0.7,
                body.y + math.sin(body.heading) * length * 0.7,
            )
            ax.plot([body.x, nose[0]], [body.y, nose[1]], color="k", lw=1)
            ax.text(body.x, body.y - width, body.id, fontsize=6, ha="center", va="top")
        else:
            ax.add_patch(Polygon(pts, closed=True, color="#c8a165", ec="#6b4f23", lw=0.8))
    ax.set_title(f"{t:.1f} s: {title}", fontsize=8)
    ax.set_aspect("equal")
    if arena:
        ax.set_xlim(-0.1, arena["width"] + 0.1)
        ax.set_ylim(-0.1, arena["height"] + 0.1)
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def snapshots(scene: Scene, out: Path) -> Path | None:
    """Draw the snapshot panels into ``out`` (a PNG); None for a record with no snapshots."""
    if not scene.frames:
        return None
    moments = pick_moments(scene)
    cols = min(3, len(moments))
    rows = math.ceil(len(moments) / cols)
    lay = layout(scene.world)
    aspect = 1.0
    if lay["arena"]:
        aspect = lay["arena"]["height"] / lay["arena"]["width"]
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.2 * cols, 4.2 * cols * aspect * rows / cols + 0.8), squeeze=False
    )
    for ax, (t, label) in zip(axes.flat, moments, strict=False):
        _draw_panel(ax, scene, t, label)
    for ax in list(axes.flat)[len(moments) :]:
        ax.axis("off")
    handles = [
        Rectangle((0, 0), 1, 1, color=scene.colour_of_task(task), label=task)
        for task in scene.tasks
    ] + [Rectangle((0, 0), 1, 1, color=IDLE_COLOUR, label="(none active)")]
    fig.legend(handles=handles, loc="lower center", ncol=min(6, len(handles)), fontsize=8)
    fig.suptitle("the arena at the moments that matter (trails: the task active there)")
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _rgb(colour: str) -> tuple[int, int, int]:
    h = colour.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def animation(scene: Scene, out: Path, width_px: int = 480) -> Path | None:
    """Write an animated GIF of the whole run into ``out``; None if nothing to draw."""
    if not scene.frames:
        return None
    lay = layout(scene.world)
    arena = lay["arena"] or {"width": 4.0, "height": 4.0}
    margin = 0.1
    scale = width_px / (arena["width"] + 2 * margin)
    height_px = round((arena["height"] + 2 * margin) * scale) + 22

    def px(x: float, y: float) -> tuple[float, float]:
        return (x + margin) * scale, height_px - 22 - (y + margin) * scale

    n = len(scene.frames)
    picks = sorted({round(i * (n - 1) / max(1, MAX_FRAMES - 1)) for i in range(min(n, MAX_FRAMES))})
    # the layout and the trails so far, drawn once; each frame is a copy with the bodies
    canvas = Image.new("RGB", (width_px, height_px), "white")
    d = ImageDraw.Draw(canvas)
    x0, y0 = px(0, 0)
    x1, y1 = px(arena["width"], arena["height"])
    d.rectangle((x0, y1, x1, y0), outline="black", width=2)
    for z in lay["zones"]:
        (cx, cy), (w, h) = z["center"], z["size"]
        d.rectangle((*px(cx - w / 2, cy + h / 2), *px(cx + w / 2, cy - h / 2)), fill="#cfe8cf")
    for wall in lay["walls"]:
        d.line((*px(*wall["from"]), *px(*wall["to"])), fill="black", width=3)
    for fixed in lay["fixed"]:
        d.polygon([px(*c) for c in fixed["corners"]], fill="#777777")
    where: dict[str, tuple[float, float]] = {}
    images = []
    last = 0
    for i in picks:
        for j in range(last, i + 1):  # the trail runs over every snapshot, drawn or not
            t = scene.times[j]
            for gone in set(where) - set(scene.frames[j]):
                del where[gone]  # seized or removed: a trail starts afresh if it returns
            for b in scene.frames[j].values():
                if scene.is_robot(b):
                    task = scene.task_of(b.id, scene.active_at(b.id, t))
                    colour = scene.colour_of_task(task) if task else IDLE_COLOUR
                    p = px(b.x, b.y)
                    if b.id in where:
                        d.line((*where[b.id], *p), fill=_rgb(colour), width=2)
                    where[b.id] = p
        last = i + 1
        img = canvas.copy()
        draw = ImageDraw.Draw(img)
        t = scene.times[i]
        for b in scene.frames[i].values():
            length, width = scene.size_of(b)
            pts = [px(*p) for p in corners(b.x, b.y, b.heading, length, width)]
            if scene.is_robot(b):
                task = scene.task_of(b.id, scene.active_at(b.id, t))
                colour = scene.colour_of_task(task) if task else IDLE_COLOUR
                draw.polygon(pts, fill=_rgb(colour), outline="black")
                nose = px(
                    b.x + math.cos(b.heading) * length * 0.7,
                    b.y + math.sin(b.heading) * length * 0.7,
                )
                draw.line((*px(b.x, b.y), *nose), fill="black", width=2)
            else:
                draw.polygon(pts, fill="#c8a165", outline="#6b4f23")
        recent = [f for f in scene.faults if t - 5.0 <= float(f.get("sim_time", -1e9)) <= t]
        caption = f"sim {t:6.1f} s"
        if recent:
            f = recent[-1]
            caption += f"   {f.get('kind')} {f.get('robot', '')}"
        draw.text((6, height_px - 18), caption, fill="black")
        images.append(img.quantize(colors=64, method=Image.Quantize.FASTOCTREE))
    images[0].save(
        out, save_all=True, append_images=images[1:], duration=80, loop=0, optimize=False
    )
    return out
