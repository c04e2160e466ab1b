"""The feed the scorer service and replay share: rate limit, fresh confirmed tracks, robot."""

from __future__ import annotations

import numpy as np

from darkpath.schemas.models import TrackSet
from darkpath.scorer.classifier import Calibration
from darkpath.scorer.feed import TrackFeed
from darkpath.scorer.online import OnlineScorer
from tests.scorer.scorer_fixtures import hall_vhat, hall_with_corridor

CAL = Calibration(("mean_general_visibility",), (0.5,), (0.1,), (-3.0,), 0.0, 0.5)


def _set(t: float, last_update: list[float], status: list[int]) -> TrackSet:
    n = len(status)
    xy = np.array([[2.0 + i, 3.0] for i in range(n)])
    return TrackSet(site="s", seq=0, t=t, ids=np.arange(1, n + 1, dtype=np.int64),
                    status=np.array(status, np.uint8), mean=xy, cov=np.tile(np.eye(2), (n, 1, 1)),
                    spread=np.ones(n), velocity=np.zeros((n, 2)), age=np.ones(n),
                    hits=np.ones(n, np.int64), last_update=np.array(last_update),
                    friendly=np.zeros(n))


def test_feed_filters_rate_limits_and_matches_the_robot():
    grid = hall_with_corridor()
    sc = OnlineScorer(grid, hall_vhat(grid), CAL)
    feed = TrackFeed(sc, update_hz=2.0)
    # track 1 fresh and confirmed, 2 coasting (stale), 3 tentative, 4 at the robot's pose
    ev = feed.push(_set(0.0, [0.0, -2.0, 0.0, 0.0], [1, 1, 0, 1]), robot_xy=np.array([5.1, 3.0]))
    assert ev == [] and set(sc.tracks) == {1, 4}
    assert sc.tracks[4].role == "robot" and sc.tracks[1].role == "unknown"
    assert feed.push(_set(0.2, [0.2, 0.2, 0.2, 0.2], [1, 1, 1, 1])) is None  # within 1/update_hz
    assert feed.skipped == 1
    feed.push(_set(0.5, [0.5, 0.5, 0.5, 0.5], [1, 1, 1, 1]))  # no fresh pose: robot kept
    assert sc.tracks[4].role == "robot" and set(sc.tracks) == {1, 2, 3, 4}
