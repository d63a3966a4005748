"""The key space of a fleet: everything lives under ``alliance/<fleet>/``.

Two fleets with different names never share a key, so they never hear each other even
on one Zenoh network (and each fleet also gets its own ports).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")
ROOT = "alliance"


def check_chunk(value: str, what: str) -> str:
    """A fleet name, robot id or role must be one key chunk: letters, digits, ``_.-``."""
    if not _CHUNK.fullmatch(value):
        raise ValueError(
            f"{what} {value!r} must be non-empty and use only letters, digits, '_', '.' or '-'"
        )
    return value


@dataclass(frozen=True)
class Keys:
    fleet: str

    def __post_init__(self) -> None:
        check_chunk(self.fleet, "fleet name")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.fleet}"

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"

    def key(self, relative: str) -> str:
        return f"{self.prefix}/{relative}"

    def relative(self, key: str) -> str:
        """The part of ``key`` after the fleet prefix."""
        head = self.prefix + "/"
        if not key.startswith(head):
            raise ValueError(f"key {key!r} is not under {self.prefix!r}")
        return key[len(head) :]

    # robot → all
    def activity(self, robot: str) -> str:
        return self.key(f"robot/{check_chunk(robot, 'robot id')}/activity")

    def event(self, robot: str) -> str:
        return self.key(f"robot/{check_chunk(robot, 'robot id')}/event")

    def alloc(self, robot: str) -> str:
        """A baseline allocator's messages from ``robot`` (or from ``dispatcher``)."""
        return self.key(f"robot/{check_chunk(robot, 'robot id')}/alloc")

    def trace(self, robot: str) -> str:
        return self.key(f"robot/{check_chunk(robot, 'robot id')}/trace")

    def heard(self, robot: str) -> str:
        return self.key(f"robot/{check_chunk(robot, 'robot id')}/heard")

    def cmd(self, robot: str) -> str:
        return self.key(f"robot/{check_chunk(robot, 'robot id')}/cmd")

    # world → robots, viewers, recorder
    def sense(self, robot: str) -> str:
        return self.key(f"world/{check_chunk(robot, 'robot id')}/sense")

    @property
    def clock(self) -> str:
        return self.key("clock")

    @property
    def world_state(self) -> str:
        return self.key("world/state")

    @property
    def world_truth(self) -> str:
        return self.key("world/truth")

    # chaos, control, membership
    @property
    def chaos(self) -> str:
        return self.key("chaos/transport")

    @property
    def chaos_world(self) -> str:
        return self.key("chaos/world")

    @property
    def world_control(self) -> str:
        return self.key("world/control")

    @property
    def world_events(self) -> str:
        return self.key("world/events")

    @property
    def crashes(self) -> str:
        """Where the launcher says that an agent crashed."""
        return self.key("launcher/crash")

    def stats(self, role: str, member: str) -> str:
        return self.key(f"stats/{check_chunk(role, 'role')}/{check_chunk(member, 'member id')}")

    def host_ctl(self, host: str) -> str:
        return self.key(f"host/{check_chunk(host, 'host name')}/ctl")

    def host_status(self, host: str) -> str:
        return self.key(f"host/{check_chunk(host, 'host name')}/status")

    def alive(self, role: str, member: str) -> str:
        return self.key(f"alive/{check_chunk(role, 'role')}/{check_chunk(member, 'member id')}")

    @property
    def all_alive(self) -> str:
        return self.key("alive/**")

    def member_of(self, alive_key: str) -> tuple[str, str]:
        """(role, id) of a liveliness key."""
        parts = self.relative(alive_key).split("/")
        if len(parts) != 3 or parts[0] != "alive":
            raise ValueError(f"not a liveliness key: {alive_key!r}")
        return parts[1], parts[2]


def key_owner(relative_key: str) -> str | None:
    """The member id of the one member a secured fleet's access control lets publish on a
    key (relative to the fleet prefix), or None where several may (``chaos/``,
    ``world/control``, the launcher's and the chaos role's):

    - ``robot/X/...`` and ``stats/agent/X``: X (an agent's member id is its robot's);
    - ``world/...`` (but ``world/control``) and ``clock``: ``world``;
    - ``stats/ROLE/ID``: ID; ``host/H/status``: H; ``launcher/...``: ``launcher``.
    """
    parts = relative_key.split("/")
    head = parts[0]
    if head == "robot" and len(parts) >= 3:
        return parts[1]
    if head == "clock" and len(parts) == 1:
        return "world"
    if head == "world" and len(parts) >= 2 and relative_key != "world/control":
        return "world"
    if head == "launcher" and len(parts) >= 2:
        return "launcher"
    if head == "stats" and len(parts) == 3:
        return parts[2]
    if head == "host" and len(parts) == 3 and parts[2] == "status":
        return parts[1]
    return None


def key_matches(pattern: str, key: str) -> bool:
    """Zenoh-style matching of a relative key: ``*`` is one chunk, ``**`` any number."""
    return _match(pattern.split("/"), key.split("/"))


def _match(pat: list[str], key: list[str]) -> bool:
    if not pat:
        return not key
    head = pat[0]
    if head == "**":
        return any(_match(pat[1:], key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    if head == "*" or head == key[0]:
        return _match(pat[1:], key[1:])
    return False
