"""msgpack codec for the wire messages.

Envelope: ``{"v": SCHEMA_VERSION, "kind": <message kind>, "data": <model fields>}``; numpy
arrays inside ``data`` are ``{"dtype": "<f8", "shape": [...], "data": <bytes>}``.

``decode`` raises :class:`DecodeError` for anything malformed — bad msgpack, a wrong version,
an unknown kind, a field that fails validation — and nothing else.
"""

from __future__ import annotations

from typing import Any, TypeVar

import msgpack
import numpy as np
from pydantic import ValidationError

from schemas.models import MESSAGE_TYPES, SCHEMA_VERSION, Message

M = TypeVar("M", bound=Message)

_MAX_NDIM = 8


class DecodeError(ValueError):
    """A payload that is not a valid darkpath message; the message says why."""


def array_to_wire(arr: np.ndarray) -> dict[str, Any]:
    arr = np.ascontiguousarray(arr)
    if arr.dtype.byteorder == ">":
        arr = arr.astype(arr.dtype.newbyteorder("<"))
    return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}


def array_from_wire(obj: dict[str, Any]) -> np.ndarray:
    """Inverse of :func:`array_to_wire`; raises ValueError on anything inconsistent."""
    dtype_s, shape, data = obj.get("dtype"), obj.get("shape"), obj.get("data")
    if not isinstance(dtype_s, str) or not isinstance(data, (bytes, bytearray)):
        raise ValueError("array needs a dtype string and data bytes")
    if not isinstance(shape, (list, tuple)) or len(shape) > _MAX_NDIM:
        raise ValueError("array shape must be a short list of integers")
    if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape):
        raise ValueError(f"array shape {shape!r} must hold non-negative integers")
    try:
        dtype = np.dtype(dtype_s)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"unknown dtype {dtype_s!r}") from exc
    if dtype.kind not in "biuf" or dtype.fields is not None or dtype.subdtype is not None:
        raise ValueError(f"dtype {dtype_s!r} is not a plain numeric type")
    count = 1
    for s in shape:
        count *= s
    if count * dtype.itemsize != len(data):
        raise ValueError(
            f"array of shape {tuple(shape)} and dtype {dtype_s} needs {count * dtype.itemsize} "
            f"bytes, got {len(data)}"
        )
    return np.frombuffer(bytes(data), dtype=dtype).reshape(shape).copy()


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
