"""The edge's backlog while nothing can receive its batches: bounded by bytes and by age."""

from __future__ import annotations

from darkpath.edge.backlog import Backlog


def test_held_batches_come_back_oldest_first() -> None:
    b = Backlog(max_bytes=1000, max_age_s=10.0)
    for i in range(5):
        b.add(bytes([i]) * 10, now=float(i))
    assert len(b) == 5 and b.nbytes == 50
    assert b.take(now=5.0) == [bytes([i]) * 10 for i in range(5)]
    assert len(b) == 0 and b.nbytes == 0 and b.take(now=6.0) == []


def test_bytes_bound_lets_the_oldest_go() -> None:
    b = Backlog(max_bytes=100, max_age_s=60.0)
    for i in range(15):
        b.add(bytes([i]) * 10, now=float(i))
    assert b.nbytes == 100 and b.dropped_full == 5
    assert [p[0] for p in b.take(now=15.0)] == list(range(5, 15))
    b.add(b"x" * 101, now=16.0)
    assert len(b) == 0 and b.dropped_full == 6


def test_age_bound_lets_the_stale_go() -> None:
    b = Backlog(max_bytes=10_000, max_age_s=2.0)
    for i in range(10):
        b.add(bytes([i]), now=i * 0.5)  # 0 .. 4.5 s
    held = b.take(now=5.0)
    assert [p[0] for p in held] == [6, 7, 8, 9]  # added at 3.0 s or later
    assert b.dropped_old == 6


def test_zero_bytes_holds_nothing() -> None:
    b = Backlog(max_bytes=0, max_age_s=10.0)
    b.add(b"abc", now=0.0)
    assert len(b) == 0 and b.dropped_full == 1
