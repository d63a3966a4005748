"""A stop request that a signal handler may set.

``threading.Event.set`` takes a lock, and so does logging; a second signal arriving while a
handler holds such a lock deadlocks the process (seen: an agent hung for ever after two
SIGTERMs). The handler here only sets plain attributes; the loops that poll the flag wake
at least every 0.1 s and do the logging themselves.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterable
from types import FrameType


class StopFlag:
    __slots__ = ("_set", "reason")

    def __init__(self) -> None:
        self._set = False
        self.reason = ""

    def set(self, reason: str = "") -> None:
        self.reason = self.reason or reason
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def catch_signals(
        self, signals: Iterable[signal.Signals] = (signal.SIGINT, signal.SIGTERM)
    ) -> Callable[[], None]:
        """Set this flag (reason: the signal's name) on ``signals``; returns a function
        that puts the previous handlers back."""

        def on_signal(signum: int, _frame: FrameType | None) -> None:
            self.set(signal.Signals(signum).name)

        old = {s: signal.signal(s, on_signal) for s in signals}

        def restore() -> None:
            for s, h in old.items():
                signal.signal(s, h)

        return restore
