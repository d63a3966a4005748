"""The command line, run as a user runs it: a fresh interpreter per command."""

from __future__ import annotations

import re
import subprocess
import sys


def alliance(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "alliance_app", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_missions_lists_each_mission_with_its_robot_types_and_scenarios() -> None:
    out = alliance("missions")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert text.startswith("area_watch:")  # in order of name
    assert "\nbaton_passing:" in text and "\nbox_pushing:" in text
    assert "robot type R-2: robots r2-left, r2-right" in text
    assert "robot type Genghis-II: robots genghis" in text
    assert "box_seize" in text and "box_partition" in text


def test_an_unknown_world_is_one_line_naming_the_shipped_ones() -> None:
    out = alliance("world", "no_such_world", "--fleet", "t-cli-world")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: world 'no_such_world': $: one of the shipped worlds ['area_watch', 'baton_pair', 'baton_passing', 'box_pushing', 'hazardous_waste', 'patrol']"
    ]


def test_bench_decision_prints_the_figure_last() -> None:
    out = alliance("bench", "decision")
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    m = re.fullmatch(r"decision tick: (\d+\.\d) us", last)
    assert m is not None, last
    assert float(m.group(1)) > 0.0


def test_a_bad_endpoint_is_one_line_naming_the_option() -> None:
    for args, expected in (
        (("--listen", "bogus/x"), "error: --listen 'bogus/x': expected <protocol>/<address>"),
        (("--connect", "tcp/127.0.0.1:99999"), "error: --connect 'tcp/127.0.0.1:99999'"),
        (("--connect", "tcp/nohost"), "error: --connect 'tcp/nohost': expected tcp/<host>:<port>"),
    ):
        out = alliance("world", "box_pushing", "--fleet", "t-cli-endpoint", *args)
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(expected), lines


def test_a_port_in_use_is_one_line() -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        out = alliance(
            "world", "box_pushing", "--fleet", "t-cli-port", "--listen", f"tcp/127.0.0.1:{port}"
        )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot open the Zenoh session" in lines[0], lines
    assert "Address already in use" in lines[0]


def test_an_unreachable_endpoint_is_reported_while_zenoh_keeps_trying() -> None:
    import os
    import selectors
    import signal
    import time

    from alliance_net.bus.config import free_tcp_endpoint

    endpoint = free_tcp_endpoint()  # nothing listens there
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "alliance_app", "agent", "box_pushing"),
            *("--robot", "r2-left", "--fleet", "t-cli-unreachable", "--connect", endpoint),
        ],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    assert proc.stderr is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    seen = ""
    deadline = time.monotonic() + 120.0
    try:
        while "cannot reach" not in seen and time.monotonic() < deadline:
            if sel.select(timeout=1.0):
                seen += proc.stderr.readline()
            assert proc.poll() is None, seen
        assert f"cannot reach {endpoint}" in seen and "still trying" in seen, seen
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
        proc.stderr.close()
