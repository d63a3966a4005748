"""The world as the radio (alliance_net.radio): what each receiver hears, when, in which
order, under the transport faults, decided by the same pure functions the buses use."""

from __future__ import annotations

from alliance_net.faults import FaultInjector, Origin
from alliance_net.messages import Activity, FaultDirective, MissionEvent, Scope
from alliance_net.radio import Radio

TEAM = ("a", "b", "c")


def claim(robot: str, t: float, seq: int = 1) -> Activity:
    return Activity(robot=robot, task="t", behavior_set="t", seq=seq, sim_time=t)


def test_a_broadcast_reaches_every_teammate_once_at_its_next_frame_in_one_order() -> None:
    radio = Radio()
    ev = MissionEvent(robot="a", kind="done", seq=2, sim_time=0.1)
    # sent in this order: c at 0.1, a's event at 0.1, a's claim at 0.1, b at 0.0
    radio.send("c", claim("c", 0.1), 0.1, TEAM, now=0.0)
    radio.send("a", ev, 0.1, TEAM, now=0.0)
    radio.send("a", claim("a", 0.1), 0.1, TEAM, now=0.0)
    radio.send("b", claim("b", 0.0), 0.0, TEAM, now=0.0)
    got = radio.deliver("c", 0.2)
    # sent sim time, sender, activity before event
    assert [(m.robot, type(m).__name__) for m in got] == [
        ("b", "Activity"),
        ("a", "Activity"),
        ("a", "MissionEvent"),
    ]
    assert radio.deliver("c", 0.3) == ()  # once
    assert [m.robot for m in radio.deliver("a", 0.2)] == ["b", "c"]  # not its own


def test_nothing_is_delivered_before_it_is_due() -> None:
    radio = Radio()
    radio.send("a", claim("a", 0.5), 0.5, TEAM, now=0.0)
    assert radio.deliver("b", 0.4) == ()
    assert len(radio.deliver("b", 0.5)) == 1


def test_loss_is_the_fault_layers_decision_for_each_receiver_sender_and_number() -> None:
    """The radio drops exactly what the receiver's own fault layer would drop for the same
    stamps: the decisions are one function, wherever they are made."""
    drop = FaultDirective(
        id="loss", kind="drop", probability=0.5, seed=7, scope=Scope(keys="robot/*/activity")
    )
    radio = Radio()
    radio.apply(drop, now=0.0)
    reference = FaultInjector("b")
    reference.apply(drop, now=0.0)
    expected = []
    for n in range(1, 201):
        t = n * 0.1
        radio.send("a", claim("a", t, n), t, ("b",), now=1.0)
        copies = reference.plan("robot/a/activity", "a", 1.0, Origin("a", n, t), lockstep=True)
        if copies:
            expected.append(n)
    got = [m.seq for m in radio.deliver("b", 100.0)]
    assert got == expected
    assert 60 < len(got) < 140  # about half
    assert radio.counters["lost_to_faults"] == 200 - len(got)


def test_a_delay_counts_sim_seconds_and_a_partition_cuts_between_groups() -> None:
    radio = Radio()
    late = FaultDirective(id="late", kind="delay", delay=2.0, time="sim")
    radio.apply(late, now=0.0)
    radio.send("a", claim("a", 1.0), 1.0, TEAM, now=0.0)
    assert radio.deliver("b", 2.9) == ()
    assert len(radio.deliver("b", 3.0)) == 1
    assert len(radio.deliver("c", 3.0)) == 1
    radio.heal(("late",))
    cut = FaultDirective(id="cut", kind="partition", groups=(("a", "b"), ("c",)))
    radio.apply(cut, now=0.0)
    radio.send("a", claim("a", 4.0, 2), 4.0, TEAM, now=0.0)
    assert len(radio.deliver("b", 4.1)) == 1
    assert radio.deliver("c", 4.1) == ()
    radio.heal()
    radio.send("a", claim("a", 5.0, 3), 5.0, TEAM, now=0.0)
    assert len(radio.deliver("c", 5.1)) == 1  # healed


def test_a_fault_reaches_receivers_the_radio_meets_only_later() -> None:
    radio = Radio()
    radio.apply(FaultDirective(id="all", kind="drop", probability=1.0), now=0.0)
    radio.send("a", claim("a", 0.1), 0.1, ("new",), now=0.5)
    assert radio.deliver("new", 1.0) == ()


def test_range_forget_and_a_cap_on_what_waits() -> None:
    radio = Radio(range_m=2.0, max_waiting=3)
    where = {"a": (0.0, 0.0), "b": (1.5, 0.0), "c": (3.0, 0.0)}
    radio.send("a", claim("a", 0.1), 0.1, TEAM, now=0.0, where=where)
    assert len(radio.deliver("b", 0.2)) == 1
    assert radio.deliver("c", 0.2) == ()
    assert radio.counters["out_of_range"] == 1
    for n in range(5):
        radio.send("a", claim("a", 0.3, n), 0.3, ("b",), now=0.0)
    assert radio.waiting("b") == 3 and radio.counters["overflow"] == 2
    radio.forget("b")
    assert radio.deliver("b", 1.0) == ()
