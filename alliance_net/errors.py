"""The exceptions of the runtime: one base, each subclass with one meaning."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any


class AllianceError(Exception):
    """Base of every error this project raises on purpose."""


class ConfigError(AllianceError, ValueError):
    """A configuration value is missing, malformed or out of range.

    The message names where the value came from (a file, or ``<python>`` for
    values built in code), the path of the field inside it, and what was expected.
    """

    def __init__(self, source: str, field: str, expected: str) -> None:
        self.source = source
        self.field = field
        self.expected = expected
        super().__init__(f"{source}: {field}: {expected}")


class KnowledgeError(AllianceError):
    """A file of learned L-ALLIANCE knowledge could not be used."""


def field_error(source: str, exc: Exception) -> ConfigError:
    """A :class:`ConfigError` from a msgspec validation error, naming the field's path.

    msgspec says "Expected `float` > 0.0 - at `$.behavior_sets[0].psi`" or "Object
    contains unknown field `x` - at `$.behavior_sets[0]`"; this becomes the field
    ``behavior_sets[0].psi`` (or ``behavior_sets[0].x``) and what was expected.
    """
    message = str(exc)
    where = "$"
    if " - at `" in message:
        message, _, path = message.rpartition(" - at `")
        where = path.rstrip("`")
    for marker, expected in (
        ("unknown field `", "no such field (check the spelling)"),
        ("missing required field `", "a value (the field is required)"),
    ):
        if marker in message:
            name = message.split(marker, 1)[1].split("`", 1)[0]
            where, message = f"{where}.{name}", expected
            break
    field = where[2:] if where.startswith("$.") else where.lstrip("$") or "$"
    return ConfigError(source, field, message)


def load_toml(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """Read a TOML file; a missing or malformed one is a :class:`ConfigError`."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(str(p), "$", f"an existing {what} file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), "$", f"valid TOML ({exc})") from None
