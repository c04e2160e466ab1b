"""The console's pure parts: accounts, client protocol, event store, metrics text, view model."""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest

from darkpath.console import protocol
from darkpath.console.accounts import AccountError, authenticate, hash_password, verify_password
from darkpath.console.events import EventStore
from darkpath.console.metrics import prometheus_text
from darkpath.console.view import SiteView
from darkpath.schemas.config import ConsoleUser
from darkpath.schemas.models import ServiceStatus, TrackSet


def test_passwords_are_scrypt_hashed_and_checked() -> None:
    h = hash_password("correct horse", n=2**10)
    assert h.startswith("scrypt$1024$") and "correct" not in h
    assert verify_password(h, "correct horse") and not verify_password(h, "correct hors")
    assert hash_password("correct horse", n=2**10) != h  # salted
    assert not verify_password("plain-text", "plain-text") and not verify_password("scrypt$x$y$z$00$00", "a")
    with pytest.raises(AccountError, match="at least 8"):
        hash_password("short")
    users = {"op": ConsoleUser(role="operator", password_scrypt=h)}
    assert authenticate(users, "op", "correct horse") is users["op"]
    assert authenticate(users, "op", "wrong") is None
    assert authenticate(users, "nobody", "correct horse") is None


@pytest.mark.parametrize(("raw", "why"), [
    ("{", "not JSON"), ("3", "JSON object"),
    ('{"type": "set_role", "track_id": 1.5, "role": "guard"}', "integer"),
    ('{"type": "set_role", "track_id": true, "role": "guard"}', "integer"),
    ('{"type": "set_role", "track_id": 1, "role": "admin"}', "role must be"),
    ('{"type": "set_role", "track_id": 1, "role": "guard", "user": "root"}', "unknown fields"),
    ('{"type": "events", "since": "yesterday"}', "time in seconds"),
    ('{"type": "events", "limit": 0}', "limit"),
    ('{"type": "x" }', "unknown message type"), ('{"pad": "' + "a" * 300 + '"}', "over the limit"),
])
def test_protocol_refuses_with_a_reason(raw: str, why: str) -> None:
    with pytest.raises(protocol.ProtocolError, match=why):
        protocol.parse(raw, 256)


def test_protocol_accepts_roles_and_event_queries() -> None:
    msg = protocol.parse('{"type": "set_role", "track_id": 4, "role": "clear"}', 256)
    assert msg == protocol.SetRole(4, "unknown")
    q = protocol.parse('{"type": "events", "since": 10, "until": null}', 256)
    assert q == protocol.EventsQuery(10.0, None, 200)


def test_event_store_is_wal_survives_reopening_and_forgets_old_events(tmp_path: Path) -> None:
    db = tmp_path / "ev.sqlite"
    now = time.time()
    store = EventStore(db, retention_s=3600)
    assert store.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    store.add("s", "alert_raised", {"score": 0.9}, 3, snapshot={"tracks": []}, wall=now - 3000)
    store.add("s", "role", {"role": "guard"}, 3, wall=now - 60)
    with pytest.raises(ValueError, match="event kind"):
        store.add("s", "nonsense", {})
    store.close()  # a writer gone without a clean shutdown keeps what it committed
    ro = EventStore(db, retention_s=3600, readonly=True)
    rows = ro.query()
    assert [e.kind for e in rows] == ["role", "alert_raised"] and rows[1].has_snapshot
    assert ro.snapshot(rows[1].id) == {"tracks": []} and ro.snapshot(rows[0].id) is None
    assert [e.kind for e in ro.query(since=now - 600)] == ["role"]
    assert [e.kind for e in ro.query(kinds=("alert_raised",))] == ["alert_raised"]
    with pytest.raises(sqlite3.OperationalError):
        ro.db.execute("DELETE FROM events")
    ro.close()
    assert EventStore(db, retention_s=3600).prune(now=now + 1800) == 1  # older than the hour kept
    assert [e.kind for e in EventStore(db, retention_s=3600).query()] == ["role"]
    store = EventStore(db, retention_s=30)  # a shorter retention applies on opening
    assert store.query() == []
    with pytest.raises(FileNotFoundError, match="no event history"):
        EventStore(tmp_path / "none.sqlite", 1.0, readonly=True)


def _status(service: str, uptime: float, **info: float) -> ServiceStatus:
    return ServiceStatus(site="s", service=service, instance="main", t=0.0, uptime_s=uptime,
                         rates={"in.tracks": 50.0}, counters={"invalid": 2, "bridge_dropped": 0},
                         info={**info, "mode": "x"})


def test_metrics_text_is_prometheus_exposition() -> None:
    text = prometheus_text([(_status("fusion", 12.0, cycle_ms=1.5, tracks=3), True),
                            (_status("scorer", 4.0), False)])
    lines = text.splitlines()
    assert 'darkpath_up{site="s",service="scorer",instance="main"} 0' in lines
    assert 'darkpath_rate_per_second{site="s",service="fusion",instance="main",key="in.tracks"} 50' in lines
    assert 'darkpath_count_total{site="s",service="fusion",instance="main",key="invalid"} 2' in lines
    assert 'darkpath_fusion_cycle_ms{site="s",service="fusion",instance="main"} 1.5' in lines
    assert not any("mode" in ln for ln in lines)  # text info is not a number
    assert lines.count("# TYPE darkpath_up gauge") == 1


def _ts(t: float, ids: list[int], xy: list[list[float]], epoch: int = 1) -> TrackSet:
    n = len(ids)
    return TrackSet(site="s", epoch=epoch, seq=int(t * 10), t=t, ids=np.array(ids, np.int64),
                    status=np.ones(n, np.uint8), mean=np.array(xy, float).reshape(n, 2),
                    cov=np.tile(np.eye(2), (n, 1, 1)), spread=np.ones(n), velocity=np.zeros((n, 2)),
                    age=np.ones(n), hits=np.ones(n, np.int64), last_update=np.full(n, t),
                    friendly=np.zeros(n))


def test_view_keeps_trails_and_reports_restarts() -> None:
    v = SiteView("s")
    v.on_tracks(_ts(1.0, [1, 2], [[0, 0], [5, 5]]))
    v.on_tracks(_ts(1.1, [1], [[0.1, 0]]))
    assert v.has_track(1) and not v.has_track(2) and not v.has_track(99)
    snap = v.snapshot(now=0.0)
    assert snap["trails"] == {"1": [[1.0, 0.0, 0.0], [1.1, 0.1, 0.0]]}
    assert [t["id"] for t in snap["tracks"]] == [1]
    v.on_alive("scorer", "main", True)
    v.on_status(_status("scorer", 30.0), now=0.0)
    v.on_status(_status("scorer", 31.0), now=1.0)
    assert not v.notices
    v.on_status(_status("scorer", 0.5), now=2.0)  # uptime went back: a restart
    v.on_alive("scorer", "main", False)
    v.on_alive("scorer", "main", True)
    texts = [n["text"] for n in v.notices]
    assert texts == ["scorer/main is back", "scorer/main went away", "scorer/main restarted"]
    v.on_tracks(_ts(0.2, [1], [[3, 3]], epoch=2))
    assert "fusion restarted" in v.notices[0]["text"] and v.trails[1] and len(v.trails[1]) == 1
    row = v.frame(now=100.0)["services"][0]
    assert row["restarts"] == 2 and row["state"] == "silent"


def test_images_for_the_page() -> None:
    import cv2

    from darkpath.console.render import frame_jpeg, map_png, visibility_png
    from darkpath.schemas.models import EdgeFrame
    from darkpath.scorer.grid import OccupancyGrid

    occ = np.zeros((30, 40), bool)
    occ[0, :] = True  # the bottom row (y = 0) is a wall
    raw = map_png(OccupancyGrid(occ, 0.1, (0.0, 0.0)))
    png = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
    assert png is not None
    assert png.shape == (30, 40) and png[-1, 0] < 100 and png[0, 0] > 200  # north up
    vis = np.arange(30 * 40).reshape(30, 40).astype(np.int32)
    vis[0, 0] = -1
    heat = cv2.imdecode(np.frombuffer(visibility_png(vis, int(vis.max())), np.uint8), cv2.IMREAD_UNCHANGED)
    assert heat is not None
    assert heat.shape == (30, 40, 4) and heat[-1, 0, 3] == 0 and heat[0, 0, 3] > 0
    img = np.full((48, 64, 3), 90, np.uint8)
    mask = np.zeros((48, 64), np.uint8)
    mask[10:20, 10:20] = 255
    frame = EdgeFrame(site="s", camera="c", seq=1, t=0.0, jpeg=cv2.imencode(".jpg", img)[1].tobytes(),
                      mask_png=cv2.imencode(".png", mask)[1].tobytes(), bbox=np.array([[30.0, 5, 60, 40]]),
                      ground_xy=np.array([[1.0, 2.0]]))
    out = cv2.imdecode(np.frombuffer(frame_jpeg(frame), np.uint8), cv2.IMREAD_COLOR)
    assert out is not None
    assert out.shape == img.shape
    assert out[15, 15, 2] > out[30, 5, 2] + 40  # the mask tinted
    assert out[20, 30, 1] > 180  # the blob's box
    frame.jpeg = b"not a jpeg"
    with pytest.raises(ValueError, match="not a JPEG"):
        frame_jpeg(frame)
