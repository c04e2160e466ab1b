"""Open alerts kept across a scorer restart: the file, and the online scorer re-attaching them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from darkpath.scorer.classifier import Calibration
from darkpath.scorer.online import OnlineParams, OnlineScorer
from darkpath.scorer.open_alerts import OpenAlerts
from tests.scorer.scorer_fixtures import hall_vhat, hall_with_corridor

CAL = Calibration(("mean_general_visibility",), (0.5,), (0.1,), (-3.0,), 0.0, 0.5)


def test_persist_reload_clear_and_expire(tmp_path: Path) -> None:
    path = tmp_path / "state" / "scorer-main.alerts.json"
    oa = OpenAlerts(10.0, path)
    oa.raised(7, 100.0, 0.9, (1.5, 2.5))
    oa.raised(8, 101.0, 0.8, (3.0, 1.0))
    oa.cleared(8)
    assert not path.with_suffix(".tmp").exists()
    back = OpenAlerts(10.0, path)  # a restart
    assert set(back.alerts) == {7} and back.alerts[7].position == (1.5, 2.5)
    assert back.alerts[7].t == 100.0 and back.alerts[7].score == 0.9 and back.bad_file == 0
    # track 7 never shows up again: expired one track timeout after the first check
    assert back.expire(set(), 200.0) == []
    assert back.expire({3}, 209.0) == []
    gone = back.expire(set(), 210.5)
    assert [g[0] for g in gone] == [7] and gone[0][1].position == (1.5, 2.5)
    assert back.expired == 1 and OpenAlerts(10.0, path).alerts == {}
    # a live track keeps its open alert
    back.raised(9, 300.0, 0.7, (0.0, 0.0))
    for t in range(300, 340, 5):
        assert back.expire({9}, float(t)) == []
    assert set(OpenAlerts(10.0, path).alerts) == {9}


def test_corrupt_or_odd_file_is_counted_and_ignored(tmp_path: Path) -> None:
    path = tmp_path / "a.json"
    for junk in ("{not json", json.dumps([1, 2]), json.dumps({"x": {"t": 1}}),
                 json.dumps({"1": {"t": 1, "score": 0.5, "position": [1]}}), "\x00\xff"):
        path.write_text(junk)
        oa = OpenAlerts(10.0, path)
        assert oa.alerts == {} and oa.bad_file == 1, junk
        oa.raised(4, 1.0, 0.6, (1.0, 1.0))  # and it writes a good one over it
        assert set(OpenAlerts(10.0, path).alerts) == {4}
    assert OpenAlerts(10.0, tmp_path / "missing.json").bad_file == 0
    ro = tmp_path / "ro"
    ro.write_text("")  # a file where the folder should be: saving fails, counted
    oa = OpenAlerts(10.0, ro / "a.json")
    oa.raised(1, 1.0, 0.6, (1.0, 1.0))
    assert oa.save_failures == 1 and set(oa.alerts) == {1}


def test_bounded_keeps_the_newest(tmp_path: Path) -> None:
    path = tmp_path / "a.json"
    oa = OpenAlerts(10.0, path, max_alerts=3)
    for k in range(5):
        oa.raised(k, float(k), 0.9, (0.0, 0.0))
    assert set(oa.alerts) == {2, 3, 4} and oa.dropped == 2
    path.write_text(json.dumps({str(k): {"t": k, "score": 0.9, "position": [0, 0]} for k in range(10)}))
    back = OpenAlerts(10.0, path, max_alerts=3)
    assert set(back.alerts) == {7, 8, 9}


def test_restored_alert_is_not_raised_again_and_clears_when_lost() -> None:
    grid = hall_with_corridor()
    vhat = hall_vhat(grid)
    params = OnlineParams(min_duration_s=2.0, alert_margin=0.1)

    def run(sc: OnlineScorer, t0: float, n: int) -> list:
        events = []
        for k in range(n):
            t = t0 + k * 0.5
            events += sc.update(t, [7], np.array([[1.0 + 0.1 * k, 8.0]]), np.array([[0.2, 0.0]]))
        return events

    first = OnlineScorer(grid, vhat, CAL, params)
    assert [e.kind for e in run(first, 0.0, 20)] == ["raised"]
    again = OnlineScorer(grid, vhat, CAL, params)  # the restarted scorer
    again.restore_alert(7)
    assert run(again, 20.0, 20) == [] and again.tracks[7].alerted
    assert again.intercept_target(7) is not None
    lost = again.update(60.0, [], np.zeros((0, 2)), np.zeros((0, 2)))
    assert [(e.kind, e.track_id, e.reason) for e in lost] == [("cleared", 7, "track lost")]
    # forgotten before it appears: a new alert for it is raised as usual
    other = OnlineScorer(grid, vhat, CAL, params)
    other.restore_alert(7)
    other.restore_alert(7, False)
    assert [e.kind for e in run(other, 0.0, 20)] == ["raised"]
