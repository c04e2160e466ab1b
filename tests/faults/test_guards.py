"""The pure guards: role overrides, reserved track ids, site bounds, validation (the per-camera
rate: tests/fusion/test_fusion_feeder.py)."""

from __future__ import annotations

from pathlib import Path

import msgpack
import numpy as np
import pytest

from darkpath.bridge.goals import StreamClock, target_problem
from darkpath.bus.bounds import SiteBounds, TimeWindow
from darkpath.fusion.ids import IdReservation
from darkpath.schemas.arrays import array_to_wire
from darkpath.schemas.codec import DecodeError, decode
from darkpath.schemas.models import SCHEMA_VERSION, BlobBatch, InterceptTarget, RobotPose, TrackSet
from darkpath.scorer.roles import RoleOverrides


def test_role_overrides_are_bounded_expire_and_persist(tmp_path: Path) -> None:
    path = tmp_path / "roles.json"
    ro = RoleOverrides(ttl_s=10.0, path=path, max_overrides=3)
    assert not ro.assign(7, "guard", known=False, t=0.0), "a track the scorer does not know"
    assert all(ro.assign(i, "guard", known=True, t=0.0) for i in (1, 2, 3))
    assert not ro.assign(4, "guard", known=True, t=0.0) and ro.refused == 2
    assert ro.assign(2, "intruder", known=True, t=0.0), "changing a held override is not growth"
    assert RoleOverrides(ttl_s=10.0, path=path).roles == {1: "guard", 2: "intruder", 3: "guard"}
    assert ro.expire({1, 2}, 5.0) == []
    assert ro.expire({1}, 11.0) == [3] and ro.expire({1}, 16.0) == [2]
    assert ro.roles == {1: "guard"} and ro.expired == 2
    assert RoleOverrides(ttl_s=10.0, path=path).roles == {1: "guard"}


def test_track_ids_are_reserved_across_restarts(tmp_path: Path) -> None:
    path = tmp_path / "ids.json"
    first = IdReservation(path, block=100)
    assert first.start() == 1
    first.ensure(95)  # near the end of the block: the next one is reserved
    assert first.reserved == 195
    # killed here: the next run starts above anything the first could have handed out
    assert IdReservation(path, block=100).start() == 195
    path.write_text("{corrupt")
    assert IdReservation(path).start() == 1


def test_time_window() -> None:
    w = TimeWindow(max_age_s=5.0, max_ahead_s=2.0)
    assert w.problem(100.0, 100.0) is None and w.problem(95.0, 100.0) is None
    assert w.problem(94.9, 100.0) == "stale" and w.problem(102.1, 100.0) == "future"


def test_the_bridge_judges_targets_by_the_site_clock_it_learns() -> None:
    clock = StreamClock(TimeWindow(max_age_s=5.0, max_ahead_s=2.0))
    assert clock.judge(50.0, now=1000.0) is None  # the first target anchors (recording time 50 s)
    assert clock.judge(51.0, now=1000.5) is None
    assert clock.judge(45.9, now=1000.6) == "stale"  # replayed from more than 5 s before
    assert clock.judge(3600.0, now=1000.7) == "future"  # beyond 10x real time + 2 s
    assert clock.judge(70.0, now=1002.5) is None  # fast playback: 19 s of site time in 2 s
    # a restarted recording: its clock starts again; after 5 s of nothing but "stale", re-anchored
    assert clock.judge(1.0, now=1003.0) == "stale"
    assert clock.judge(4.0, now=1006.0) == "stale"
    assert clock.judge(6.5, now=1008.5) is None and clock.resets == 1
    assert clock.judge(7.0, now=1009.0) is None
    b = SiteBounds(-2, -2, 7, 6)
    ok = InterceptTarget(site="s", t=7.0, t_target=10.0, track_id=1, x=1, y=1, covert_score=1)
    assert target_problem(ok, b) is None
    assert target_problem(ok.model_copy(update={"x": 50.0}), b) == "outside_map"
    assert target_problem(ok.model_copy(update={"t_target": 6.0}), b) == "bad_time"


def test_site_bounds() -> None:
    b = SiteBounds(-2, -2, 7, 6)
    assert b.inside(np.array([[0, 0], [7, 6], [7.1, 0], [np.nan, 0]])).tolist() == [True, True, False, False]


def _blobs(xy: list[list[float]], t: float = 1.0) -> bytes:
    arr = np.array(xy, dtype=np.float64)
    n = len(arr)
    data = {"site": "s", "camera": "c", "seq": 0, "t": t, "image_size": [640, 480],
            "ground_xy": array_to_wire(arr), "bbox": array_to_wire(np.zeros((n, 4))),
            "foot_px": array_to_wire(np.zeros((n, 2))), "area_px": array_to_wire(np.ones(n)),
            "area_m2": array_to_wire(np.ones(n)), "marker": array_to_wire(np.zeros(n))}
    return msgpack.packb({"v": SCHEMA_VERSION, "kind": "blobs", "data": data}, use_bin_type=True)


@pytest.mark.parametrize("xy,t", [([[1e39, 0.0]], 1.0), ([[np.nan, 0.0]], 1.0), ([[np.inf, 0.0]], 1.0),
                                  ([[0.0, 0.0]], float("nan")), ([[0.0, 0.0]], 1e39)])
def test_blob_batches_beyond_float32_or_not_finite_are_invalid(xy: list[list[float]], t: float) -> None:
    with pytest.raises(DecodeError):
        decode(_blobs(xy, t), BlobBatch)
    assert len(decode(_blobs([[1.0, 2.0]]), BlobBatch)) == 1


def test_scalar_fields_are_finite() -> None:
    for bad in (float("nan"), float("inf"), 1e39):
        with pytest.raises(ValueError):
            InterceptTarget(site="s", t=0, t_target=1, track_id=1, x=bad, y=0, covert_score=1)
        with pytest.raises(ValueError):
            RobotPose(site="s", t=0, x=0, y=0, yaw=bad)
        with pytest.raises(ValueError):
            TrackSet(site="s", seq=0, t=bad)
    with pytest.raises(ValueError):
        InterceptTarget(site="s", t=0, t_target=1, track_id=2**60, x=0, y=0, covert_score=1)


def test_role_override_follows_its_person_to_a_successor_track() -> None:
    """A fusion restart renumbers everyone: the guard's override moves to the new track born
    where the guard was lost, not to the other person nearby later, and never to an older id."""
    ro = RoleOverrides(ttl_s=10.0)
    assert ro.assign(5, "guard", known=True, t=0.0)
    xy = np.array
    tracks = {5: (0.0, 10.0, xy([1.0, 1.0])), 6: (0.0, 12.0, xy([1.2, 1.0])),
              1001: (10.4, 12.0, xy([1.6, 1.2])), 1002: (10.4, 12.0, xy([4.0, 4.0])),
              1003: (20.0, 21.0, xy([1.0, 1.0]))}
    assert ro.follow(tracks, 10.5) == [], "not lost yet"
    assert ro.follow(tracks, 12.0) == [(5, 1001)]
    assert ro.roles == {1001: "guard"}


def test_unwritable_id_folder_is_not_fatal(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    ids = IdReservation(blocker / "ids.json", block=10)  # a folder under a file: cannot exist
    assert ids.start() == 1 and ids.failed
    ids.ensure(10)
    assert ids.reserved == 20
