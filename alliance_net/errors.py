"""The exceptions of the runtime: one base, each subclass with one meaning."""

from __future__ import annotations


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
