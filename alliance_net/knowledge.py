"""Saving and loading a robot's learned L-ALLIANCE knowledge between missions.

The file is JSON written by msgspec, replaced atomically (write, fsync, rename), so a
robot killed while saving leaves the previous file intact. Loading never raises for a
bad file: a missing file starts fresh quietly; a corrupt, foreign or incompatible one
starts fresh with a warning, logged and returned, that names the file and the reason.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

import msgspec

from alliance_net.core.learning import KNOWLEDGE_SCHEMA, Knowledge

log = logging.getLogger(__name__)


class LoadResult(msgspec.Struct, frozen=True):
    knowledge: Knowledge | None
    """None means: start with no learned knowledge."""
    warning: str | None = None


def save_knowledge(path: str | os.PathLike[str], knowledge: Knowledge) -> None:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    data = msgspec.json.format(msgspec.json.encode(knowledge), indent=1)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_knowledge(path: str | os.PathLike[str], robot: str) -> LoadResult:
    target = Path(path)
    try:
        data = target.read_bytes()
    except FileNotFoundError:
        return LoadResult(None)
    except OSError as exc:
        return _fresh(target, f"cannot be read ({exc.strerror or exc})")
    try:
        header = msgspec.json.decode(data)
    except msgspec.DecodeError as exc:
        return _fresh(target, f"is not valid JSON ({exc})")
    if not isinstance(header, dict) or "schema" not in header:
        return _fresh(target, "is not an L-ALLIANCE knowledge file (no 'schema' field)")
    if header["schema"] != KNOWLEDGE_SCHEMA:
        return _fresh(
            target,
            f"has schema {header['schema']!r}; this version reads schema {KNOWLEDGE_SCHEMA}",
        )
    try:
        knowledge = msgspec.json.decode(data, type=Knowledge)
    except msgspec.ValidationError as exc:
        return _fresh(target, f"does not match the knowledge format: {exc}")
    if knowledge.robot != robot:
        return _fresh(target, f"belongs to robot {knowledge.robot!r}, not {robot!r}")
    return LoadResult(knowledge)


def _fresh(target: Path, reason: str) -> LoadResult:
    message = f"learned knowledge {target} {reason}; starting with no learned knowledge"
    log.warning(message)
    return LoadResult(None, message)
