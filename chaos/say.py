"""Each expectation of a verdict as a sentence a person reads, with its figures.

:func:`sentence` turns one expectation of ``verdict.json`` (its kind, whether it held, its
evidence) into a sentence: the built-in kinds each have theirs; a ``predicate`` is said by
its mission's checks module when that module has a ``say_<function>(evidence)`` for it,
else its evidence is given fact by fact, each in words. :func:`facts` gives the evidence
as (what, value) rows, nested lists of records as tables, for a reader who wants them all.

Nothing here reads the record: only what the verdict holds.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

Unit = Callable[[str], str]
"""The unit of a ground-truth key (``crate.displacement`` → ``m``), empty for none."""


def _no_unit(_key: str) -> str:
    return ""


def number(v: Any, unit: str = "") -> str:
    """A value rounded for a reader: at most two decimals, a percent for ``%``."""
    if isinstance(v, bool) or v is None:
        return {True: "yes", False: "no", None: "none"}[v]
    if isinstance(v, int | float):
        x = float(v)
        if unit == "%":
            return f"{100 * x:.0f} %"
        if x in (float("inf"), float("-inf")):
            return "infinite"
        text = f"{x:.2f}".rstrip("0").rstrip(".") if abs(x) < 1e6 else f"{x:.3g}"
        if text == "-0":
            text = "0"
        if not unit:
            return text
        return f"{text}{unit}" if unit == "°" else f"{text} {unit}"
    return str(v)


def seconds(v: Any) -> str:
    """A sim time: ``25.8 s``."""
    if not isinstance(v, int | float) or isinstance(v, bool):
        return str(v)
    return f"{float(v):.1f} s"


def words(key: str) -> str:
    """A ground-truth key or an evidence key in words: ``crate.heading_error`` →
    ``crate heading error``."""
    return key.replace(".", " ").replace("_", " ")


def value(v: Any) -> str:
    """Any value of the evidence, short: lists and mappings inline, floats rounded."""
    if isinstance(v, list | tuple):
        if not v:
            return "none"
        if all(isinstance(x, Mapping) for x in v):
            return f"{len(v)} (listed below)"
        shown = ", ".join(value(x) for x in v[:8])
        more = f", and {len(v) - 8} more" if len(v) > 8 else ""
        inner = any(isinstance(x, list | tuple) for x in v)
        return f"({shown}{more})" if inner and len(v) == 1 else shown + more
    if isinstance(v, Mapping):
        if not v:
            return "none"
        return "; ".join(f"{k}: {value(x)}" for k, x in v.items())
    return number(v)


def facts(evidence: Mapping[str, Any]) -> list[tuple[str, str, list[dict[str, Any]] | None]]:
    """(what, value, rows) of each fact of the evidence; rows: a list of records (each a
    mapping) given as a table below its line, else None."""
    out: list[tuple[str, str, list[dict[str, Any]] | None]] = []
    for k, v in evidence.items():
        rows = None
        if isinstance(v, list | tuple) and v and all(isinstance(x, Mapping) for x in v):
            rows = [dict(x) for x in v]
        out.append((words(k), value(v), rows))
    return out


def _say_of(function: str, mission: str) -> Callable[[Mapping[str, Any]], str] | None:
    """The mission checks module's ``say_<function>``, if it has one."""
    from chaos.expectations import LEGACY_CHECK_MODULES

    module, sep, name = function.rpartition(":")
    if not sep or module in LEGACY_CHECK_MODULES:
        from alliance_net.missions import package_of

        pkg = package_of(mission) if mission else None
        if pkg is None or not pkg.checks:
            return None
        module = pkg.checks
    try:
        fn = getattr(importlib.import_module(module), f"say_{name}", None)
    except ImportError:
        return None
    return fn if callable(fn) else None


def sentence(
    expectation: Mapping[str, Any], mission: str = "", unit: Unit = _no_unit, function: str = ""
) -> str:
    """One expectation of a verdict (``name``, ``kind``, ``passed``, ``evidence``) as a
    sentence with its figures. ``function``: a predicate's check, to find its mission's
    way of saying it."""
    ev: Mapping[str, Any] = expectation.get("evidence") or {}
    kind = str(expectation.get("kind", ""))
    if "error" in ev:
        return f"The check could not be made: {ev['error']}."
    if "reason" in ev and kind != "predicate":
        return f"{str(ev['reason'])[:1].upper()}{str(ev['reason'])[1:]}."
    said = _BUILT_IN.get(kind)
    if said is not None:
        try:
            return said(ev, unit)
        except (KeyError, TypeError, ValueError):
            pass  # evidence of another shape (an older verdict): fact by fact below
    if kind == "predicate" and function:
        say = _say_of(function, mission)
        if say is not None:
            try:
                return say(ev)
            except (KeyError, TypeError, ValueError, IndexError):
                pass
    if "reason" in ev:
        return f"{str(ev['reason'])[:1].upper()}{str(ev['reason'])[1:]}."
    shown = [f"{what}: {v}" for what, v, _rows in facts(ev)]
    return ("; ".join(shown) + ".") if shown else "No figures."


def _complete(ev: Mapping[str, Any], unit: Unit) -> str:
    done, within = ev["completed_at"], ev.get("within")
    if done is None:
        limit = f" (it had {seconds(within)})" if within is not None else ""
        return f"The mission was not complete when the run ended{limit}."
    if within is None:
        return f"The mission was complete at {seconds(done)}."
    late = "within" if done <= within else "later than"
    return f"The mission was complete at {seconds(done)}, {late} the {seconds(within)} allowed."


def _takeover(ev: Mapping[str, Any], unit: Unit) -> str:
    t0, task = ev["fault_at"], ev["task"]
    if ev.get("taken_over", "") is None or "by" not in ev:
        return f"Nobody took {task} over after the fault at {seconds(t0)}."
    return (
        f"{ev['by']} took {task} over at {seconds(ev['at'])}, "
        f"{number(ev['delay'], 's')} after the fault at {seconds(t0)} "
        f"(at most {number(ev['within'], 's')} allowed)."
    )


def _advances(ev: Mapping[str, Any], unit: Unit) -> str:
    key, u = ev["key"], unit(ev["key"])
    v0, v1 = ev["value_then"], ev["value_after"]
    if v0 is None or v1 is None:
        return f"The {words(key)} was not reported around the fault at {seconds(ev['from'])}."
    return (
        f"The {words(key)} went from {number(v0, u)} at the fault ({seconds(ev['from'])}) "
        f"to {number(v1, u)}: {'+' if v1 >= v0 else ''}{number(v1 - v0, u)} "
        f"(at least {number(ev['by'], u)} expected)."
    )


def _value(ev: Mapping[str, Any], unit: Unit) -> str:
    key, u = ev["key"], unit(ev["key"])
    bounds = []
    if ev.get("min") is not None:
        bounds.append(f"at least {number(ev['min'], u)}")
    if ev.get("max") is not None:
        bounds.append(f"at most {number(ev['max'], u)}")
    allowed = f" ({' and '.join(bounds)} allowed)" if bounds else ""
    v = ev["value"]
    said = {
        "end": f"was {number(v, u)} at the end",
        "max_abs": f"stayed within ±{number(v, u)}",
        "min": f"was {number(v, u)} at its lowest",
        "max": f"was {number(v, u)} at its highest",
    }[ev["of"]]
    return f"The {words(key)} {said}{allowed}."


def _keeps(ev: Mapping[str, Any], unit: Unit) -> str:
    got = ", ".join(ev["activated"]) or "nothing"
    return f"{ev['robot']} activated {got} (allowed: {', '.join(ev['allowed'])})."


def _on_task(ev: Mapping[str, Any], unit: Unit) -> str:
    doing = ev["doing"] or "no task"
    return f"{ev['robot']} was on {doing} at {seconds(ev['at'])} ({ev['expected']} expected)."


def _progresses(ev: Mapping[str, Any], unit: Unit) -> str:
    key, u = ev["key"], unit(ev["key"])
    span = f"from {seconds(ev['from'])} to {seconds(ev['until'])}"
    if ev.get("windows") == 0:
        return f"No whole window of the {words(key)} {span}: the mission was complete first."
    return (
        f"The {words(key)} gained at least {number(ev['least_gain'], u)} in every "
        f"{number(ev['window'], 's')} window {span} (least in the one from "
        f"{seconds(ev['in_window_from'])}; at least {number(ev['at_least'], u)} expected)."
    )


def _rate(ev: Mapping[str, Any], unit: Unit) -> str:
    most = f" (at most {number(ev['max'])} allowed)" if ev.get("max") is not None else ""
    return (
        f"{ev['robot']} activated {ev['task']} {number(ev['per_min_before'])} times a minute "
        f"before and {number(ev['per_min_during'])} during: {number(ev['ratio'])} times as "
        f"often{most}."
    )


def _duplicate(ev: Mapping[str, Any], unit: Unit) -> str:
    allowed = number(ev["allowed"], "s")
    if ev.get("overlaps") == "none" or "robots" not in ev:
        return f"No two robots worked on one task at the same time (up to {allowed} allowed)."
    a, b = ev["robots"]
    return (
        f"{a} and {b} both worked on {ev['task']} for {number(ev['longest_overlap'], 's')} "
        f"from {seconds(ev['from'])} (up to {allowed} allowed)."
    )


_BUILT_IN: dict[str, Callable[[Mapping[str, Any], Unit], str]] = {
    "mission_complete": _complete,
    "takeover": _takeover,
    "advances": _advances,
    "value": _value,
    "keeps_task": _keeps,
    "on_task": _on_task,
    "progresses": _progresses,
    "rate_ratio": _rate,
    "no_duplicate": _duplicate,
}
