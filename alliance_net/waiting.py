"""Waiting for a condition, never for a fixed time: poll it with a deadline."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_until(
    condition: Callable[[], bool],
    timeout: float,
    poll: Callable[[float], object] | None = None,
    interval: float = 0.05,
) -> bool:
    """Check ``condition`` until it holds or ``timeout`` wall seconds pass; between checks
    call ``poll(interval)`` (a bus dispatch, say) or sleep ``interval``. Returns whether it
    held."""
    deadline = time.monotonic() + timeout
    while True:
        if condition():
            return True
        if time.monotonic() >= deadline:
            return False
        if poll is None:
            time.sleep(interval)
        else:
            poll(interval)


def wait_listening(endpoint: str, timeout: float) -> bool:
    """Wait until something accepts TCP connections at ``endpoint`` (``tcp/`` or ``tls/``
    ``host:port``, a router that has started, say); returns whether it did in time."""
    import socket

    host, _, port = endpoint.split("/", 1)[1].rpartition(":")

    def accepts() -> bool:
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=0.5):
                return True
        except OSError:
            return False

    return wait_until(accepts, timeout, interval=0.1)
