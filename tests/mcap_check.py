"""Checks of an exported MCAP file, for the export tests: the file's structure (what
``mcap doctor`` checks: the MCAP command line tool is not on a package registry), every
JSON message against its channel's schema, every protobuf message through the decoder its
schema describes.
"""

from __future__ import annotations

import io
import json
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import zstandard
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message as Proto
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    Header,
    Message,
    MessageIndex,
    Schema,
    Statistics,
)

MAGIC = b"\x89MCAP0\r\n"
WELL_KNOWN_PROFILES = ("", "ros1", "ros2")


@dataclass
class Diagnosis:
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def _records(data: bytes, start: int) -> Iterator[tuple[int, int, bytes]]:
    """(offset, opcode, body) of each record from ``start`` to the end of ``data``."""
    at = start
    while at + 9 <= len(data):
        opcode = data[at]
        length = int.from_bytes(data[at + 1 : at + 9], "little")
        yield at, opcode, data[at + 9 : at + 9 + length]
        at += 9 + length


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def doctor(path: Path) -> Diagnosis:
    """The structural checks of ``mcap doctor``, strict message order included: each
    problem as an error, and as a warning what doctor only warns of."""
    d = Diagnosis()
    data = path.read_bytes()
    if not (data.startswith(MAGIC) and data.endswith(MAGIC)):
        d.errors.append("no MCAP magic at the start and the end")
        return d
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    summary_schemas: set[int] = set()
    summary_channels: set[int] = set()
    in_summary = False
    counts: Counter[int] = Counter()
    times: list[int] = []
    last_log = 0
    chunk_channels: dict[int, set[int]] = {}
    chunk_indexes: dict[int, ChunkIndex] = {}
    stats: list[Statistics] = []
    seen_data_end = seen_footer = False

    def schema(s: Schema) -> None:
        if s.id == 0:
            d.errors.append("a schema record with the reserved id 0")
        if not s.encoding and s.data:
            d.errors.append(f"schema {s.id}: data but no encoding")
        before = schemas.get(s.id)
        if before is not None and (before.name, before.encoding, before.data) != (
            s.name,
            s.encoding,
            s.data,
        ):
            d.errors.append(f"two different schema records with id {s.id}")
        if in_summary:
            if before is None:
                d.errors.append(f"schema {s.id} in the summary only")
            summary_schemas.add(s.id)
        else:
            schemas[s.id] = s

    def channel(c: Channel) -> None:
        before = channels.get(c.id)
        if before is not None and (
            before.topic,
            before.schema_id,
            before.message_encoding,
            before.metadata,
        ) != (c.topic, c.schema_id, c.message_encoding, c.metadata):
            d.errors.append(f"two different channel records with id {c.id}")
        if c.schema_id != 0 and c.schema_id not in schemas:
            d.errors.append(f"channel {c.id} ({c.topic}) refers to unknown schema {c.schema_id}")
        if in_summary:
            if before is None:
                d.errors.append(f"channel {c.id} in the summary only")
            summary_channels.add(c.id)
        else:
            channels[c.id] = c

    def message(m: Message) -> None:
        nonlocal last_log
        if m.channel_id not in channels:
            d.errors.append(f"a message on channel {m.channel_id} before its channel record")
        if m.log_time < last_log:
            d.errors.append(f"log time {m.log_time} before the previous one {last_log}")
        last_log = max(last_log, m.log_time)
        counts[m.channel_id] += 1
        times.append(m.log_time)

    def chunk(offset: int, c: Chunk, indexes: dict[int, set[tuple[int, int]]]) -> None:
        if c.compression == "zstd":
            raw = zstandard.ZstdDecompressor().decompress(
                c.data, max_output_size=c.uncompressed_size
            )
        elif c.compression == "":
            raw = c.data
        else:
            d.errors.append(f"chunk at {offset}: compression {c.compression!r} not checked here")
            return
        if len(raw) != c.uncompressed_size:
            d.errors.append(f"chunk at {offset}: uncompressed size {len(raw)} != its record's")
            return
        if c.uncompressed_crc and zlib.crc32(raw) != c.uncompressed_crc:
            d.errors.append(f"chunk at {offset}: CRC mismatch")
            return
        in_chunk: list[int] = []
        referenced: set[int] = set()
        for at, opcode, body in _records(raw, 0):
            if opcode == 0x03:
                schema(Schema.read(_stream(body)))
            elif opcode == 0x04:
                channel(Channel.read(_stream(body)))
            elif opcode == 0x05:
                m = Message.read(_stream(body), len(body))
                message(m)
                referenced.add(m.channel_id)
                in_chunk.append(m.log_time)
                index = indexes.get(m.channel_id)
                if index is None:
                    d.warnings.append(f"chunk at {offset}: no message index for {m.channel_id}")
                elif (m.log_time, at) not in index:
                    d.errors.append(f"chunk at {offset}: no index entry for the message at {at}")
            else:
                d.errors.append(f"chunk at {offset}: a record of opcode {opcode} in a chunk")
        if in_chunk and (min(in_chunk), max(in_chunk)) != (
            c.message_start_time,
            c.message_end_time,
        ):
            d.errors.append(f"chunk at {offset}: start and end times differ from its messages'")
        chunk_channels[offset] = referenced

    header = data[8:]
    if not header or header[0] != 0x01:
        d.errors.append("the first record is not a header")
    pending: tuple[int, Chunk] | None = None
    pending_indexes: dict[int, set[tuple[int, int]]] = {}
    for at, opcode, body in _records(data, 8):
        if opcode != 0x07 and pending is not None:
            chunk(pending[0], pending[1], pending_indexes)
            pending, pending_indexes = None, {}
        if opcode == 0x01:
            h = Header.read(_stream(body))
            if not h.library:
                d.warnings.append("the header names no library")
            if h.profile not in WELL_KNOWN_PROFILES:
                d.warnings.append(f"header profile {h.profile!r} is not a well-known profile")
        elif opcode == 0x03:
            schema(Schema.read(_stream(body)))
        elif opcode == 0x04:
            channel(Channel.read(_stream(body)))
        elif opcode == 0x05:
            d.warnings.append("a message outside a chunk")
            message(Message.read(_stream(body), len(body)))
        elif opcode == 0x06:
            pending = (at, Chunk.read(_stream(body)))
        elif opcode == 0x07:
            index = MessageIndex.read(_stream(body))
            if pending is None:
                d.errors.append("a message index with no chunk before it")
            else:
                pending_indexes[index.channel_id] = set(index.records)
        elif opcode == 0x08:
            ci = ChunkIndex.read(_stream(body))
            if ci.chunk_start_offset in chunk_indexes:
                d.errors.append(f"two chunk indexes for the chunk at {ci.chunk_start_offset}")
            chunk_indexes[ci.chunk_start_offset] = ci
        elif opcode == 0x0B:
            stats.append(Statistics.read(_stream(body)))
        elif opcode == 0x0F:
            seen_data_end = True
            in_summary = True
        elif opcode == 0x02:
            seen_footer = True
    if pending is not None:
        chunk(pending[0], pending[1], pending_indexes)
    if not seen_data_end:
        d.errors.append("no data end record")
    if not seen_footer:
        d.errors.append("no footer record")
    for offset, ci in chunk_indexes.items():
        for cid in chunk_channels.get(offset, set()):
            if cid not in summary_channels:
                d.errors.append(f"channel {cid} of the chunk at {offset} not in the summary")
            sid = channels[cid].schema_id if cid in channels else 0
            if sid and sid not in summary_schemas:
                d.errors.append(f"schema {sid} of the chunk at {offset} not in the summary")
        if offset + 9 > len(data) or data[offset] != 0x06:
            d.errors.append(f"chunk index points to {offset}, where no chunk is")
            continue
        _, _, body = next(_records(data, offset))
        c = Chunk.read(_stream(body))
        if ci.chunk_length != 9 + len(body):
            d.errors.append(f"chunk index {offset}: length mismatch")
        if (c.message_start_time, c.message_end_time) != (
            ci.message_start_time,
            ci.message_end_time,
        ):
            d.errors.append(f"chunk index {offset}: start and end times differ from its chunk's")
        if (c.compression, len(c.data), c.uncompressed_size) != (
            ci.compression,
            ci.compressed_size,
            ci.uncompressed_size,
        ):
            d.errors.append(f"chunk index {offset}: compression or sizes differ from its chunk's")
    if len(stats) > 1:
        d.errors.append("more than one statistics record")
    for s in stats:
        if times and (s.message_start_time, s.message_end_time) != (min(times), max(times)):
            d.errors.append("statistics: start and end times differ from the messages'")
        if s.message_count != len(times):
            d.errors.append(f"statistics: {s.message_count} messages, the file has {len(times)}")
        for cid, n in counts.items():
            if s.channel_message_counts.get(cid) != n:
                d.errors.append(f"statistics: the count of channel {cid} is not {n}")
    return d


def _protobuf_class(schema: Schema) -> type[Proto]:
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


@dataclass
class Checked:
    json: int = 0
    protobuf: int = 0
    violations: list[str] = field(default_factory=list)


def check_messages(path: Path, every: int = 1) -> Checked:
    """Validate the JSON messages (every ``every``-th of each channel, the first always)
    against their channel's schema, and decode every protobuf message with its schema."""
    out = Checked()
    validators: dict[int, Any] = {}
    decoders: dict[int, type[Proto]] = {}
    seen: Counter[int] = Counter()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            n = seen[channel.id]
            seen[channel.id] += 1
            if schema is None:
                continue
            if channel.message_encoding == "json":
                if n % every:
                    continue
                v = validators.get(schema.id)
                if v is None:
                    s = json.loads(schema.data)
                    v = validators[schema.id] = jsonschema.validators.validator_for(s)(s)
                out.json += 1
                for err in v.iter_errors(json.loads(message.data)):
                    where = "/".join(map(str, err.absolute_path))
                    out.violations.append(f"{channel.topic} #{n} {where}: {err.message}")
            elif channel.message_encoding == "protobuf":
                cls = decoders.get(schema.id)
                if cls is None:
                    cls = decoders[schema.id] = _protobuf_class(schema)
                decoded = cls.FromString(message.data)
                if decoded.SerializeToString() != message.data:
                    out.violations.append(f"{channel.topic} #{n}: does not decode back")
                out.protobuf += 1
    return out


def decoded(path: Path, topic: str) -> list[tuple[int, Any]]:
    """Every message of a protobuf topic, decoded: (log time ns, message)."""
    out = []
    cls: type[Proto] | None = None
    with open(path, "rb") as f:
        for schema, _channel, message in make_reader(f).iter_messages(topics=[topic]):
            assert schema is not None
            cls = cls or _protobuf_class(schema)
            out.append((message.log_time, cls.FromString(message.data)))
    return out


def latest_at(path: Path, topic: str, t_ns: int) -> tuple[int, Any] | None:
    """The last message of a protobuf topic at or before ``t_ns``, read as a player that
    seeks there reads it (backwards through the index), decoded."""
    with open(path, "rb") as f:
        for schema, _channel, message in make_reader(f).iter_messages(
            topics=[topic], ending_at=t_ns, reverse=True
        ):
            assert schema is not None
            return message.log_time, _protobuf_class(schema).FromString(message.data)
    return None


def assert_sound_export(run_dir: Path, target: Path, every: int = 1) -> Checked:
    """Export a run and check the file: no structural error (the one warning: the profile
    is this project's own), no message that does not fit its schema."""
    from alliance_app.export import PROFILE, export

    done = export(run_dir, target)
    diagnosis = doctor(target)
    assert diagnosis.errors == [], diagnosis.errors[:10]
    assert diagnosis.warnings == [f"header profile {PROFILE!r} is not a well-known profile"]
    checked = check_messages(target, every=every)
    assert checked.violations == [], checked.violations[:10]
    assert checked.json + checked.protobuf > done.messages // every
    return checked
