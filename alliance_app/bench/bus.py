"""Latency and throughput of the Zenoh bus between two processes on loopback.

The sender (this process) publishes :class:`Activity` messages of about 100 bytes whose
``sim_time`` carries the send instant on the machine's monotonic clock (shared by all
processes), so the receiver measures one-way latency directly. Latency is measured at
a paced 1,000 messages/s; throughput with the sender publishing as fast as it can, from
the first message the receiver sees to the last. Each is done with the fault layer on
(no fault active: every message passes through the injector) and off, peer to peer; and
once more with both processes clients of a Zenoh router (``alliance router``, a third
process), the topology of a fleet across machines.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec

from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig, free_tcp_endpoint, with_keys
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.codec import encode
from alliance_net.keys import Keys
from alliance_net.messages import Activity
from alliance_net.waiting import wait_listening

LATENCY_MESSAGES = 3000
THROUGHPUT_MESSAGES = 100_000


def _message(seq: int, sent: float) -> Activity:
    return Activity(
        robot="r1", task="task-a", behavior_set="task-a", seq=seq, sim_time=sent, since=1.0
    )


KEYS: dict[str, str] = {}
"""The credentials folder of the TLS runs (made once per benchmark), when there is one."""


def _config(
    endpoint: str, faults: bool, router: bool, listening: bool, keys: str = ""
) -> BusConfig:
    if router:
        c = BusConfig(mode="client", listen=(), connect=(endpoint,), faults=faults)
    elif listening:
        c = BusConfig(listen=(endpoint,), faults=faults)
    else:
        c = BusConfig(connect=(endpoint,), faults=faults)
    # under the fleet's access control the receiver is its recorder, the sender its agent r1
    return with_keys(c, keys, "recorder" if listening else "agent-r1") if keys else c


TLS_FLEET = "benchtls"
"""The fleet name of the runs with mutual TLS and access control (its keys name it)."""


def _rx(tls: str) -> Member:
    return Member("recorder", "recorder") if tls else Member("bench", "rx")


def receiver(
    fleet: str, listen: str, faults: bool, expect: int, router: bool = False, tls: str = ""
) -> dict[str, Any]:
    keys = Keys(fleet)
    config = _config(listen, faults, router, listening=True, keys=tls)
    bus = ZenohBus(keys, _rx(tls), config)
    latencies: list[float] = []
    first = last = 0.0
    count = 0

    def on_activity(_key: str, m: Activity, _sender: str) -> None:
        nonlocal first, last, count
        now = time.monotonic()
        if m.seq < 0:  # a probe while the sender waits for the route
            return
        if count == 0:
            first = now
        last = now
        count += 1
        latencies.append(now - m.sim_time)

    bus.subscribe(keys.activity("r1"), Activity, on_activity)
    bus.declare_alive()
    print(json.dumps({"ready": True}), flush=True)
    deadline = time.monotonic() + 120.0
    while count < expect and time.monotonic() < deadline:
        bus.dispatch(0.05)
        if count and time.monotonic() - last > 5.0:
            break  # the sender is done; some were lost
    bus.close()
    return {"count": count, "latencies": latencies, "span": last - first}


def _sender(
    fleet: str, connect: str, faults: bool, router: bool = False, tls: str = ""
) -> ZenohBus:
    keys = Keys(fleet)
    config = _config(connect, faults, router, listening=False, keys=tls)
    bus = ZenohBus(keys, Member("agent", "r1") if tls else Member("bench", "tx"), config)
    bus.watch_members()
    deadline = time.monotonic() + 30.0
    rx = _rx(tls)
    while (rx.role, rx.id) not in bus.members():
        if time.monotonic() > deadline:
            raise RuntimeError("the receiver never appeared")
        bus.dispatch(0.05)
    # one probe route warm-up: the receiver ignores negative sequence numbers
    for _ in range(50):
        bus.publish(keys.activity("r1"), _message(-1, time.monotonic()))
    time.sleep(0.2)
    return bus


def _spawn_receiver(
    fleet: str, listen: str, faults: bool, expect: int, router: bool = False, tls: str = ""
) -> subprocess.Popen[str]:
    args = [sys.executable, "-m", "alliance_app.bench.bus", "--receiver", "--fleet", fleet]
    args += ["--listen", listen, "--expect", str(expect)]
    args += [] if faults else ["--no-faults"]
    args += ["--router"] if router else []
    args += ["--tls", tls] if tls else []
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line or not json.loads(line).get("ready"):
        proc.kill()
        raise RuntimeError("the receiver did not start")
    return proc


def _finish(proc: subprocess.Popen[str]) -> dict[str, Any]:
    out, _ = proc.communicate(timeout=180)
    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result


def _start_router(tls: str = "") -> tuple[subprocess.Popen[bytes], str]:
    """An ``alliance router`` on a free loopback port, once it accepts connections."""
    endpoint = free_tcp_endpoint()
    if tls:
        endpoint = "tls/" + endpoint.removeprefix("tcp/")
    proc = subprocess.Popen(
        [sys.executable, "-m", "alliance_app", "router", "--listen", endpoint]
        + (["--keys", tls] if tls else []),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    if wait_listening(endpoint, 30.0):
        return proc, endpoint
    proc.kill()
    raise RuntimeError("the router did not start")


def measure(faults: bool, router: bool = False, tls: str = "") -> dict[str, float]:
    routers: list[subprocess.Popen[bytes]] = []

    def endpoint_for_run() -> str:
        if not router:
            return free_tcp_endpoint()
        proc, endpoint = _start_router(tls)
        routers.append(proc)
        return endpoint

    try:
        return _measure(faults, router, endpoint_for_run, tls)
    finally:
        for proc in routers:
            proc.terminate()
            proc.wait(10)


def _measure(
    faults: bool, router: bool, endpoint_for_run: Callable[[], str], tls: str = ""
) -> dict[str, float]:
    # latency, paced
    fleet = TLS_FLEET if tls else f"bench-{uuid.uuid4().hex[:8]}"
    endpoint = endpoint_for_run()
    proc = _spawn_receiver(fleet, endpoint, faults, LATENCY_MESSAGES, router, tls)
    bus = _sender(fleet, endpoint, faults, router, tls)
    key = bus.keys.activity("r1")
    period = 0.001
    next_at = time.monotonic()
    for seq in range(LATENCY_MESSAGES):
        while time.monotonic() < next_at:
            pass
        bus.publish(key, _message(seq, time.monotonic()))
        next_at += period
    lat = _finish(proc)
    bus.close()
    # throughput, flat out
    fleet = TLS_FLEET if tls else f"bench-{uuid.uuid4().hex[:8]}"
    endpoint = endpoint_for_run()
    proc = _spawn_receiver(fleet, endpoint, faults, THROUGHPUT_MESSAGES, router, tls)
    bus = _sender(fleet, endpoint, faults, router, tls)
    key = bus.keys.activity("r1")
    for seq in range(THROUGHPUT_MESSAGES):
        bus.publish(key, _message(seq, time.monotonic()))
    thr = _finish(proc)
    bus.close()
    ls = sorted(lat["latencies"])
    return {
        "median_us": 1e6 * statistics.median(ls),
        "p99_us": 1e6 * ls[int(0.99 * (len(ls) - 1))],
        "lat_count": lat["count"],
        "rate": thr["count"] / thr["span"] if thr["span"] > 0 else 0.0,
        "thr_count": thr["count"],
    }


def run(echo: Callable[[str], None] = print, repeats: int = 3) -> float:
    size = len(encode(_message(LATENCY_MESSAGES, time.monotonic())))
    echo(f"bus: two processes on loopback, Zenoh peer to peer, {size}-byte activity messages")
    echo(f"  (median of {repeats} alternating runs per mode; the two processes share the cores)")
    runs: dict[bool, list[dict[str, float]]] = {False: [], True: []}
    for _ in range(repeats):
        for faults in (False, True):
            runs[faults].append(measure(faults))
    results = {}
    for faults in (False, True):
        r = {k: statistics.median(x[k] for x in runs[faults]) for k in runs[faults][0]}
        results[faults] = r
        label = "fault layer on " if faults else "fault layer off"
        echo(
            f"  {label}: latency median {r['median_us']:7.1f} us  p99 {r['p99_us']:7.1f} us"
            f"  ({int(r['lat_count'])}/{LATENCY_MESSAGES} at 1 kHz);"
            f"  throughput {r['rate']:9.0f} msg/s ({int(r['thr_count'])}/{THROUGHPUT_MESSAGES})"
        )
    on, off = results[True], results[False]
    echo(
        f"  fault layer overhead: latency {100 * (on['median_us'] / off['median_us'] - 1):+.1f} %,"
        f" throughput {100 * (1 - on['rate'] / off['rate']):+.1f} % lower"
    )
    via = [measure(True, router=True) for _ in range(repeats)]
    r = {k: statistics.median(x[k] for x in via) for k in via[0]}
    echo(
        f"  through a router (both clients, fault layer on): latency median"
        f" {r['median_us']:7.1f} us  p99 {r['p99_us']:7.1f} us"
        f"  ({int(r['lat_count'])}/{LATENCY_MESSAGES});  throughput {r['rate']:9.0f} msg/s"
        f" ({int(r['thr_count'])}/{THROUGHPUT_MESSAGES})"
    )
    echo(
        f"  router against peer to peer: latency x{r['median_us'] / on['median_us']:.2f},"
        f" throughput x{r['rate'] / on['rate']:.2f}"
    )
    import tempfile

    from alliance_net.bus.credentials import make_fleet_keys

    with tempfile.TemporaryDirectory() as folder:
        make_fleet_keys(Path(folder), TLS_FLEET, ["r1"])
        sec = [measure(True, router=True, tls=folder) for _ in range(repeats)]
    t = {k: statistics.median(x[k] for x in sec) for k in sec[0]}
    echo(
        "  through a router with mutual TLS and access control:"
        f" latency median {t['median_us']:7.1f} us  p99 {t['p99_us']:7.1f} us"
        f"  ({int(t['lat_count'])}/{LATENCY_MESSAGES});"
        f"  throughput {t['rate']:9.0f} msg/s ({int(t['thr_count'])}/{THROUGHPUT_MESSAGES})"
    )
    echo(
        "  TLS and access control against open peer to peer:"
        f" latency x{t['median_us'] / on['median_us']:.2f},"
        f" throughput x{t['rate'] / on['rate']:.2f}"
    )
    for label, key in (("a broadcast key (waits)", "activity"), ("a frame key (drops)", "sense")):
        held = frozen_hold(key)
        echo(
            f"  a frozen subscriber (SIGSTOP, still a member) and 2000 x 64 KB on {label}:"
            f" the publisher held {held:.2f} s"
        )
    echo(f"bus latency median: {on['median_us']:.1f} us")
    return float(on["median_us"])


FROZEN_SUBSCRIBER = """
import sys, time
from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.keys import Keys
bus = ZenohBus(Keys(sys.argv[1]), Member("agent", "slow"),
               BusConfig(connect=(sys.argv[2],), lease_ms=120000))
got = []
bus.subscribe_raw(Keys(sys.argv[1]).key("**"), lambda k, p, s: got.append(k))
while not got:
    bus.dispatch(0.1)
print("receiving", flush=True)
while True:
    time.sleep(1)
"""


def frozen_hold(kind: str, messages: int = 2000, size: int = 65536) -> float:
    """Wall seconds a publisher takes to send ``messages`` of ``size`` bytes on a key of
    ``kind`` (``activity``: one that waits when congested; ``sense``: one that drops) to a
    subscriber frozen by SIGSTOP whose lease (120 s) keeps it a member."""
    import select
    import signal

    keys = Keys(f"bench-frozen-{os.getpid()}")
    endpoint = free_tcp_endpoint()
    pub = ZenohBus(keys, Member("world", "world"), BusConfig(listen=(endpoint,), lease_ms=120000))
    sub = subprocess.Popen(
        [sys.executable, "-c", FROZEN_SUBSCRIBER, keys.fleet, endpoint],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert sub.stdout is not None
        deadline = time.monotonic() + 30
        while not select.select([sub.stdout], [], [], 0.1)[0]:
            if time.monotonic() > deadline:
                raise RuntimeError("the frozen subscriber never received")
            pub.publish_raw(keys.sense("slow"), b"hello")
        sub.stdout.readline()
        os.kill(sub.pid, signal.SIGSTOP)
        key = keys.activity("slow") if kind == "activity" else keys.sense("slow")
        payload = b"x" * size
        start = time.monotonic()
        for _ in range(messages):
            pub.publish_raw(key, payload)
        return time.monotonic() - start
    finally:
        os.kill(sub.pid, signal.SIGKILL)
        sub.wait(10)
        if sub.stdout is not None:
            sub.stdout.close()
        pub.close()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--receiver", action="store_true")
    p.add_argument("--fleet")
    p.add_argument("--listen")
    p.add_argument("--expect", type=int, default=0)
    p.add_argument("--no-faults", action="store_true")
    p.add_argument("--router", action="store_true")
    p.add_argument("--tls", default="")
    ns = p.parse_args()
    if ns.receiver:
        result = receiver(ns.fleet, ns.listen, not ns.no_faults, ns.expect, ns.router, ns.tls)
        sys.stdout.write(msgspec.json.encode(result).decode() + "\n")
    else:
        run()


if __name__ == "__main__":
    main()
