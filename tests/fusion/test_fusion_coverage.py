"""Coasting through regions no camera sees (fusion/coverage.py, Tracker's p_D rule)."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.coverage import CameraFootprint, CoverageMap, hidden_from
from fusion.errors import FusionInputError
from fusion.tracker import Tracker, TrackerParams

RES = 0.1
SHAPE = (60, 120)  # 6 m x 12 m, origin (0, 0)


def _coverage(hidden_x: tuple[float, float] | None) -> CoverageMap:
    """One camera seeing the whole floor except the band hidden_x[0] < x < hidden_x[1]."""
    occ = np.zeros(SHAPE, dtype=bool)
    view = np.ones(SHAPE, dtype=bool)
    if hidden_x is not None:
        x = (np.arange(SHAPE[1]) + 0.5) * RES
        view[:, (x > hidden_x[0]) & (x < hidden_x[1])] = False
    return CoverageMap.build(occ, RES, (0.0, 0.0), [CameraFootprint("cam0", view, None, 0.0)],
                             margin_cells=0)


def _run(tracker: Tracker, path: np.ndarray, seen: np.ndarray, seed: int = 1) -> list[set[int]]:
    """Feed one walker's measurements (σ 0.05 m) at 15 fps where ``seen``; returns the ids of
    confirmed tracks after every frame."""
    rng = np.random.default_rng(seed)
    ids = []
    for k, (xy, s) in enumerate(zip(path, seen, strict=True)):
        t = k / 15.0
        z = (xy + rng.normal(0, 0.05, 2))[None] if s else np.zeros((0, 2))
        tracker.push("cam0", k, t, z)
        table = tracker.cycle(t + 0.03)
        ids.append({int(i) for i, st in zip(table.ids, table.status, strict=True) if st == 1})
    return ids


def _walk(x0: float, x1: float, speed: float = 1.0, y: float = 3.0) -> np.ndarray:
    n = round(abs(x1 - x0) / speed * 15) + 1
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, y)])


def test_walker_hidden_for_three_seconds_keeps_one_id() -> None:
    path = _walk(1.0, 11.0)  # hidden band 4-7 m: 3 s at 1 m/s
    seen = ~((path[:, 0] > 4.0) & (path[:, 0] < 7.0))
    with_map = _run(Tracker(TrackerParams(seed=0), _coverage((4.0, 7.0))), path, seen)
    assert set().union(*with_map) == {1}, with_map
    assert with_map[-1] == {1}
    # the paper's rule alone deletes the hidden walker and re-births him
    without = _run(Tracker(TrackerParams(seed=0)), path, seen)
    assert len(set().union(*without)) >= 2


def test_walker_who_stops_out_of_sight_is_deleted_within_max_coast() -> None:
    path = np.concatenate([_walk(1.0, 5.0), np.tile([[5.5, 3.0]], (200, 1))])
    seen = path[:, 0] < 4.0
    tracker = Tracker(TrackerParams(seed=0, max_coast_s=2.0), _coverage((4.0, 7.0)))
    ids = _run(tracker, path, seen)
    last_seen = int(np.flatnonzero(seen)[-1])
    alive = [k for k, s in enumerate(ids) if s]
    assert alive[-1] > last_seen + 15  # coasted for more than a second
    assert (alive[-1] - last_seen) / 15.0 <= 2.0 + 0.7  # max_coast_s plus one tau window
    assert tracker.table().ids.size == 0


def test_walker_leaving_the_covered_map_is_deleted_by_the_tau_rule() -> None:
    path = _walk(6.0, 13.5)  # walks off the map's right edge at x = 12
    seen = path[:, 0] < 12.0
    tracker = Tracker(TrackerParams(seed=0, max_coast_s=30.0), _coverage((4.0, 7.0)))
    ids = _run(tracker, path, seen)
    last_seen = int(np.flatnonzero(seen)[-1])
    gone = next(k for k in range(last_seen, len(ids)) if not ids[k])
    assert (gone - last_seen) / 15.0 < 1.0


def test_negative_information_moves_the_cloud_into_the_hidden_band() -> None:
    path = _walk(1.0, 4.6)
    seen = path[:, 0] < 4.0
    tracker = Tracker(TrackerParams(seed=0), _coverage((4.0, 7.0)))
    _run(tracker, path, seen)
    parts = tracker.particles(1)
    assert np.mean((parts[:, 0] > 4.0) & (parts[:, 0] < 7.0)) > 0.8


def test_hidden_from_a_box_shadows_the_floor_behind_it() -> None:
    occ = np.zeros((40, 40), dtype=bool)
    occ[18:22, 18:22] = True  # a 0.4 m box at (2, 2)
    hid = hidden_from(occ, RES, (0.0, 0.0), np.array([-2.0, 2.0]), 4.0, 1.0)
    assert hid[20, 23] and hid[20, 24]  # just behind the box, seen from the left
    assert not hid[20, 15] and not hid[5, 30]  # in front of it, and off to the side
    low = hidden_from(occ, RES, (0.0, 0.0), np.array([-2.0, 2.0]), 4.0, 0.0)
    assert not low.any()  # flat obstacles hide nothing


def test_bad_coverage_input_is_named() -> None:
    with pytest.raises(FusionInputError, match="in_view"):
        CoverageMap.build(np.zeros((4, 4), bool), RES, (0, 0),
                          [CameraFootprint("c", np.ones((3, 3), bool), None, 0.0)])
    with pytest.raises(FusionInputError, match="detect_prob"):
        CoverageMap.build(np.zeros((4, 4), bool), RES, (0, 0), [], detect_prob=0.0)
