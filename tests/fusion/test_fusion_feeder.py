"""The feeder alone: per-camera order, learned periods and waits, clock jumps, epochs, drops."""

from __future__ import annotations

import numpy as np

from darkpath.fusion.feeder import Batch, Feeder, parse_batch
from darkpath.fusion.params import FeederParams

PERIOD = 1.0 / 15.0


def _batch(camera: str, seq: int, t: float, epoch: int = 0) -> Batch:
    b = parse_batch(camera, seq, t, np.zeros((1, 2)), None, None, epoch)
    assert isinstance(b, Batch)
    return b


def _warm(feeder: Feeder, cams: dict[str, float], frames: int, latency: dict[str, float]) -> float:
    """``frames`` frames per camera (phase ``cams[c]``), each arriving ``latency[c]`` after
    its capture on the caller's clock; returns the last capture time."""
    t = 0.0
    for k in range(frames):
        for c, phase in sorted(cams.items(), key=lambda kv: kv[1]):
            t = k * PERIOD + phase
            assert feeder.push(_batch(c, k, t), c, arrival=t + latency[c]) is None
        feeder.ready(feeder.clock(t + max(latency.values())))
    return t


def test_staggered_cameras_hold_nobody_up() -> None:
    """Two cameras half a period apart: each batch is released as soon as it arrives,
    because the other camera's next frame is not due before it."""
    f = Feeder(FeederParams())
    cams = {"a": 0.0, "b": PERIOD / 2}
    t = _warm(f, cams, 30, {"a": 0.002, "b": 0.002})
    t_a = t + PERIOD / 2  # camera a's next frame
    f.push(_batch("a", 30, t_a), "a", arrival=t_a + 0.002)
    out, _ = f.ready(f.clock(t_a + 0.002))
    assert [(b.camera, b.seq) for b in out] == [("a", 30)]


def test_a_frame_waits_for_a_late_camera_until_its_wait_runs_out() -> None:
    """Cameras in phase; b usually arrives 10 ms after a. a's frame waits for b's; if b's
    never comes, it goes on after b's learned lateness, well before max_wait_s."""
    f = Feeder(FeederParams(max_wait_s=0.1))
    t = _warm(f, {"a": 0.0, "b": 0.0}, 40, {"a": 0.001, "b": 0.011})
    t_next = t + PERIOD
    f.push(_batch("a", 40, t_next), "a", arrival=t_next + 0.001)
    assert f.ready(f.clock(t_next + 0.002))[0] == []  # b is expected for this capture time
    due = f.due(f.clock(t_next + 0.002))
    assert t_next < due < t_next + 0.05  # b's learned wait, not max_wait_s
    assert [b.camera for b in f.ready(due + 1e-6)[0]] == ["a"]
    # b delivers: its batch is released at once
    f.push(_batch("b", 40, t_next), "b", arrival=t_next + 0.011)
    assert [b.camera for b in f.ready(f.clock(t_next + 0.011))[0]] == ["b"]


def test_a_camera_whose_clock_jumps_ahead_is_held_or_dropped_alone() -> None:
    f = Feeder(FeederParams(max_future_s=10.0, max_batch_age_s=2.0))
    t = _warm(f, {"a": 0.0, "b": 0.0, "c": 0.0}, 10, {"a": 0.001, "b": 0.001, "c": 0.001})
    released: list[str] = []
    for k in range(10, 20):
        t = k * PERIOD
        jump = 5.0 if k < 15 else 20.0  # 5 s ahead: held; 20 s: beyond max_future_s
        why = f.push(_batch("c", k, t + jump), "c", arrival=t + 0.001)
        assert why == (None if k < 15 else "future")
        for cam in ("a", "b"):
            assert f.push(_batch(cam, k, t), cam, arrival=t + 0.001) is None
        released += [b.camera for b in f.ready(f.clock(t + 0.001))[0]]
    assert released.count("a") == released.count("b") == 10  # nobody waited for c
    assert "c" not in released  # its batches wait for the site clock to reach them
    assert f.ahead["c"] > 4.9
    assert f.drops["c"]["future"] == 5
    assert "a" not in f.drops and "b" not in f.drops and "a" not in f.ahead
    assert abs(f.clock(t + 0.001) - t) < 0.01  # c never led the site clock


def test_duplicates_are_per_camera_and_epoch_and_a_new_epoch_is_taken_at_once() -> None:
    f = Feeder(FeederParams())
    assert f.push(_batch("a", 5, 1.0, epoch=1), "a") is None
    assert f.push(_batch("a", 5, 1.0, epoch=1), "a") == "duplicate"
    assert f.push(_batch("b", 5, 1.0, epoch=1), "b") is None  # another camera
    assert f.push(_batch("a", 5, 1.1, epoch=2), "a") is None  # restarted: seq starts over
    assert f.push(_batch("a", 0, 1.2, epoch=2), "a") is None
    assert f.drops["a"]["duplicate"] == 1 and "b" not in f.drops
    assert f.push(None, "a") == "malformed"
    assert f.drops["a"]["malformed"] == 1


def test_missing_batches_are_counted_until_they_arrive() -> None:
    f = Feeder(FeederParams())
    for seq in (3, 4, 9):  # heard first at 3: what came before is not missing
        assert f.push(_batch("a", seq, 1.0 + 0.1 * seq), "a") is None
    assert f.missing() == {"a": 4}  # 5..8
    assert f.push(_batch("a", 10, 2.0), "a") is None
    for seq in (5, 6):  # the backlog, after the newest one
        assert f.push(_batch("a", seq, 1.0 + 0.1 * seq), "a") is None
    assert f.push(_batch("a", 6, 1.6), "a") == "duplicate"
    assert f.missing() == {"a": 2}  # 7, 8
    assert f.push(_batch("a", 0, 3.0, epoch=1), "a") is None  # a restart: the old gaps stay
    assert f.push(_batch("a", 2, 3.2, epoch=1), "a") is None
    assert f.missing() == {"a": 3}
    f.ready(3.1 + FeederParams().max_late_s + 1.0)
    assert f.push(_batch("a", 1, 3.1, epoch=1), "a") == "late"  # arrived, so not missing
    assert f.missing() == {"a": 2}


def test_late_and_overflow_are_counted_per_camera() -> None:
    f = Feeder(FeederParams(max_batch_age_s=1.0, max_late_s=5.0, max_pending=3))
    f.ready(10.0)
    assert f.push(_batch("a", 0, 4.5), "a") == "late"
    assert f.push(_batch("a", 1, 8.5), "a") is None  # too old for the filters, kept for history
    assert f.ready(10.0)[0] == [] and [b.seq for b in f.take_late()] == [1] and f.take_late() == []
    assert f.to_history == {"a": 1}
    for k in range(3):
        assert f.push(_batch("b", k, 10.0 + 0.1 * k), "b") is None
    assert f.push(_batch("b", 3, 10.5), "b") == "overflow"
    assert dict(f.drops["a"]) == {"late": 1} and dict(f.drops["b"]) == {"overflow": 1}


def test_a_backlog_passes_the_rate_gate_and_a_flood_does_not() -> None:
    """The rate is per second of capture time: 5 s of a 15 fps camera's backlog arriving in
    one burst (after its newest batch) is all kept; a flood stamped with the arrival time, or
    one capture time over and over, is held to max_camera_hz."""
    f = Feeder(FeederParams(max_camera_hz=20.0))
    t = _warm(f, {"a": 0.0, "b": 0.0}, 30, {"a": 0.001, "b": 0.001})
    back = t + 5.0
    for cam in ("a", "b"):
        assert f.push(_batch(cam, 1000, back), cam, arrival=back) is None
    kept = [f.push(_batch("a", 30 + k, t + k * PERIOD), "a", arrival=back + 0.001) is None
            for k in range(1, 75)]
    assert all(kept) and "a" not in f.drops
    assert len(f.take_late()) == 74 - 30 + 1  # older than max_batch_age_s (2 s): to history
    flood = [f.push(_batch("b", 2000 + k, back + 0.1 + k * 1e-4), "b", arrival=back + 0.1 + k * 1e-4)
             for k in range(2000)]  # 2000 batches in 0.2 s
    assert 19 <= flood.count(None) <= 40 and f.drops["b"]["over_rate"] == flood.count("over_rate")
    same = [f.push(_batch("a", 5000 + k, back + 0.5), "a", arrival=back + 0.5) for k in range(100)]
    assert same.count(None) <= 20 and f.drops["a"]["over_rate"] >= 80


def test_a_silent_camera_is_no_longer_waited_for() -> None:
    f = Feeder(FeederParams(silent_s=0.5))
    _warm(f, {"a": 0.0, "b": 0.0}, 10, {"a": 0.0, "b": 0.0})
    for k in range(10, 30):  # b falls silent, a goes on
        t = k * PERIOD
        f.push(_batch("a", k, t), "a", arrival=t)
        f.ready(f.clock(t))
    t = 2.0  # b has been silent for more than silent_s
    f.push(_batch("a", 100, t), "a", arrival=t)
    assert [b.seq for b in f.ready(f.clock(t))[0]] == [100]
    # every camera silent: the first one back waits for the other (at most max_batch_age_s)
    t = 4.0
    f.push(_batch("a", 101, t), "a", arrival=t)
    assert f.ready(f.clock(t + 1.9))[0] == []
    assert [b.seq for b in f.ready(f.clock(t + 2.01))[0]] == [101]


def test_cameras_that_all_stall_and_resume_behind_are_not_late_for_good() -> None:
    """Both edges stall 4.7 s after their first frame (a slow start) and resume behind, played
    at half speed: the site clock is set again by the first batch after the silence."""
    f = Feeder(FeederParams())
    for cam in ("a", "b"):
        assert f.push(_batch(cam, 0, 0.0), cam, arrival=0.0) is None
    f.ready(f.clock(0.0))
    kept = []
    for k in range(1, 60):
        wall = 4.7 + 2.0 * k * PERIOD  # half speed: two wall frames per capture frame
        for cam in ("a", "b"):
            kept.append(f.push(_batch(cam, k, k * PERIOD), cam, arrival=wall))
        f.ready(f.clock(wall))
    assert kept == [None] * len(kept) and f.to_history == {} and f.drops == {}


def test_edges_that_stall_together_and_come_back_apart_are_waited_for() -> None:
    """Both edges stall after frame 39 (a slow end of training); a is back 4.8 s later and
    races to catch up, b 0.9 s after a: a is held for b, b sets its own offset, and nothing
    goes to history (138 of b's went there when only the first camera back set the clock)."""
    f = Feeder(FeederParams())
    for k in range(40):
        for cam in ("a", "b"):
            assert f.push(_batch(cam, k, k * PERIOD), cam, arrival=k * PERIOD) is None
        f.ready(f.clock(k * PERIOD))
    stall = 39 * PERIOD
    arrivals = []
    for cam, back, work in (("a", 4.8, 0.02), ("b", 5.7, 0.04)):
        w = stall + back
        for k in range(40, 300):
            w = max(k * PERIOD, w + work)  # catching up, then on time
            arrivals.append((w, cam, k))
    released = []
    for w, cam, k in sorted(arrivals):
        assert f.push(_batch(cam, k, k * PERIOD), cam, arrival=w) is None
        released += f.ready(f.clock(w))[0]
    assert f.to_history == {} and f.drops == {} and len(released) >= 500
    # a was held for b: everything came out in capture-time order, as a replay
    t = [b.t for b in released]
    assert t == sorted(t)
