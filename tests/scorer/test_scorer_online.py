"""The online scorer: running metrics, hysteresis, intercept targets, roles."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from darkpath.scorer.classifier import Calibration
from darkpath.scorer.grid import MapError, OccupancyGrid, free_components
from darkpath.scorer.metrics import MetricParams
from darkpath.scorer.online import OnlineParams, OnlineScorer
from tests.scorer.scorer_fixtures import hall_vhat, hall_with_corridor

# covert score from general visibility alone: low visibility -> high score
CAL = Calibration(("mean_general_visibility",), (0.5,), (0.1,), (-3.0,), 0.0, 0.5)


@pytest.fixture(scope="module")
def hall():
    grid = hall_with_corridor()
    return grid, hall_vhat(grid)


def test_hysteresis_and_min_duration(hall):
    grid, vhat = hall
    params = OnlineParams(min_duration_s=4.0, alert_margin=0.1)
    sc = OnlineScorer(grid, vhat, CAL, params)
    history = []
    dt = 0.5
    # 12 s along the hidden corridor (y = 8 m), then 30 s out in the open hall (y = 3 m)
    for k in range(84):
        t = k * dt
        xy = np.array([[1.0 + 0.3 * t % 13, 8.0 if t < 12 else 3.0]])
        events = sc.update(t, [7], xy, np.array([[0.6, 0.0]]))
        st = sc.tracks[7]
        history.append((t, st.score, st.alerted, [e.kind for e in events]))
    thr, m = CAL.threshold, params.alert_margin
    raised = [h for h in history if "raised" in h[3]]
    cleared = [h for h in history if "cleared" in h[3]]
    assert len(raised) == 1 and len(cleared) == 1
    assert raised[0][0] >= 4.0 and raised[0][1] >= thr + m
    assert cleared[0][1] <= thr - m and cleared[0][0] > raised[0][0]
    for (_, _, a0, _), (_, s1, a1, _) in itertools.pairwise(history):
        if a0 and not a1:
            assert s1 <= thr - m
        if not a0 and a1:
            assert s1 >= thr + m
        if thr - m < s1 < thr + m:
            assert a1 == a0  # inside the band nothing changes
    assert sc.verdict(7) == "overt"
    mets = sc.tracks[7].metrics()
    assert mets["mean_sentry_proximity"] is None  # no guard: missing, not zero
    assert mets["mean_general_visibility"] is not None


def test_alert_carries_reachable_free_intercept(hall):
    grid, vhat = hall
    sc = OnlineScorer(grid, vhat, CAL, OnlineParams(min_duration_s=1.0, intercept_horizon_s=5.0))
    labels = free_components(grid)
    raised = []
    for k in range(20):
        # in the corridor heading +y at 1 m/s: straight ahead is solid wall and the map edge
        raised += sc.update(k * 0.5, [3], np.array([[6.0, 8.2]]), np.array([[0.2, 1.0]]))
    ev = [e for e in raised if e.kind == "raised"]
    assert ev and ev[0].intercept is not None
    target = np.array(ev[0].intercept)
    rc = grid.world_to_cell(target)
    here = grid.world_to_cell(np.array([6.0, 8.2]))
    assert grid.free[rc[0], rc[1]]
    assert labels[rc[0], rc[1]] == labels[here[0], here[1]]
    assert np.hypot(*(target - [7.0, 8.2])) < 1.0  # nearest reachable cell to the prediction
    # in the open, the target is simply the prediction's cell
    sc.tracks[3].xy = np.array([5.0, 3.0])
    sc.tracks[3].vel = np.array([1.0, 0.0])
    open_target = sc.intercept_target(3)
    assert open_target is not None
    assert np.allclose(open_target, grid.cell_to_world(grid.world_to_cell([10.0, 3.0])))


def test_guard_gives_sentry_metrics_and_roles(hall):
    grid, vhat = hall
    sc = OnlineScorer(grid, vhat, CAL)
    for k in range(20):
        t = k * 0.5
        xy = np.array([[2.0 + 0.5 * t, 2.0], [9.0, 3.0], [5.0, 8.2]])
        vel = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
        sc.update(t, [1, 2, 3], xy, vel, friendly=np.array([0.9, 0.1, np.nan]))
    assert sc.tracks[1].role == "guard" and sc.tracks[2].role == "unknown"
    m2, m3 = sc.tracks[2].metrics(), sc.tracks[3].metrics()
    assert m2["time_in_view_fraction"] == pytest.approx(1.0)  # in front of the guard, in the hall
    assert m3["time_in_view_fraction"] == 0.0  # behind the wall: seen never, but not missing
    assert m2["mean_sentry_proximity"] > m3["mean_sentry_proximity"] == 0.0
    assert sc.verdict(1) == "friendly"
    sc.set_role(2, "guard")
    sc.update(10.0, [1, 2, 3], np.array([[7.0, 2.0], [9.0, 3.0], [5.0, 8.2]]), np.zeros((3, 2)))
    assert sc.tracks[2].role == "guard"
    sc.set_role(2, None)
    with pytest.raises(ValueError, match="role"):
        sc.set_role(2, "boss")
    # the paper's rule: the first to enter is the guard, the second the intruder
    sc2 = OnlineScorer(grid, vhat, CAL, OnlineParams(second_entry_is_intruder=True))
    sc2.update(0.0, [10], np.array([[2.0, 2.0]]), np.zeros((1, 2)))
    sc2.update(1.0, [10, 11, 12], np.array([[2.0, 2.0], [3, 3], [4, 4]]), np.zeros((3, 2)))
    assert [sc2.tracks[i].role for i in (10, 11, 12)] == ["guard", "intruder", "unknown"]


def test_bad_updates_do_not_crash(hall):
    grid, vhat = hall
    sc = OnlineScorer(grid, vhat, CAL)
    sc.update(0.0, [1, 2], np.array([[100.0, 2.0], [np.nan, 1.0]]), np.zeros((2, 2)))
    assert sc.dropped_outside == 2 and not sc.tracks
    with pytest.raises(ValueError, match="roles"):
        sc.update(1.0, [1], np.array([[2.0, 2.0]]), np.zeros((1, 2)), roles=["guard", "robot"])
    with pytest.raises(MapError, match="no free cells"):
        OnlineScorer(OccupancyGrid(np.ones((3, 3), bool), 1.0), None)
    # lost tracks are forgotten after the timeout
    sc.update(2.0, [5], np.array([[2.0, 2.0]]), np.zeros((1, 2)))
    sc.update(20.0, [6], np.array([[2.0, 2.0]]), np.zeros((1, 2)))
    assert 5 not in sc.tracks and 6 in sc.tracks


def test_past_is_prepended_to_the_route(hall):
    """A track's past (rows from before the tracker reported it) moves its start back and
    opens its path, whether it comes before the track's first update or after."""
    grid, vhat = hall
    sc = OnlineScorer(grid, vhat, CAL, OnlineParams(metric=MetricParams(path_spacing_m=0.3)))
    past7 = np.array([[0.0, 7, 1.0, 3.0], [0.2, 7, 1.2, 3.0], [0.4, 7, 1.4, 3.0]])
    sc.add_past(past7)  # before the first update: kept for the track
    assert 7 not in sc.tracks
    for k in range(5):
        t = 0.6 + 0.5 * k
        sc.update(t, [7, 8], np.array([[1.6 + 0.3 * k, 3.0], [6.0, 3.0 + 0.3 * k]]),
                  np.array([[0.6, 0.0], [0.0, 0.6]]))
    st = sc.tracks[7]
    assert st.first_t == 0.0 and st.duration_s == pytest.approx(2.6)
    path = np.array(st.path)
    np.testing.assert_allclose(path[:3], [[1.0, 3.0], [1.4, 3.0], [1.9, 3.0]], atol=0.06)
    assert np.all(np.diff(path[:, 0]) > 0)
    sc.add_past(np.array([[0.3, 8, 6.0, 2.4], [0.5, 8, 6.0, 2.7], [9.0, 8, 0.0, 0.0]]))
    st8 = sc.tracks[8]
    assert st8.first_t == 0.3  # the row not earlier than its start is not past
    np.testing.assert_allclose(np.array(st8.path)[:2], [[6.0, 2.4], [6.0, 2.7]], atol=0.06)
    assert sc.tracks[7].first_t == 0.0


def test_online_fed_sample_by_sample_equals_offline(hall):
    """One metric implementation: a track fed to the online scorer one update at a time ends
    with the offline metrics of the same track, to 1e-9, with a guard, stops and a detour."""
    from darkpath.scorer.dark_path import dark_path
    from darkpath.scorer.metrics import GuardTrack, track_metrics
    from tests.scorer.scorer_fixtures import GOAL, START, walk

    grid, vhat = hall
    t, xy = walk(dark_path(grid, START, GOAL, vhat, 6.0).xy, 0.8, 0.2)
    stop = (t > 5.0) & (t < 9.0)  # stands for 4 s, then walks on
    k0 = int(np.argmax(stop))
    xy = np.where(stop[:, None], xy[k0], xy)
    xy = xy + np.random.default_rng(3).normal(0.0, 0.02, xy.shape)
    xy[:, 0] = np.clip(xy[:, 0], 0.05, None)
    gt = t[: len(t) - 10]  # the guard leaves before the track ends
    gxy = np.stack([7.5 + 6.0 * np.cos(2 * np.pi * gt / 40.0), np.full_like(gt, 2.0)], 1)
    off = track_metrics(grid, t, xy, [GuardTrack(gt, gxy)], vhat).to_dict()
    sc = OnlineScorer(grid, vhat, CAL)
    for k in range(len(t)):
        ids = [1, 2] if k < len(gt) else [2]
        pos = np.vstack([gxy[k], xy[k]]) if k < len(gt) else xy[k][None]
        sc.update(float(t[k]), ids, pos, np.zeros((len(ids), 2)),
                  roles=["guard", "unknown"][: len(ids)] if k < len(gt) else ["unknown"])
    on = sc.tracks[2].metrics()
    compared = 0
    for key, v in off.items():
        if key in ("missing", "dark_path_conformity", "off_map_samples", "guard_samples_off_map"):
            continue
        assert (on[key] is None) == (v is None), key
        if v is not None:
            assert on[key] == pytest.approx(v, abs=1e-9, rel=0), key
            compared += 1
    assert compared >= 18
    assert off["stops_per_min"] > 0 and off["gaze_contingency"] is not None
    assert off["sight_contingency"] is not None and off["cover_stop_share"] is not None
    assert sc.conformity(2) == pytest.approx(off["dark_path_conformity"], abs=1e-9)


def test_alerts_and_state_carry_each_cues_contribution(hall):
    from darkpath.scorer.online import alert_message

    grid, vhat = hall
    sc = OnlineScorer(grid, vhat, CAL, OnlineParams(min_duration_s=1.0))
    events = []
    for k in range(20):
        events += sc.update(k * 0.5, [3], np.array([[1.0 + 0.2 * k, 8.2]]), np.zeros((1, 2)))
    raised = [e for e in events if e.kind == "raised"]
    assert raised and set(raised[0].contributions) == {"mean_general_visibility"}
    assert raised[0].contributions["mean_general_visibility"] > 0  # the dark corridor pushed it
    assert "mean_general_visibility +" in alert_message(raised[0])
    row = sc.state()[0]
    assert row["contributions"]["mean_general_visibility"] == pytest.approx(
        CAL.explain(row["metrics"])["mean_general_visibility"])
