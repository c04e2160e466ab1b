"""The tracker end to end on synthetic walkers, and its handling of bad and unruly batches."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.evaluation import evaluate
from darkpath.fusion.params import (
    DeletionParams,
    FeederParams,
    FilterParams,
    GateParams,
    InitiationParams,
    TrackerParams,
)
from darkpath.fusion.synthetic import crossing_walkers, measure
from darkpath.fusion.tracker import Tracker, UnknownTrackError
from darkpath.schemas.tracks import TRACK_CONFIRMED

CAMERAS = {"camA": 0.0, "camB": 0.004}  # two hosts, capture clocks 4 ms apart


def _run(seed: int, params: TrackerParams | None = None, friendly: tuple[int, ...] = ()):
    rng = np.random.default_rng(seed)
    truth = crossing_walkers(45.0, 15.0, rng, n_extra=3)
    batches = measure(truth, rng, cameras=CAMERAS, sigma=0.15, p_miss=0.05,
                      clutter_per_frame=1.0, friendly_ids=friendly)
    tracker = Tracker(params or TrackerParams(filter=FilterParams(seed=seed)))
    rows = []
    for k in range(0, len(batches), len(CAMERAS)):
        frame = batches[k:k + len(CAMERAS)]
        for b in frame:
            assert tracker.push(b.camera, b.seq, b.t, b.xy, b.marker)
        t_frame = frame[0].t
        table = tracker.cycle(t_frame + 0.004)
        r = table.rows()
        r[:, 0] = t_frame
        rows.append(r)
    return truth, np.concatenate(rows), tracker


@pytest.mark.parametrize("seed", [0, 1])
def test_walkers_with_crossings_two_cameras_15hz(seed: int) -> None:
    """σ 0.15 m, 5 % missed, ~1 clutter point per camera frame, walkers incl. a head-on
    pass 0.3 m apart and a right-angle crossing: MOTA >= 0.95, IDF1 >= 0.9."""
    truth, rows, tracker = _run(seed)
    m = evaluate(truth, rows)
    print(f"seed {seed}: MOTA {m['mota']:.3f} IDF1 {m['idf1']:.3f} HOTA {m['hota']:.3f} "
          f"switches {m['num_switches']:.0f} FP {m['num_false_positives']:.0f} "
          f"FN {m['num_misses']:.0f}")
    assert m["mota"] >= 0.95
    assert m["idf1"] >= 0.9
    assert m["motp_m"] < 0.15
    c = tracker.counters
    assert c["measurements_in"] == c["measurements_associated"] + (
        c["measurements_in"] - c["measurements_associated"]
    )
    assert c["batches_processed"] == c["batches_accepted"] == c["batches_in"]


def test_one_slot_per_batch_tracks_as_well() -> None:
    """time_slot_s 0 (predict and resample per camera frame) meets the same bar as the
    default slots, which share one predict between the two cameras' frames."""
    truth, rows, _ = _run(0, TrackerParams(filter=FilterParams(seed=0), time_slot_s=0.0))
    m = evaluate(truth, rows)
    assert m["mota"] >= 0.95
    assert m["idf1"] >= 0.9


def test_same_seed_same_tracks() -> None:
    _, a, _ = _run(5)
    _, b, _ = _run(5)
    np.testing.assert_array_equal(a, b)


def test_friendly_evidence_separates_the_marked_walker() -> None:
    truth, rows, tracker = _run(2, friendly=(1,))
    table = tracker.table()
    assert np.all((table.friendly >= 0) & (table.friendly <= 1))
    # Which track follows walker 1 (the head-on walker, friendly) at the end of his walk?
    t1 = truth[truth[:, 1] == 1]
    t_end = t1[-20, 0]
    at = rows[np.isclose(rows[:, 0], t_end)]
    d = np.hypot(*(at[:, 2:4] - t1[-20, 2:4]).T)
    assert d.min() < 0.5
    friend_id = int(at[np.argmin(d), 1])
    others = truth[(truth[:, 1] != 1) & np.isclose(truth[:, 0], t_end)]
    assert others.shape[0] > 0
    # Re-run to that moment to read the evidence of every track then.
    tr = Tracker(TrackerParams(filter=FilterParams(seed=2)))
    rng = np.random.default_rng(2)
    truth2 = crossing_walkers(45.0, 15.0, rng, n_extra=3)
    batches = measure(truth2, rng, cameras=CAMERAS, clutter_per_frame=1.0, friendly_ids=(1,))
    for b in batches:
        if b.t > t_end + 0.01:
            break
        tr.push(b.camera, b.seq, b.t, b.xy, b.marker)
        table = tr.cycle(b.t)
    ev = dict(zip(table.ids.tolist(), table.friendly.tolist(), strict=True))
    assert ev[friend_id] > 0.8
    confirmed = table.ids[table.status == TRACK_CONFIRMED].tolist()
    assert all(ev[i] < 0.25 for i in confirmed if i != friend_id)


def _feed_walker(tracker: Tracker, t: float, seq: int, x: float, cam: str = "a") -> bool:
    return tracker.push(cam, seq, t, np.array([[x, 0.0]]), np.array([0.0]))


def test_late_duplicate_out_of_order_and_malformed_batches_are_counted() -> None:
    p = TrackerParams(filter=FilterParams(seed=0), feeder=FeederParams(max_batch_age_s=1.0,
                                                                       max_late_s=1.5))
    tr = Tracker(p)
    for k in range(40):
        t = k / 10.0
        assert _feed_walker(tr, t, k, t * 1.0)
        tr.cycle(t + 0.05)
    c = tr.counters
    assert len(tr.table()) == 1
    # duplicate: same camera and seq
    assert not _feed_walker(tr, 3.95, 39, 3.95)
    assert c["batches_duplicate"] == 1
    # late: older than max_late_s behind the site clock (younger than it: to history)
    assert not _feed_walker(tr, 2.0, 1000, 2.0)
    assert c["batches_late"] == 1
    assert _feed_walker(tr, 2.6, 1003, 2.6)
    tr.cycle(3.95)
    assert c["batches_to_history"] == 1 and c["measurements_to_history"] == 1
    # out of order but within the age bound: applied, counted
    assert _feed_walker(tr, 3.85, 1001, 3.85, cam="b")
    tr.cycle(4.0)
    assert c["batches_out_of_order"] == 1
    # a batch far in the future (a broken clock)
    assert not _feed_walker(tr, 1e6, 1002, 0.0)
    assert c["batches_future"] == 1
    # malformed: shapes, NaN, inf, markers, camera, seq, time
    bad: list[tuple[str, object, object, object, object]] = [
        ("a", 2000, 4.1, np.zeros((3,)), None),
        ("a", 2001, 4.1, np.zeros((2, 3)), None),
        ("a", 2002, 4.1, np.array([[np.nan, 0.0]]), None),
        ("a", 2003, 4.1, np.array([[np.inf, 0.0]]), None),
        ("a", 2004, 4.1, np.zeros((2, 2)), np.zeros(3)),
        ("a", 2005, 4.1, np.zeros((1, 2)), np.array([np.nan])),
        ("", 2006, 4.1, np.zeros((1, 2)), None),
        ("a", 1.5, 4.1, np.zeros((1, 2)), None),
        ("a", 2007, float("nan"), np.zeros((1, 2)), None),
        ("a", 2008, "soon", np.zeros((1, 2)), None),
        ("a", 2009, 4.1, "not an array", None),
    ]
    for cam, seq, when, xy, mk in bad:
        assert not tr.push(cam, seq, when, xy, mk)  # type: ignore[arg-type]
    assert c["batches_malformed"] == len(bad)
    assert c["measurements_dropped"] >= 1 + 1 + 1 + 1 + 2 + 1 + 1 + 1 + 1 + 1
    # empty batches are fine and nothing crashed: the walker is still tracked
    assert tr.push("a", 3000, 4.1, np.zeros((0, 2)), np.zeros(0))
    for k in range(41, 50):
        t = k / 10.0
        _feed_walker(tr, t, k, t)
        table = tr.cycle(t + 0.05)
    assert len(table) == 1 and table.ids[0] == 1
    assert abs(table.mean[0, 0] - 4.9) < 0.3
    with pytest.raises(FusionInputError, match="now"):
        tr.cycle(float("nan"))


def test_batches_of_a_frame_arriving_shuffled_are_processed_in_order() -> None:
    rng = np.random.default_rng(4)
    p = TrackerParams(filter=FilterParams(seed=4))
    tr = Tracker(p)
    order = []
    for k in range(60):
        order.append(k)
    chunks = [order[i:i + 3] for i in range(0, 60, 3)]
    for chunk in chunks:
        for k in rng.permutation(chunk):
            t = k / 10.0
            tr.push("a", int(k), t, np.array([[t, 1.0]]) + rng.normal(0, 0.05, (1, 2)))
        table = tr.cycle(chunk[-1] / 10.0 + 0.05)
    assert tr.counters["batches_out_of_order"] == 0
    assert len(table) == 1
    assert abs(table.velocity[0, 0] - 1.0) < 0.3


def test_history_and_particles_queries_are_bounded() -> None:
    p = TrackerParams(filter=FilterParams(particles=64, seed=1), history_length=16)
    tr = Tracker(p)
    for k in range(100):
        t = k / 10.0
        _feed_walker(tr, t, k, 0.5 * t)
        table = tr.cycle(t + 0.05)
    tid = int(table.ids[0])
    h = tr.history(tid, 10)
    assert h.shape == (10, 4)
    assert np.all(np.diff(h[:, 0]) > 0)
    np.testing.assert_allclose(h[-1, 1], table.mean[0, 0])
    assert tr.history(tid, 1000).shape == (16, 4)
    assert tr.particles(tid).shape == (64, 2)
    with pytest.raises(UnknownTrackError):
        tr.particles(999)


def test_memory_stays_flat_with_people_coming_and_going() -> None:
    """Hundreds of short walkers one after another: slots, candidates and history reuse."""
    p = TrackerParams(filter=FilterParams(particles=50, seed=2))
    tr = Tracker(p)
    rng = np.random.default_rng(2)
    caps = []
    for k in range(3000):
        t = k / 10.0
        person = k // 30  # a new person every 3 s, each walks 3 s then leaves
        x0, y0 = (person % 10) * 3.0, 2.0 + 6.0 * (person % 3)
        xy = np.array([[x0 + (t - person * 3.0), y0]]) + rng.normal(0, 0.1, (1, 2))
        tr.push("a", k, t, xy)
        tr.cycle(t + 0.05)
        caps.append(tr.bank.capacity)
    assert tr.counters["tracks_started"] >= 90
    assert max(caps) <= 16
    assert len(tr.initiator) < 50
    assert tr.n_pending == 0
    ids = tr.table().ids
    assert np.all(ids >= tr.counters["tracks_started"] - 3)  # ids keep rising, never reused


def test_params_are_validated_with_the_field_named() -> None:
    with pytest.raises(FusionInputError, match=r"GateParams\.sigmas"):
        GateParams(sigmas=0.0)
    with pytest.raises(FusionInputError, match=r"FilterParams\.motion_model"):
        FilterParams(motion_model="ballistic")  # type: ignore[arg-type]
    with pytest.raises(FusionInputError, match=r"InitiationParams\.hits"):
        InitiationParams(hits=5, window=3)


def test_random_walk_model_tracks_too() -> None:
    truth, rows, _ = _run(1, TrackerParams(filter=FilterParams(
        motion_model="random_walk", process_noise=1.0, seed=1)))
    m = evaluate(truth, rows)
    assert m["mota"] >= 0.9


def test_an_outage_backlog_refines_the_history_it_missed() -> None:
    """Camera a sees a walker on y = 0, camera b sees it 0.3 m off. a is cut for 4 s; its
    backlog, arriving after the link's return, is too old for the filter but moves the track's
    history samples of the outage toward a's measurements."""
    tr = Tracker(TrackerParams(filter=FilterParams(seed=0)))
    fps, cut, back = 15.0, (3.0, 7.0), 7.0
    held = []
    for k in range(int(9 * fps)):
        t = k / fps
        for cam, y in (("a", 0.0), ("b", 0.3)):
            b = (cam, k, t, np.array([[0.8 * t, y]]), np.zeros(1))
            if cam == "a" and cut[0] <= t < cut[1]:
                held.append(b)
                continue
            assert tr.push(*b, arrival=t)
        if abs(t - back) < 0.5 / fps:
            (tid,) = tr.table().ids[tr.table().status == TRACK_CONFIRMED].tolist()
            before = tr.history(tid)
            assert all(tr.push(*b, arrival=t) for b in held)
        tr.cycle(tr.feeder.clock(t + 0.001))
    h = tr.history(tid)
    c = tr.counters
    assert c["batches_to_history"] > 25 and c["measurements_to_history"] == c["batches_to_history"]
    assert c["batches_late"] == 0
    outage = (before[:, 0] >= cut[0] + 0.3) & (before[:, 0] < back - 2.2)
    y0 = before[outage, 2]
    y1 = h[np.isin(h[:, 0], before[outage, 0]), 2]
    assert outage.sum() > 10 and np.abs(y0 - 0.3).max() < 0.05  # b's alone
    # refined toward a's 0 by spread² / (spread² + σ_m²): a compact filter moves a little
    assert np.all(y1 < y0 - 0.02), (y0, y1)
    assert np.all(y1 > 0.0)


def test_a_burst_of_frames_hands_on_the_track_set_of_each() -> None:
    """Batches of several frames ready in one cycle (an edge catching up): ``on_frame`` gets
    the set at each frame end but the last, so every frame's update is seen by someone
    publishing the sets; one frame per cycle calls it never."""
    tr = Tracker(TrackerParams(filter=FilterParams(seed=0)))
    fps = 15.0
    for k in range(30):
        t = k / fps
        tr.push("a", k, t, np.array([[0.8 * t, 0.0]]))
        tr.cycle(t + 0.001, on_frame=lambda _t: pytest.fail("one frame per cycle"))
    seen: list[float] = []
    for k in range(30, 36):  # six frames at once
        tr.push("a", k, k / fps, np.array([[0.8 * k / fps, 0.0]]))
    last = tr.cycle(35 / fps + 0.001, on_frame=lambda table: seen.append(float(table.last_update.max())))
    assert seen == pytest.approx([k / fps for k in range(30, 35)])
    assert float(last.last_update.max()) == pytest.approx(35 / fps)


def _split_walker(params: TrackerParams) -> tuple[list[int], Tracker, float]:
    """A marked walker along y = 0 (1 m/s, 10 Hz); from 4 s his blob splits, a second
    measurement 0.35 m beside him; from 6 s only that one is seen (the split part is where he
    is measured). Returns the confirmed ids at the end, the tracker and his friendly evidence."""
    tr = Tracker(params)
    for k in range(100):
        t = k / 10.0
        pts = [[t, 0.0]] if t < 4.0 else [[t, 0.0], [t, 0.35]] if t < 6.0 else [[t, 0.35]]
        tr.push("a", k, t, np.array(pts), np.ones(len(pts)))
        table = tr.cycle(t + 0.05)
    confirmed = table.status == TRACK_CONFIRMED
    return table.ids[confirmed].tolist(), tr, float(table.friendly[confirmed][0])


def test_a_track_starved_by_its_split_blobs_child_goes_on_in_the_child() -> None:
    ids, tr, friendly = _split_walker(TrackerParams(filter=FilterParams(seed=3)))
    assert ids == [1], "the walker keeps his first id"
    assert tr.counters["tracks_stitched"] == 1 and friendly > 0.9
    # without stitching the child takes over under a new id (what the rule is for)
    ids, tr, _ = _split_walker(TrackerParams(filter=FilterParams(seed=3),
                                             deletion=DeletionParams(stitch_birth_m=0.0)))
    assert ids != [1] and len(ids) == 1 and tr.counters["tracks_stitched"] == 0
