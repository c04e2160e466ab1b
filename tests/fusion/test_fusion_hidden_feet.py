"""Foot-hidden measurements (edge/occluders.py) in the tracker: presence, not a pull."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.fusion.params import FilterParams, HiddenParams, TrackerParams
from darkpath.fusion.tracker import Tracker
from darkpath.schemas.tracks import TRACK_CONFIRMED as CONFIRMED

FPS = 15.0


def _run(flag: bool | None, seconds: float = 6.0, only_hidden_after: float | None = None):
    """A person walking at 0.8 m/s along x, seen by cam0 correctly and by cam1 over a box: its
    foot point lies beyond him along +y, 0.2 m growing to 1.6 m. Returns the ids matched to him
    per frame and the distance of the matched track."""
    rng = np.random.default_rng(3)
    tr = Tracker(TrackerParams(filter=FilterParams(seed=1)))
    ids, err = [], []
    n = int(seconds * FPS)
    for k in range(n):
        t = k / FPS
        truth = np.array([1.0 + 0.8 * t, 2.0])
        shift = 0.2 + 1.4 * k / (n - 1)
        if only_hidden_after is None or t < only_hidden_after:
            tr.push("cam0", k, t, truth[None] + rng.normal(0, 0.05, (1, 2)))
        hidden = None if flag is None else np.array([flag])
        tr.push("cam1", k, t + 0.003, truth[None] + [0.0, shift] + rng.normal(0, 0.05, (1, 2)),
                None, hidden)
        tab = tr.cycle(t + 0.03)
        ok = (tab.status == CONFIRMED) & ~tab.coasting
        if ok.any():
            d = np.hypot(*(tab.mean[ok] - truth).T)
            j = int(np.argmin(d))
            ids.append(int(tab.ids[ok][j]) if d[j] < 1.0 else -1)
            err.append(float(d[j]))
        else:
            ids.append(-1)
            err.append(np.inf)
    return np.array(ids), np.array(err)


def test_unflagged_displaced_measurements_break_a_seen_track() -> None:
    ids, err = _run(None)
    seen = ids[ids >= 0]
    # the filter sits between the two cameras and is lost or replaced: the case being fixed
    assert len(set(seen.tolist())) > 1 or np.mean(ids < 0) > 0.2 or np.max(err[20:]) > 0.5


def test_flagged_displaced_measurements_do_not_pull_or_delete_a_seen_track() -> None:
    ids, err = _run(True)
    late = ids[10:]
    assert np.all(late >= 0) and len(set(late.tolist())) == 1
    assert np.max(err[10:]) < 0.3


def test_a_track_seen_only_with_hidden_feet_stays_alive() -> None:
    ids, _ = _run(True, seconds=4.0, only_hidden_after=2.0)
    # cam0 stops seeing him at 2 s; cam1's hidden-foot blobs keep the same track alive
    late = ids[int(2.5 * FPS):]
    assert np.all(late == ids[int(1.5 * FPS)]) and late[0] >= 0


def test_hidden_flag_must_match_the_measurements() -> None:
    tr = Tracker(TrackerParams())
    assert not tr.push("cam0", 0, 0.0, np.zeros((2, 2)), None, np.array([True]))
    assert tr.counters["batches_malformed"] == 1
    assert tr.push("cam0", 1, 0.0, np.zeros((2, 2)), None, np.array([True, False]))
    with pytest.raises(Exception, match=r"HiddenParams\.sigma_m"):
        HiddenParams(sigma_m=-1.0)


def _ghost_run(shift: float, seconds: float = 5.0, **over) -> set[int]:
    """cam0 sees a walking person's feet; cam1 sees him over a box, its hidden-foot ground
    point ``shift`` m beyond him (past the gate). Returns the ids of every reported track."""
    rng = np.random.default_rng(5)
    tr = Tracker(TrackerParams(filter=FilterParams(seed=2), hidden=HiddenParams(**over)))
    reported: set[int] = set()
    for k in range(int(seconds * FPS)):
        t = k / FPS
        truth = np.array([1.0 + 0.8 * t, 2.0])
        tr.push("cam0", k, t, truth[None] + rng.normal(0, 0.05, (1, 2)))
        tr.push("cam1", k, t + 0.003, truth[None] + [0.0, shift] + rng.normal(0, 0.05, (1, 2)),
                None, np.array([True]))
        tab = tr.cycle(t + 0.03)
        reported.update(tab.ids[tab.reported()].tolist())
    return reported


def test_hidden_feet_beyond_the_gate_start_no_ghost_beside_the_person() -> None:
    # without the rule the displaced blobs cluster, start and confirm a second track
    assert len(_ghost_run(1.6, explain_m=0.0, start_tracks=True)) == 2
    assert len(_ghost_run(1.6, start_tracks=True)) == 1
    assert len(_ghost_run(1.9, start_tracks=True)) == 1
    # by default hidden feet start nothing, however far from the person their guess lands
    assert len(_ghost_run(4.0)) == 1
    assert len(_ghost_run(4.0, start_tracks=True)) == 2


def _entering(start_tracks: bool) -> tuple[set[int], Tracker]:
    rng = np.random.default_rng(6)
    tr = Tracker(TrackerParams(filter=FilterParams(seed=3),
                               hidden=HiddenParams(start_tracks=start_tracks)))
    reported: set[int] = set()
    for k in range(int(3.0 * FPS)):
        t = k / FPS
        guard = np.array([1.0, 1.0 + 0.5 * t])
        intruder = np.array([6.0 + 0.7 * t, 4.0])  # feet cut by the image border all along
        tr.push("cam0", k, t, guard[None] + rng.normal(0, 0.05, (1, 2)))
        tr.push("cam1", k, t + 0.003, intruder[None] + rng.normal(0, 0.05, (1, 2)), None,
                np.array([True]))
        tab = tr.cycle(t + 0.03)
        r = tab.reported()
        near = np.hypot(*(tab.mean[r] - intruder).T) < 1.0
        reported.update(tab.ids[r][near].tolist())
    return reported, tr


def test_a_person_entering_with_hidden_feet_far_from_everyone_starts_a_track() -> None:
    reported, tr = _entering(start_tracks=True)
    assert len(reported) == 1
    assert tr.counters["tracks_started"] == 2


def test_by_default_only_seen_feet_start_tracks() -> None:
    reported, tr = _entering(start_tracks=False)
    assert not reported
    assert tr.counters["tracks_started"] == 1  # the guard's


def test_hidden_explain_m_must_not_be_negative() -> None:
    with pytest.raises(Exception, match=r"HiddenParams\.explain_m"):
        HiddenParams(explain_m=-0.5)
