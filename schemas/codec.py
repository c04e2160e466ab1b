"""msgpack codec for the wire messages.

Envelope: ``{"v": SCHEMA_VERSION, "kind": <message kind>, "data": <model fields>}``; numpy
arrays inside ``data`` are ``{"dtype": "<f8", "shape": [...], "data": <bytes>}``.

``decode`` raises :class:`DecodeError` for anything malformed — bad msgpack, a wrong version,
an unknown kind, a field that fails validation — and nothing else.
"""

from __future__ import annotations

from typing import Any, TypeVar, overload

import msgpack
import numpy as np
from pydantic import ValidationError

from darkpath.schemas.arrays import array_to_wire
from darkpath.schemas.models import MESSAGE_TYPES, SCHEMA_VERSION, Message

M = TypeVar("M", bound=Message)


class DecodeError(ValueError):
    """A payload that is not a valid darkpath message; the message says why."""


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return array_to_wire(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot encode {type(obj).__name__}")


def encode(message: Message) -> bytes:
    """A message as msgpack bytes, with its kind and the schema version."""
    body = {"v": SCHEMA_VERSION, "kind": message.kind, "data": message.model_dump(mode="python")}
    return msgpack.packb(body, default=_default, use_bin_type=True)


@overload
def decode(payload: bytes | bytearray | memoryview, expect: type[M]) -> M: ...
@overload
def decode(payload: bytes | bytearray | memoryview, expect: None = None) -> Message: ...
def decode(payload: bytes | bytearray | memoryview, expect: type[M] | None = None) -> M | Message:
    """Parse and validate a payload; ``expect`` restricts the accepted message type."""
    try:
        body = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=False)
    except Exception as exc:
        raise DecodeError(f"not valid msgpack: {type(exc).__name__}: {exc}") from None
    if not isinstance(body, dict):
        raise DecodeError(f"envelope must be a map, got {type(body).__name__}")
    version = body.get("v")
    if version != SCHEMA_VERSION:
        raise DecodeError(f"schema version {version!r} is not {SCHEMA_VERSION}")
    kind = body.get("kind")
    cls = MESSAGE_TYPES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise DecodeError(f"unknown message kind {kind!r}")
    if expect is not None and cls is not expect:
        raise DecodeError(f"expected a {expect.kind!r} message, got {kind!r}")
    data = body.get("data")
    if not isinstance(data, dict):
        raise DecodeError(f"{kind}: data must be a map")
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ())) or "<message>"
        raise DecodeError(f"{kind}: {where}: {first.get('msg')}") from None
    except Exception as exc:
        raise DecodeError(f"{kind}: {type(exc).__name__}: {exc}") from None
