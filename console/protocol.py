"""What a browser may send over the console's WebSocket, checked before anything acts on it.

One JSON object per message, at most ``max_bytes``: ``{"type": "set_role", "track_id": 3,
"role": "guard"}`` (roles: guard, intruder, robot, clear) or ``{"type": "events", "since": t,
"until": t}`` (wall-clock seconds). Anything else raises :class:`ProtocolError` with the reason
the page shows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from darkpath.schemas.models import Role

ROLE_CHOICES: dict[str, Role] = {"guard": "guard", "intruder": "intruder", "robot": "robot",
                                 "clear": "unknown"}


class ProtocolError(ValueError):
    """A message the console refuses; ``str()`` says why."""


@dataclass(frozen=True)
class SetRole:
    track_id: int
    role: Role  # "unknown" clears the override


@dataclass(frozen=True)
class EventsQuery:
    since: float | None
    until: float | None
    limit: int


ClientMessage = SetRole | EventsQuery


def _int(obj: dict[str, Any], name: str) -> int:
    v = obj.get(name)
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**63:
        raise ProtocolError(f"{name} must be a non-negative integer")
    return v


def _time(obj: dict[str, Any], name: str) -> float | None:
    v = obj.get(name)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or abs(v) > 1e12:
        raise ProtocolError(f"{name} must be a time in seconds or null")
    return float(v)


def parse(raw: str | bytes, max_bytes: int) -> ClientMessage:
    """The message in ``raw`` or ProtocolError."""
    size = len(raw.encode() if isinstance(raw, str) else raw)
    if size > max_bytes:
        raise ProtocolError(f"message of {size} bytes is over the limit of {max_bytes}")
    try:
        obj = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError("a message must be a JSON object")
    kind = obj.get("type")
    if kind == "set_role":
        extra = set(obj) - {"type", "track_id", "role"}
        if extra:
            raise ProtocolError(f"set_role: unknown fields {sorted(extra)}")
        role = obj.get("role")
        if role not in ROLE_CHOICES:
            raise ProtocolError(f"role must be one of {', '.join(ROLE_CHOICES)}")
        return SetRole(_int(obj, "track_id"), ROLE_CHOICES[role])
    if kind == "events":
        extra = set(obj) - {"type", "since", "until", "limit"}
        if extra:
            raise ProtocolError(f"events: unknown fields {sorted(extra)}")
        limit = obj.get("limit", 200)
        if isinstance(limit, bool) or not isinstance(limit, int) or not 1 <= limit <= 1000:
            raise ProtocolError("limit must be an integer from 1 to 1000")
        return EventsQuery(_time(obj, "since"), _time(obj, "until"), limit)
    raise ProtocolError(f"unknown message type {kind!r} (set_role or events)")
