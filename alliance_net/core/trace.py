"""What one decision tick did, in full: the data behind the papers' motivation plots.

The Structs are plain msgspec values, so a trace can be published and recorded as is.
"""

from __future__ import annotations

from enum import StrEnum

import msgspec


class RateKind(StrEnum):
    """Which impatience rate a behavior set used in a tick."""

    FAST = "fast"
    """δ_fast: no teammate qualified as working on the task."""
    SLOW = "slow"
    """min δ_slow over the qualifying teammates."""
    NONE = "none"
    """No growth: sensory feedback 0 or the set was suppressed."""


class EndReason(StrEnum):
    """Why an active behavior set stopped being active."""

    FEEDBACK = "feedback"
    """Sensory feedback turned 0: the task is done or no longer applicable."""
    ACQUIESCE_PSI = "acquiesce_psi"
    """Active longer than ψ while a teammate works on the same task."""
    ACQUIESCE_LAMBDA = "acquiesce_lambda"
    """Active longer than λ."""
    TIE_BREAK = "tie_break"
    """Extension R4: a teammate activated the same task earlier."""
    DONE = "done"
    """The set said its task is done (its step's status)."""
    FAILED = "failed"
    """The set said it failed (its step's status)."""
    REASSIGNED = "reassigned"
    """A baseline allocator took the task away: a dispatcher's order, or another robot's
    older contract for it (never under ALLIANCE)."""


class SetTrace(msgspec.Struct, frozen=True):
    """The state of one motivational behavior after a tick."""

    name: str
    task: str
    motivation: float
    feedback: bool
    suppressed: bool
    rate: float
    rate_kind: RateKind
    rate_from: str | None
    """The teammate whose δ_slow set the rate (None when fast or none)."""
    qualifying: tuple[str, ...]
    """Teammates heard on the task within τ and on it for less than their φ."""
    reset_by: tuple[str, ...]
    """Teammates whose first claim in this need cycle reset the motivation in this tick."""
    acquiescence: EndReason | None
    """Set when acquiescence zeroed the motivation in this tick."""
    active: bool
    active_for: float
    need_cycle: int
    category: int
    """L-ALLIANCE task category of the δ_fast in use (2 without learned knowledge)."""


class TickTrace(msgspec.Struct, frozen=True):
    """The decision of one robot at one instant."""

    robot: str
    now: float
    dt: float
    theta: float
    active: str | None
    """The behavior set active after the tick, if any."""
    active_task: str | None
    activated: str | None
    """A behavior set that became active in this tick."""
    deactivated: str | None
    """A behavior set that stopped being active in this tick."""
    end_reason: EndReason | None
    sets: tuple[SetTrace, ...]
