"""Per-track metrics and the covert classifier."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from darkpath.scorer.classifier import (
    PAPER_FEATURES,
    Calibration,
    CalibrationError,
    calibrate,
    feature_matrix,
)
from darkpath.scorer.dark_path import dark_path
from darkpath.scorer.grid import MapError, OccupancyGrid
from darkpath.scorer.metrics import GuardTrack, headings_from_track, speeds, track_metrics
from tests.scorer.scorer_fixtures import (
    GOAL,
    START,
    guard_patrol,
    hall_vhat,
    hall_with_corridor,
    walk,
)


@pytest.fixture(scope="module")
def hall():
    grid = hall_with_corridor()
    return grid, hall_vhat(grid)


def test_metrics_missing_without_guard_never_zero(hall):
    grid, vhat = hall
    t, xy = walk(dark_path(grid, START, GOAL, None, 0.0).xy, 1.0, 0.2)
    m = track_metrics(grid, t, xy, guards=(), vhat=vhat)
    assert np.isnan(m.mean_sentry_proximity) and np.isnan(m.time_in_view_fraction)
    d = m.to_dict()
    assert d["mean_sentry_proximity"] is None and "mean_sentry_proximity" in d["missing"]
    assert d["mean_general_visibility"] is not None and 0 < d["mean_general_visibility"] <= 1
    m2 = track_metrics(grid, t, xy, guards=(), vhat=None)
    assert np.isnan(m2.mean_general_visibility) and np.isnan(m2.dark_path_conformity)
    # a guard who left before the track started is no guard either
    gt, gxy = guard_patrol(5.0, 0.2)
    m3 = track_metrics(grid, t + 100.0, xy, [GuardTrack(gt, gxy)], vhat)
    assert np.isnan(m3.mean_sentry_proximity)


def test_covert_route_scores_lower_visibility_than_overt(hall):
    grid, vhat = hall
    gt, gxy = guard_patrol(60.0, 0.2)
    guard = GuardTrack(gt, gxy)
    t_o, xy_o = walk(dark_path(grid, START, GOAL, vhat, 0.0).xy, 1.2, 0.2)
    t_c, xy_c = walk(dark_path(grid, START, GOAL, vhat, 6.0).xy, 0.7, 0.2)
    mo = track_metrics(grid, t_o, xy_o, [guard], vhat)
    mc = track_metrics(grid, t_c, xy_c, [guard], vhat)
    assert mc.mean_sentry_proximity < mo.mean_sentry_proximity
    assert mc.time_in_view_fraction < mo.time_in_view_fraction
    assert mc.mean_general_visibility < mo.mean_general_visibility
    assert mc.dark_path_conformity > 0.8 > -0.8 > mo.dark_path_conformity
    assert mo.mean_speed == pytest.approx(1.2, rel=0.05)
    assert mc.mean_speed == pytest.approx(0.7, rel=0.05)
    assert 0 <= mo.time_in_view_fraction <= 1 and mo.time_in_view_s > 0


def test_speed_statistics_and_stops():
    t = np.arange(0, 20.0, 0.1)
    x = np.where(t < 10, t * 1.0, 10.0)  # walks 10 s at 1 m/s, then stands 10 s
    xy = np.stack([x, np.zeros_like(x)], 1)
    sp = speeds(t, xy, 0.5)
    assert np.median(sp[(t > 1) & (t < 9)]) == pytest.approx(1.0)
    grid = OccupancyGrid(np.zeros((10, 60), dtype=bool), 0.25, (-1.0, -1.0))
    m = track_metrics(grid, t, xy)
    assert m.stopped_fraction == pytest.approx(0.5, abs=0.05)
    assert m.mean_speed == pytest.approx(0.5, abs=0.05)


def test_guard_heading_from_motion_held_when_stopped():
    t = np.arange(0, 12.0, 0.2)
    x = np.where(t < 6, 0.0, 0.0)
    y = np.where(t < 6, t, 6.0)  # walks +y, then stops
    h = headings_from_track(t, np.stack([x, y], 1))
    assert np.isnan(h[0])  # causal: before the first motion the facing is unknown
    assert np.allclose(h[(t > 0) & (t < 5)], np.pi / 2) and np.allclose(h[t > 8], np.pi / 2)
    t2 = np.arange(0, 5.0, 0.5)
    assert np.isnan(headings_from_track(t2, np.zeros((len(t2), 2)))).all()


def test_guard_fov_faces_motion(hall):
    grid, vhat = hall
    t = np.arange(0, 10.0, 0.2)
    guard = GuardTrack(t, np.stack([4.0 + 0.5 * t, np.full_like(t, 2.0)], 1))  # walks +x
    ahead = np.stack([np.full_like(t, 12.0), np.full_like(t, 2.5)], 1)
    behind = np.stack([np.full_like(t, 1.0), np.full_like(t, 2.5)], 1)
    assert track_metrics(grid, t, ahead, [guard], vhat).time_in_view_fraction == 1.0
    assert track_metrics(grid, t, behind, [guard], vhat).time_in_view_fraction == 0.0


def test_track_errors(hall):
    grid, vhat = hall
    t = np.arange(5.0)
    with pytest.raises(MapError, match="outside the map"):
        track_metrics(grid, t, np.stack([t, t * 10], 1), vhat=vhat)
    with pytest.raises(ValueError, match="increasing"):
        track_metrics(grid, t[::-1], np.ones((5, 2)), vhat=vhat)
    with pytest.raises(ValueError, match="NaN"):
        track_metrics(grid, t, np.full((5, 2), np.nan), vhat=vhat)
    with pytest.raises(MapError, match="no free cells"):
        track_metrics(OccupancyGrid(np.ones((4, 4), bool), 1.0), t[:2], np.ones((2, 2)))
    # a point inside an obstacle (tracking noise) is read at the nearest free cell
    xy = np.array([[3.0, 7.2], [3.2, 7.2], [3.4, 7.3]])  # the wall spans y 7.0-7.5
    m = track_metrics(grid, t[:3], xy, vhat=vhat)
    assert 0 < m.mean_general_visibility <= 1


def test_calibration_fits_separates_and_round_trips(tmp_path):
    rng = np.random.default_rng(7)
    covert = np.column_stack([rng.normal(0.05, 0.02, 8), rng.normal(0.3, 0.05, 8)])
    overt = np.column_stack([rng.normal(0.25, 0.05, 8), rng.normal(0.7, 0.05, 8)])
    x = np.vstack([covert, overt])
    y = np.r_[np.ones(8), np.zeros(8)]
    cal = calibrate(x, y, PAPER_FEATURES)
    s = cal.scores(x)
    assert ((s >= cal.threshold) == (y == 1)).all()
    assert all(w < 0 for w in cal.weights)  # lower visibility -> more covert
    assert ((s >= 0) & (s <= 1)).all()
    back = Calibration.load(cal.save(tmp_path / "cal.json"))
    assert back == cal
    # a missing feature neither raises nor lowers the score: as if at the training mean
    row = {"mean_sentry_proximity": None, "mean_general_visibility": 0.3}
    at_mean = {"mean_sentry_proximity": cal.mean[0], "mean_general_visibility": 0.3}
    assert cal.score(row) == pytest.approx(cal.score(at_mean))
    assert np.isnan(feature_matrix([row], PAPER_FEATURES)[0, 0])


def test_calibration_errors(tmp_path):
    with pytest.raises(CalibrationError, match="both covert and overt"):
        calibrate(np.ones((4, 2)), np.ones(4), PAPER_FEATURES)
    with pytest.raises(CalibrationError, match="do not match"):
        calibrate(np.ones((4, 3)), np.r_[1, 0, 1, 0], PAPER_FEATURES)
    with pytest.raises(CalibrationError, match="missing on every run"):
        calibrate(np.column_stack([np.full(4, np.nan), np.arange(4.0)]), np.r_[1, 0, 1, 0], PAPER_FEATURES)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"features": ["a"], "mean": [0], "std": [0], "weights": [1],
                               "bias": 0, "threshold": 0.5}))  # fmt: skip
    with pytest.raises(CalibrationError, match="std"):
        Calibration.load(bad)
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        Calibration.load(bad)


def test_a_few_points_off_the_map_are_left_out_and_counted(hall):
    """Tracker output at the map's edge (a foot point projected past a wall): the track is
    scored on its points on the map; a guard off the map is absent there, not an error."""
    grid, vhat = hall
    t = np.arange(0, 10.0, 0.5)
    xy = np.stack([np.full_like(t, 3.0), np.full_like(t, 2.5)], 1)
    on_map = track_metrics(grid, t, xy, vhat=vhat)
    xy_off = xy.copy()
    xy_off[:3] = [-5.0, 2.5]  # 3 of 20 points 5 m off the map
    m = track_metrics(grid, t, xy_off, vhat=vhat)
    assert m.off_map_samples == 3 and m.n_samples == 17
    assert m.mean_general_visibility == pytest.approx(on_map.mean_general_visibility)
    gxy = np.stack([4.0 + 0.5 * t, np.full_like(t, 2.0)], 1)
    gxy[-4:] = [-6.0, 2.0]  # the guard's last 2 s projected off the map
    ahead = np.stack([np.full_like(t, 12.0), np.full_like(t, 2.5)], 1)
    seen = track_metrics(grid, t, ahead, [GuardTrack(t, gxy)], vhat)
    assert 0.0 < seen.time_in_view_fraction <= 1.0
    assert seen.off_map_samples == 0


def test_guard_samples_beyond_the_map_are_absent_not_an_error(hall):
    """Tracker output for a guard can stray beyond the map (a foot point behind a wall): those
    samples count as the guard being absent, and are counted, instead of failing the scoring."""
    grid, vhat = hall
    gt, gxy = guard_patrol(60.0, 0.2)
    t, xy = walk(dark_path(grid, START, GOAL, vhat, 0.0).xy, 1.2, 0.2)
    ref = track_metrics(grid, t, xy, [GuardTrack(gt, gxy)], vhat)
    x1 = grid.extent[1]
    stray = gxy.copy()
    off = (gt > t[0] + 0.3 * (t[-1] - t[0])) & (gt < t[0] + 0.6 * (t[-1] - t[0]))
    stray[off, 0] = x1 + 3.0  # far beyond the near-map margin
    m = track_metrics(grid, t, xy, [GuardTrack(gt, stray)], vhat)
    assert m.guard_samples_off_map > 0
    assert np.isfinite(m.mean_sentry_proximity) and 0 <= m.time_in_view_fraction <= 1
    # absent for a while, the guard sees the track no more than when he was there throughout
    assert m.time_in_view_fraction <= ref.time_in_view_fraction + 1e-9
    assert ref.guard_samples_off_map == 0


def test_stops_at_dark_cover_and_in_the_open(hall):
    """Standing in the back corridor (dark, next to the wall) counts as a cover stop; standing
    in the middle of the hall as an open stop; the two add up to the time stopped."""
    grid, vhat = hall
    t = np.arange(0.0, 20.0, 0.2)
    corridor = np.stack([np.full_like(t, 7.5), np.full_like(t, 7.9)], 1)
    hall_mid = np.stack([np.full_like(t, 7.5), np.full_like(t, 3.5)], 1)
    mc = track_metrics(grid, t, corridor, vhat=vhat)
    mo = track_metrics(grid, t, hall_mid, vhat=vhat)
    assert mc.cover_fraction == pytest.approx(1.0) and mc.cover_stop_fraction == pytest.approx(1.0)
    assert mc.open_stop_fraction == pytest.approx(0.0, abs=1e-12)
    assert mo.cover_fraction == 0.0 and mo.open_stop_fraction == pytest.approx(1.0)
    for m in (mc, mo):
        assert m.cover_stop_fraction + m.open_stop_fraction == pytest.approx(m.stopped_fraction)


def test_watched_stop_contrast_follows_the_guards_gaze(hall):
    """A person who stands while the guard walks towards him and walks while the guard walks
    away has a positive contrast; one who does the opposite a negative one."""
    grid, vhat = hall
    gt, gxy = guard_patrol(40.0, 0.2)  # -x for 20 s, then +x
    t = gt
    towards = np.gradient(gxy[:, 0], t) < 0  # the guard faces -x, where the person is
    px = np.full_like(t, 0.8)  # always ahead of the guard while he walks -x
    guard = [GuardTrack(gt, gxy)]
    py = 0.5 + np.cumsum(np.where(towards, 0.0, 0.3 * 0.2))
    contingent = track_metrics(grid, t, np.stack([px, py], 1), guard, vhat)
    py2 = 0.5 + np.cumsum(np.where(towards, 0.3 * 0.2, 0.0))
    opposite = track_metrics(grid, t, np.stack([px, py2], 1), guard, vhat)
    assert contingent.watched_stop_contrast > 0.5
    assert opposite.watched_stop_contrast < -0.5
    assert contingent.gaze_contingency > 0 > opposite.gaze_contingency
    # nothing stands between them: he sees what he looks at, so sight follows gaze
    assert contingent.sight_contingency > 0.5 and opposite.sight_contingency < -0.5


def test_cover_stop_share_counts_where_each_stop_begins(hall):
    """Walks 5 s, then stands: in the dark corridor by the wall the one stop is a cover stop,
    in the middle of the hall it is not; a person who never stops has no share (missing)."""
    grid, vhat = hall
    t = np.arange(0.0, 20.0, 0.2)
    x = 5.0 + 0.5 * np.minimum(t, 5.0)
    corridor = track_metrics(grid, t, np.stack([x, np.full_like(t, 7.9)], 1), vhat=vhat)
    hall_mid = track_metrics(grid, t, np.stack([x, np.full_like(t, 3.5)], 1), vhat=vhat)
    walker = track_metrics(grid, t, np.stack([1.0 + 0.5 * t, np.full_like(t, 3.5)], 1), vhat=vhat)
    assert corridor.stops_per_min * 20.0 / 60.0 == pytest.approx(1.0, abs=0.02)
    assert corridor.cover_stop_share == 1.0 and hall_mid.cover_stop_share == 0.0
    assert math.isnan(walker.cover_stop_share) and "cover_stop_share" in walker.to_dict()["missing"]


def test_unit_model_weights_every_cue_by_its_direction():
    rng = np.random.default_rng(2)
    names = ("open_stop_fraction", "cover_fraction", "stops_per_min")
    covert = np.column_stack([rng.normal(0.02, 0.01, 10), rng.normal(0.7, 0.1, 10),
                              rng.normal(6.0, 1.0, 10)])
    overt = np.column_stack([rng.normal(0.2, 0.05, 10), rng.normal(0.3, 0.1, 10),
                             rng.normal(2.0, 1.0, 10)])
    x = np.vstack([covert, overt])
    y = np.r_[np.ones(10), np.zeros(10)]
    cal = calibrate(x, y, names, model="unit")
    w = np.array(cal.weights)
    assert w[0] < 0 < w[1] and np.allclose(np.abs(w), abs(w[0]))
    assert ((cal.scores(x) >= cal.threshold) == (y == 1)).all()
    with pytest.raises(CalibrationError, match="covert direction"):
        calibrate(x[:, :1], y, ("duration_s",), model="unit")
    with pytest.raises(CalibrationError, match="model must be"):
        calibrate(x, y, names, model="forest")


def test_tracking_jitter_on_a_standing_person_makes_no_stops():
    """Walks 10 s, then stands 20 s with 5 cm of position noise at 5 Hz: one stop, whatever
    the jitter (stopped below stopped_speed, moving again only from start_speed)."""
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 30.0, 0.2)
    x = np.minimum(t, 10.0)
    xy = np.stack([x, np.zeros_like(x)], 1) + rng.normal(0.0, 0.05, (len(t), 2))
    grid = OccupancyGrid(np.zeros((12, 60), dtype=bool), 0.25, (-1.5, -1.5))
    m = track_metrics(grid, t, xy)
    assert m.stops_per_min * (t[-1] - t[0]) / 60.0 == pytest.approx(1.0)
    assert m.stopped_fraction == pytest.approx(2 / 3, abs=0.05)
