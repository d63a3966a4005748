"""A robot's memory across restarts of its agent: its own non-volatile store.

A real robot whose control program crashes and starts again can read back what it wrote
to its own disk before: here, what the mission's blackboard chose to keep
(:meth:`robot_agent.behavior.Blackboard.remember`). The memory belongs to one fleet (one
run): a file written by another fleet, or later in sim time than the reader's first
frame (a leftover of an earlier run under the same fleet name), is not read back.
Learned L-ALLIANCE knowledge, which is meant to carry over from run to run, is kept
apart (:mod:`alliance_net.knowledge`).

The file is replaced atomically (a write to a temporary file, then a rename), so an agent
killed while writing leaves the previous memory whole. It is not synced to the disk: it
must survive the agent's death, not the machine's.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import msgspec

log = logging.getLogger(__name__)


class Memory(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    fleet: str
    robot: str
    sim_time: float
    """When it was written."""
    memory: dict[str, Any]


def save_memory(path: Path, memory: Memory) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(msgspec.json.encode(memory))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_memory(path: Path, fleet: str, robot: str, now: float) -> dict[str, Any] | None:
    """What ``robot`` of ``fleet`` remembered before ``now`` (sim s), or None."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        log.warning("%s: memory not read (%s)", path, exc.strerror or exc)
        return None
    try:
        m = msgspec.json.decode(data, type=Memory)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        log.warning("%s: memory not read, not a memory file (%s)", path, exc)
        return None
    if m.fleet != fleet or m.robot != robot or m.sim_time > now:
        return None
    return m.memory
