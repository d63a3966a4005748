"""Ray casts for IR sensors: the hot path of the world's sensing.

pymunk's ``Space.segment_query_first`` allocates a result struct and builds a Python
result object per call; an IR sensor needs only the hit fraction. :func:`make_caster`
returns a function that calls Chipmunk directly with one reused result struct (about
2.5 times faster per ray), falling back to the public API if pymunk's internals are not
what this module expects.
"""

from __future__ import annotations

from collections.abc import Callable

import pymunk

Caster = Callable[[tuple[float, float], tuple[float, float], pymunk.ShapeFilter], float | None]


def make_caster(space: pymunk.Space) -> Caster:
    """``cast(start, end, filter)`` → the hit's fraction of the segment (0..1), or None."""
    try:
        from pymunk._chipmunk import ffi, lib

        info = ffi.new("cpSegmentQueryInfo *")
        query = lib.cpSpaceSegmentQueryFirst
        handle = space._space
        null = ffi.NULL

        def fast(
            start: tuple[float, float], end: tuple[float, float], shape_filter: pymunk.ShapeFilter
        ) -> float | None:
            if query(handle, start, end, 0.0, shape_filter, info) == null:
                return None
            return float(info.alpha)

        return fast
    except (ImportError, AttributeError):  # pragma: no cover - depends on the pymunk build
        public = space.segment_query_first

        def slow(
            start: tuple[float, float], end: tuple[float, float], shape_filter: pymunk.ShapeFilter
        ) -> float | None:
            hit = public(start, end, 0.0, shape_filter)
            return None if hit is None else float(hit.alpha)

        return slow
