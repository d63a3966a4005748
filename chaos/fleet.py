"""What the chaos controller needs of a fleet: a small protocol, not a launcher.

The application hands the controller a fleet it started (``alliance chaos``: the launcher
on this machine) or one it attached to (``--attach``: a fleet that ``alliance up`` runs).
The controller never builds one itself.
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any, Protocol, Self

from alliance_net.bus.base import Bus
from alliance_net.keys import Keys
from alliance_net.watch import FleetWatch


class Fleet(Protocol):
    @property
    def out(self) -> Path:
        """The run directory (the record, fleet.json, the verdict)."""
        ...

    @property
    def bus(self) -> Bus:
        """The controller's own member of the fleet (faults go out on it)."""
        ...

    @property
    def keys(self) -> Keys: ...

    @property
    def state(self) -> FleetWatch: ...

    @property
    def faults(self) -> list[dict[str, Any]]:
        """Every process fault the fleet carried out, with its sim time."""
        ...

    @property
    def extra_meta(self) -> dict[str, Any]:
        """Written into the fleet's description when the fleet is left."""
        ...

    @property
    def world_expected(self) -> list[tuple[str, str]]:
        """(world fault id, event) of each world directive the fleet sent itself (a seize
        removes a body, a restart puts it back): at a hold, the controller waits for the
        world's event on each before time goes on."""
        ...

    @property
    def robots(self) -> list[str]:
        """Every robot of the mission, spares included."""
        ...

    @property
    def sim_time(self) -> float: ...

    def at(self) -> str:
        """``[sim  12.30 s]``: a prefix for what the controller prints."""
        ...

    @property
    def holds(self) -> bool:
        """Lockstep and driven by holds: the world stops at each hold time the controller
        sets (``WorldControl.hold_at``) and waits there."""
        ...

    @property
    def interrupted(self) -> bool:
        """Stopped by a signal before the scenario's end."""
        ...

    @property
    def seed(self) -> int:
        """The run's one seed (world, agents, fault layer)."""
        ...

    def start(self) -> bool:
        """Bring the fleet to running (or find it running); False if stopped meanwhile."""
        ...

    def poll(self, timeout: float) -> str | None:
        """Dispatch the bus once; why the run must end now, if it must."""
        ...

    def kill(self, robot: str) -> None: ...

    def seize(self, robot: str) -> None: ...

    def restart(self, robot: str) -> None: ...

    def add(self, robot: str) -> None: ...

    def replace(self, old: str, new: str) -> None: ...

    def signal(self, role: str, member: str, sig: signal.Signals) -> bool: ...

    def __enter__(self) -> Self: ...

    def __exit__(self, *exc: object) -> None: ...
