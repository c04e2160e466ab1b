"""The event history: alerts raised and cleared, verdicts, role changes, robot goals, service
restarts, in one SQLite file (WAL: a crash loses nothing committed; one writer, any readers).

Each event has a wall-clock time, a kind, an optional track, a JSON body and an optional
snapshot (the console's view of the site at that moment, JSON). Older than the retention
period is deleted on insert (at most once a minute) and on open.
"""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KINDS = ("alert_raised", "alert_cleared", "verdict", "role", "goal", "service", "refused")
PRUNE_EVERY_S = 60.0

_SCHEMA = """
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    wall REAL NOT NULL,
    site TEXT NOT NULL,
    kind TEXT NOT NULL,
    track_id INTEGER,
    body TEXT NOT NULL,
    snapshot TEXT
);
CREATE INDEX IF NOT EXISTS events_wall ON events (wall);
"""


@dataclass(frozen=True)
class Event:
    id: int
    wall: float
    site: str
    kind: str
    track_id: int | None
    body: dict[str, Any]
    has_snapshot: bool

    def row(self) -> dict[str, Any]:
        return {"id": self.id, "wall": self.wall, "site": self.site, "kind": self.kind,
                "track_id": self.track_id, "body": self.body, "has_snapshot": self.has_snapshot}


class EventStore:
    """One writer (the console); ``readonly=True`` for `darkpath events`."""

    def __init__(self, path: Path, retention_s: float, readonly: bool = False) -> None:
        self.path = Path(path)
        self.retention_s = retention_s
        if readonly:
            if not self.path.is_file():
                raise FileNotFoundError(f"{self.path}: no event history yet (the console writes it)")
            self.db = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, check_same_thread=False)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(self.path, check_same_thread=False)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(_SCHEMA)
            self.prune()
        self._pruned = time.time()

    def add(self, site: str, kind: str, body: dict[str, Any], track_id: int | None = None,
            snapshot: dict[str, Any] | None = None, wall: float | None = None) -> int:
        if kind not in KINDS:
            raise ValueError(f"event kind {kind!r} is not one of {KINDS}")
        now = time.time() if wall is None else wall
        with self.db:
            cur = self.db.execute(
                "INSERT INTO events (wall, site, kind, track_id, body, snapshot) VALUES (?, ?, ?, ?, ?, ?)",
                (now, site, kind, track_id, json.dumps(body),
                 None if snapshot is None else json.dumps(snapshot)))
        if now - self._pruned > PRUNE_EVERY_S:
            self.prune(now)
        return int(cur.lastrowid or 0)

    def prune(self, now: float | None = None) -> int:
        now = time.time() if now is None else now
        self._pruned = now
        with self.db:
            return self.db.execute("DELETE FROM events WHERE wall < ?", (now - self.retention_s,)).rowcount

    def query(self, since: float | None = None, until: float | None = None, limit: int = 200,
              kinds: tuple[str, ...] | None = None) -> list[Event]:
        """Newest first."""
        sql = "SELECT id, wall, site, kind, track_id, body, snapshot IS NOT NULL FROM events WHERE 1=1"
        args: list[Any] = []
        if since is not None:
            sql += " AND wall >= ?"
            args.append(since)
        if until is not None:
            sql += " AND wall <= ?"
            args.append(until)
        if kinds:
            sql += f" AND kind IN ({','.join('?' * len(kinds))})"
            args.extend(kinds)
        sql += " ORDER BY wall DESC, id DESC LIMIT ?"
        args.append(int(limit))
        rows = self.db.execute(sql, args).fetchall()
        return [Event(i, w, s, k, t, json.loads(b), bool(h)) for i, w, s, k, t, b, h in rows]

    def snapshot(self, event_id: int) -> dict[str, Any] | None:
        row = self.db.execute("SELECT snapshot FROM events WHERE id = ?", (int(event_id),)).fetchone()
        return None if row is None or row[0] is None else json.loads(row[0])

    def close(self) -> None:
        self.db.close()
