"""numpy arrays on the wire: ``{"dtype": "<f8", "shape": [...], "data": <bytes>}``."""

from __future__ import annotations

from typing import Any

import numpy as np

_MAX_NDIM = 8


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
    if dtype.itemsize > 8:
        raise ValueError(f"dtype {dtype_s!r} is wider than 64 bits")
    count = 1
    for s in shape:
        count *= s
    if count * dtype.itemsize != len(data):
        raise ValueError(
            f"array of shape {tuple(shape)} and dtype {dtype_s} needs {count * dtype.itemsize} "
            f"bytes, got {len(data)}"
        )
    return np.frombuffer(bytes(data), dtype=dtype).reshape(shape).copy()
