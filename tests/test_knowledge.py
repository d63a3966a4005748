"""Learned knowledge persists between missions; bad files start fresh, loudly."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from alliance_net.core.learning import KNOWLEDGE_SCHEMA, Knowledge
from alliance_net.knowledge import load_knowledge, save_knowledge

K = Knowledge(schema=KNOWLEDGE_SCHEMA, robot="r1", trials={"r2": {"push": [4.0, 5.5]}})


def test_save_then_load_gives_the_same_knowledge(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "r1.json"
    save_knowledge(path, K)
    result = load_knowledge(path, "r1")
    assert result.knowledge == K
    assert result.warning is None
    assert [p.name for p in path.parent.iterdir()] == ["r1.json"]  # no temporary left


def test_missing_file_starts_fresh_quietly(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING):
        result = load_knowledge(tmp_path / "none.json", "r1")
    assert (result.knowledge, result.warning) == (None, None)
    assert not caplog.records


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"{not json", "is not valid JSON"),
        (b"[1, 2, 3]", "no 'schema' field"),
        (b'{"schema": 99, "robot": "r1", "trials": {}}', "has schema 99"),
        (b'{"schema": 1, "robot": "r1", "trials": {"r2": {"push": "fast"}}}', "does not match"),
        (b'{"schema": 1, "robot": "r7", "trials": {}}', "belongs to robot 'r7'"),
        (b"", "is not valid JSON"),
    ],
)
def test_bad_file_warns_and_starts_fresh(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, content: bytes, reason: str
) -> None:
    path = tmp_path / "r1.json"
    path.write_bytes(content)
    with caplog.at_level(logging.WARNING, logger="alliance_net.knowledge"):
        result = load_knowledge(path, "r1")
    assert result.knowledge is None
    assert result.warning is not None and reason in result.warning and str(path) in result.warning
    assert any(reason in r.getMessage() for r in caplog.records)


def test_a_save_that_fails_midway_leaves_the_previous_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "r1.json"
    save_knowledge(path, K)
    good = path.read_bytes()

    def crash(src: str, dst: str) -> None:
        raise OSError("disk pulled out")

    monkeypatch.setattr("alliance_net.knowledge.os.replace", crash)
    bigger = Knowledge(schema=KNOWLEDGE_SCHEMA, robot="r1", trials={"r2": {"push": [1.0] * 5}})
    with pytest.raises(OSError, match="disk pulled out"):
        save_knowledge(path, bigger)
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["r1.json"]
