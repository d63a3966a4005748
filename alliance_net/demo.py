"""The in-process demonstration: box pushing decisions with a robot seized and added back.

Runs the decision cores of two R-2 robots (no physics, no processes) through experiment
1 of seed 001, and reports what happened against what the parameters predict.
"""

from __future__ import annotations

from collections.abc import Callable

from alliance_net.testing.boxpush import (
    LEFT,
    RIGHT,
    BoxPushDecisions,
    predicted_activation,
)


def run(
    kill_at: float = 45.0,
    revive_at: float = 120.0,
    until: float = 200.0,
    echo: Callable[[str], None] = print,
) -> bool:
    sim = BoxPushDecisions({"A": LEFT, "B": RIGHT}, start_at={"B": 0.5})
    s = sim.settings
    echo("ALLIANCE box pushing (seed 001, experiment 1), decisions only, in one process")
    echo(
        f"  θ={s.theta} δ_fast={s.delta_fast}/s δ_slow={s.delta_slow:.3f}/s τ={s.tau}s "
        f"φ={s.phi}s ρ={s.rho}Hz push={s.push_time}s change ends={s.travel_time}s"
    )
    echo(f"  fault: robot B seized at t={kill_at:.1f}s, added back at t={revive_at:.1f}s")
    sim.run(until, kill={"B": kill_at}, revive={"B": revive_at})

    takeover = next(p for p in sim.pushes_by("A", after=kill_at) if p.end == RIGHT)
    before = [p for p in sim.pushes_by("A", before=takeover.activated) if p.end == LEFT and p.done]
    cycle_start = (before[-1].done or 0.0) + s.dt
    last = sim.last_broadcast("B", "push-right", before=kill_at)
    first = sim.first_broadcast("B", "push-right", after=cycle_start - 1e-9, before=kill_at)
    expected = predicted_activation(
        s.theta, s.delta_fast, s.delta_slow, s.tau, s.phi, cycle_start, last, first
    )

    echo("\npush log (robot, end, activated, pushing, done):")
    for p in sorted(sim.pushes, key=lambda p: p.activated):
        pushed = "-" if p.pushed is None else f"{p.pushed:6.2f}"
        done = "-" if p.done is None else f"{p.done:6.2f}"
        mark = "  <- A takes over the right end" if p is takeover else ""
        echo(f"  {p.robot}  {p.end:5s}  {p.activated:6.2f}  {pushed}  {done}{mark}")

    ok_takeover = abs(takeover.activated - expected) <= 2 * s.dt

    phases = [
        ("before the fault", 0.0, kill_at),
        ("B seized", kill_at, revive_at),
        ("B back", revive_at + 30.0, until),
    ]
    echo("\nreport")
    for label, lo, hi in phases:
        counts = {
            r: {e: len([p for p in sim.pushes_by(r, lo, hi) if p.end == e]) for e in (LEFT, RIGHT)}
            for r in ("A", "B")
        }
        echo(
            f"  {label:17s} A pushed left {counts['A'][LEFT]:2d} right {counts['A'][RIGHT]:2d};"
            f"  B pushed left {counts['B'][LEFT]:2d} right {counts['B'][RIGHT]:2d}"
        )
    echo(
        f"  takeover: A needed push-right from t={cycle_start:.2f}s and activated it at "
        f"t={takeover.activated:.2f}s ({takeover.activated - kill_at:.2f}s after the fault); "
        f"predicted from θ, δ_slow, δ_fast, τ, φ: t={expected:.2f}s -> "
        f"{'as predicted' if ok_takeover else 'NOT as predicted'}"
    )
    back = sim.pushes_by("A", after=revive_at + 30.0)
    one_end = bool(back) and {p.end for p in back} == {LEFT}
    echo(f"  after B is back, A pushes one end only: {'yes' if one_end else 'no'}")
    ok = ok_takeover and one_end
    echo(f"result: {'PASS' if ok else 'FAIL'}")
    return ok
