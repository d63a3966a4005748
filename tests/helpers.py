"""Builders shared by the decision-core tests."""

from __future__ import annotations

from alliance_net.core.params import BehaviorSetParams, Extensions, RobotParams, TeammateParams


def behavior_set(
    name: str = "a",
    task: str | None = None,
    *,
    delta_fast: float = 2.0,
    delta_slow: float = 1.0,
    phi: float = 100.0,
    psi: float = 100.0,
    lambda_: float = 1000.0,
    teammates: dict[str, TeammateParams] | None = None,
    claims_via: dict[str, TeammateParams] | None = None,
) -> BehaviorSetParams:
    return BehaviorSetParams(
        name=name,
        task=task or name,
        delta_fast=delta_fast,
        delta_slow=delta_slow,
        phi=phi,
        psi=psi,
        lambda_=lambda_,
        teammates=teammates or {},
        claims_via=claims_via or {},
    )


def robot(
    *sets: BehaviorSetParams,
    name: str = "r1",
    theta: float = 10.0,
    tau: float = 100.0,
    rho: float = 1.0,
    teammates: tuple[str, ...] = ("r2", "r3"),
    tasks: tuple[str, ...] | None = None,
    extensions: Extensions | None = None,
) -> RobotParams:
    sets = sets or (behavior_set(),)
    return RobotParams(
        robot=name,
        theta=theta,
        rho=rho,
        tau=tau,
        tasks=list(tasks or dict.fromkeys(s.task for s in sets)),
        teammates=list(teammates),
        behavior_sets=list(sets),
        extensions=extensions or Extensions(),
    )
