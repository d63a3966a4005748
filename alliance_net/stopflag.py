"""A stop request that a signal handler may set.

``threading.Event.set`` takes a lock; a second signal arriving while a handler holds it
deadlocks the process (seen: an agent hung for ever after two SIGTERMs). Setting a plain
attribute is safe in a handler, and the loops that poll it wake at least every 0.1 s.
"""

from __future__ import annotations


class StopFlag:
    __slots__ = ("_set",)

    def __init__(self) -> None:
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set
