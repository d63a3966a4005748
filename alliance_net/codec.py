"""Encoding and decoding of wire messages: one prebuilt decoder per message type.

A payload that does not decode (garbage, truncated, another schema version, wrong
types, too large) is counted against its key kind and dropped; decoding never raises
into the caller.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Generic, TypeVar

import msgspec

from alliance_net.messages import Message

M = TypeVar("M", bound=Message)

MAX_PAYLOAD = 1 << 20
"""Largest payload any decoder accepts (bytes); a larger one is dropped unread."""

_encoder = msgspec.msgpack.Encoder()


def encode(message: Message) -> bytes:
    return _encoder.encode(message)


class Decoder(Generic[M]):
    """Decodes payloads of one message type, or of one tagged union of message types
    (what :mod:`alliance_net.schema` says a key carries); counts what it had to drop, by
    reason."""

    __slots__ = ("_decoder", "dropped", "max_size", "type")

    def __init__(self, type_: type[M] | Any, max_size: int = MAX_PAYLOAD) -> None:
        self.type = type_
        self.max_size = max_size
        self._decoder: msgspec.msgpack.Decoder[M] = msgspec.msgpack.Decoder(type_)
        self.dropped: Counter[str] = Counter()

    def decode(self, payload: bytes | bytearray | memoryview) -> M | None:
        if len(payload) > self.max_size:
            self.dropped["oversize"] += 1
            return None
        try:
            return self._decoder.decode(payload)
        except msgspec.ValidationError:
            self.dropped["invalid"] += 1
        except msgspec.DecodeError:
            self.dropped["malformed"] += 1
        except Exception:  # a decoder must never raise into a control loop
            self.dropped["error"] += 1
        return None

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())
