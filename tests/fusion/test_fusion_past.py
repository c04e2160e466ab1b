"""A track's past: births carry their cluster points, the tracker hands them on once."""

from __future__ import annotations

import numpy as np
import pytest

from bench.fusion import RATE, scenario
from darkpath.fusion.evaluation import evaluate
from darkpath.fusion.history import HistoryRing
from darkpath.fusion.initiation import InitiationParams, Initiator
from darkpath.fusion.params import DeletionParams, TrackerParams
from darkpath.fusion.tracker import Tracker
from darkpath.schemas.tracks import TRACK_CONFIRMED as CONFIRMED
from darkpath.schemas.tracks import TRACK_FRESH_S


def _walk(init: Initiator, steps: int, dt: float = 0.1) -> tuple[list, np.ndarray]:
    """One walker at 1 m/s along x, one point per frame; the births of every frame."""
    pts = np.column_stack([np.arange(steps) * dt, np.arange(steps) * dt * 1.0, np.zeros(steps)])
    out = [init.step(p[None, 1:], p[:1], np.zeros(1)) for p in pts]
    return out, pts


def test_births_carry_their_cluster_points() -> None:
    births, pts = _walk(Initiator(InitiationParams()), 6)
    k = next(i for i, b in enumerate(births) if len(b))
    b = births[k]
    assert len(b) == 1 and b.t[0] == pytest.approx(pts[k, 0])
    past = b.past(0)
    np.testing.assert_allclose(past, pts[: k + 1])  # every frame's point, oldest first
    assert b.past_n[0] == k + 1 and b.past_t.shape[0] == b.past_xy.shape[0] == 1
    assert np.all(np.isnan(b.past_t[0, k + 1:]))


def test_only_the_newest_points_are_kept() -> None:
    """A short store (3 points) and a long persistence (0.75 s): the last 3 points."""
    births, pts = _walk(Initiator(InitiationParams(past_length=3, min_span_s=0.75)), 12)
    k = next(i for i, b in enumerate(births) if len(b))
    assert k == 8
    np.testing.assert_allclose(births[k].past(0), pts[k - 2: k + 1])


def test_history_extend_wraps_and_keeps_the_newest() -> None:
    ring = HistoryRing(4, 3)
    ring.push(np.array([0]), np.array([-1.0]), np.array([[9.0, 9.0]]), np.array([0.5]))
    t = np.array([[0.0, 1.0, 2.0, 3.0, 4.0, 5.0], [0.0, 1.0, np.nan, np.nan, np.nan, np.nan]])
    xy = np.stack([t, -t], axis=-1)
    ring.extend(np.array([0, 2]), t, xy, 0.15, np.array([6, 2]))
    np.testing.assert_allclose(ring.get(0)[:, 0], [2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(ring.get(0)[:, 2], [-2.0, -3.0, -4.0, -5.0])
    np.testing.assert_allclose(ring.get(2), [[0.0, 0.0, 0.0, 0.15], [1.0, 1.0, -1.0, 0.15]])
    ring.push(np.array([2]), np.array([2.0]), np.array([[7.0, 7.0]]), np.array([0.3]))
    np.testing.assert_allclose(ring.get(2)[:, 0], [0.0, 1.0, 2.0])
    assert ring.count[1] == 0


def _run(batches: list, params: TrackerParams) -> tuple[Tracker, list]:
    tracker = Tracker(params)
    tables = []
    for b in batches:
        tracker.push(b.camera, b.seq, b.t, b.xy, b.marker)
        tables.append(tracker.cycle(b.t))
    return tracker, tables


def _check_once_before_first_row(tables: list, batches: list) -> dict[int, np.ndarray]:
    """Each track's past comes in one table, before its first reported row, at measurement
    times, never at a time of one of its rows. Returns the past per track."""
    times = np.array([b.t for b in batches])
    past: dict[int, np.ndarray] = {}
    first_row: dict[int, float] = {}
    rows_t: dict[int, set] = {}
    for tab in tables:
        for tid in np.unique(tab.past[:, 1]).astype(int).tolist():
            assert tid not in past, f"track {tid} got its past twice"
            assert tid not in first_row, f"track {tid}'s past came after its first row"
            past[tid] = tab.past[tab.past[:, 1] == tid]
        for t, tid_f, _, _ in tab.rows().tolist():
            first_row.setdefault(int(tid_f), t)
            rows_t.setdefault(int(tid_f), set()).add(round(t, 9))
    assert past, "no track handed on a past"
    for tid, p in past.items():
        assert np.all(np.diff(p[:, 0]) > 0)
        assert p[-1, 0] < first_row[tid]
        assert np.min(np.abs(p[:, 0, None] - times[None, :]), axis=1).max() < 1e-9
        assert not {round(t, 9) for t in p[:, 0]} & rows_t[tid]
    return past


def test_past_rows_are_the_cluster_points_once_per_track() -> None:
    """Confirmed at birth: the past is the cluster's points before the birth, which also
    open the track's history (spread σ_m), then its first filter sample."""
    _, batches = scenario(4, 30, seed=5)
    params = TrackerParams()
    tracker = Tracker(params)
    tables = []
    checked = 0
    for b in batches:
        tracker.push(b.camera, b.seq, b.t, b.xy, b.marker)
        tables.append(tab := tracker.cycle(b.t))
        for tid in np.unique(tab.past[:, 1]).astype(int).tolist():
            p = tab.past[tab.past[:, 1] == tid]
            h = tracker.history(tid)
            np.testing.assert_allclose(h[: len(p), :3], p[:, [0, 2, 3]])
            np.testing.assert_allclose(h[: len(p), 3], params.gate.sigma)
            assert h[len(p), 0] > p[-1, 0]
            checked += 1
    past = _check_once_before_first_row(tables, batches)
    assert checked == len(past)
    span = [p[-1, 0] - p[0, 0] for p in past.values()]
    assert min(span) >= params.initiation.min_span_s - 1.0 / RATE - 1e-9  # the birth frame is not past


def test_tentative_tracks_hand_on_their_samples_up_to_promotion() -> None:
    params = TrackerParams(deletion=DeletionParams(confirm_hits=6))
    _, batches = scenario(4, 30, seed=5)
    _, tables = _run(batches, params)
    _check_once_before_first_row(tables, batches)
    promoted = 0
    for tab in tables:
        for tid in np.unique(tab.past[:, 1]).astype(int).tolist():
            i = int(np.flatnonzero(tab.ids == tid)[0])
            assert tab.status[i] == CONFIRMED and not tab.coasting[i]
            created = tab.time - tab.age[i]
            p = tab.past[tab.past[:, 1] == tid, 0]
            # cluster points before the birth, then the tentative samples from it on
            assert p[0] < created - 1e-9 and p[-1] >= created - 1e-9
            promoted += 1
    assert promoted >= 2


def test_confirmed_while_coasting_gets_its_past_once_when_seen() -> None:
    """A track born in a cycle that also processes a later, empty frame is confirmed but
    coasting in that table; its past comes once, with its first reported row, and holds
    nothing from that first confirmed table on (a lenient recorder may have written it)."""
    tracker = Tracker(TrackerParams())
    tables = []
    for k in range(3):
        tracker.push("cam", k, 0.1 * k, np.array([[0.1 * k, 0.0]]))
        tables.append(tracker.cycle(0.1 * k))
    tracker.push("cam", 3, 0.3, np.array([[0.3, 0.0]]))
    empty = [0.4, 0.3 + TRACK_FRESH_S + 0.05]  # unseen longer than TRACK_FRESH_S, not deleted
    for k, t in enumerate(empty):
        tracker.push("cam", 4 + k, t, np.zeros((0, 2)))
    tables.append(tracker.cycle(empty[-1]))
    tab = tables[-1]
    assert len(tab) == 1 and tab.status[0] == CONFIRMED and tab.coasting[0]
    assert len(tab.past) == 0
    assert len(tracker.cycle(empty[-1]).past) == 0  # cached: no past
    first_confirmed_t = tab.t[0]
    for k in range(4):
        t = empty[-1] + 0.1 * (k + 1)
        tracker.push("cam", 10 + k, t, np.array([[t, 0.0]]))
        tables.append(tracker.cycle(t))
    got = [tb.past for tb in tables if len(tb.past)]
    assert len(got) == 1
    past = got[0]
    np.testing.assert_allclose(past[:, 0], [0.0, 0.1, 0.2, 0.3, *empty[:-1]])  # unseen samples too
    assert past[-1, 0] < first_confirmed_t


def test_recorded_rows_fill_the_misses_at_birth() -> None:
    """bench/fusion's clean scenario, fewer steps: what a recorder writes (per-step rows +
    past) scores at least the per-step MOTA and IDF1; every past row is a miss turned into a
    match (no false positive added), and each track starts earlier by what its cluster took
    to persist. (Switches may rise: a candidate that took a neighbour's cluster hands on
    points of both people.)"""
    truth, batches = scenario(10, 40, seed=1)
    params = TrackerParams()
    _, tables = _run(batches, params)
    step = np.concatenate([tb.rows() for tb in tables])
    past = np.concatenate([tb.past for tb in tables])
    recorded = np.concatenate([tb.rows_with_past() for tb in tables])
    m_step, m_rec = evaluate(truth, step), evaluate(truth, recorded)
    assert m_rec["mota"] >= m_step["mota"]
    assert m_rec["idf1"] >= m_step["idf1"]
    assert past.shape[0] > 0
    assert m_step["num_misses"] - m_rec["num_misses"] == past.shape[0]
    assert m_rec["num_false_positives"] == m_step["num_false_positives"]
    for tid in np.unique(step[:, 1]):
        start_step = step[step[:, 1] == tid, 0].min()
        start_rec = recorded[recorded[:, 1] == tid, 0].min()
        # the cluster persisted min_span_s; its birth frame is the first reported row
        assert start_step - start_rec >= params.initiation.min_span_s - 1.0 / RATE - 1e-9
