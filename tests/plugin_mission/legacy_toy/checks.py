from __future__ import annotations

from typing import Any


def everyone_arrived(d: Any) -> tuple[bool, dict[str, Any]]:
    done = bool(d.truths) and d.truths[-1].complete
    return done, {"complete": done}
