"""The friendly marker in the association: a guard's track keeps the guard when an intruder
passes, and nothing changes when no marker is in use."""

from __future__ import annotations

import math

import numpy as np
import pytest

from darkpath.fusion.association import GateParams, associate
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.friendly import FriendlyEvidence, marker_penalty
from darkpath.fusion.params import FilterParams, MarkerParams, TrackerParams
from darkpath.fusion.synthetic import crossing_walkers, measure
from darkpath.fusion.tracker import Tracker

DT = 1.0 / 15.0


def test_marker_penalty_only_for_unmarked_blobs_offered_to_a_believed_friendly() -> None:
    score = np.array([0.0, 0.3, 1.0])
    belief = np.array([0.0, 0.5, 0.95, 1.0])
    pen = marker_penalty(score, belief, miss=0.05, false=0.1)
    assert pen.shape == (3, 4)
    assert np.all(pen >= 0)
    np.testing.assert_array_equal(pen[:, 0], 0.0)  # not believed friendly: no term
    np.testing.assert_array_equal(pen[2], 0.0)  # a marked blob costs nobody
    assert np.all(np.diff(pen[0]) > 0)  # the surer the friend, the dearer an unmarked blob
    assert pen[0, 3] == pytest.approx(math.log(0.9 / 0.05))
    assert pen[1, 2] < pen[0, 2]


def test_belief_is_zero_until_the_track_has_shown_the_marker() -> None:
    ev = FriendlyEvidence(0.05, 3)
    slots = np.arange(3)
    ev.reset(slots, np.array([0.0, 0.5, 3.0]), np.array([4, 4, 4]))
    b = ev.belief(slots, 1.0)
    assert b[0] == 0.0 and b[1] == 0.0
    assert b[2] == pytest.approx(ev.value(slots)[2])
    assert b[2] > 0.6


def test_a_sure_friend_takes_the_marked_blob_not_the_nearer_unmarked_one() -> None:
    mean = np.zeros((1, 2))
    cov = np.eye(2)[None] * 0.04
    z = np.array([[0.55, 0.0], [-0.7, 0.0]])  # unmarked nearer, marked farther
    marker = np.array([0.0, 1.0])
    gp = GateParams()
    assert associate(z, mean, cov, gp).tolist() == [0, -1]
    assert associate(z, mean, cov, gp, marker, np.array([0.95])).tolist() == [-1, 0]
    # not believed friendly, or the term switched off: distance decides
    assert associate(z, mean, cov, gp, marker, np.array([0.0])).tolist() == [0, -1]
    off = MarkerParams(weight_m=0.0)
    assert associate(z, mean, cov, gp, marker, np.array([0.95]), off).tolist() == [0, -1]


def test_a_friend_whose_marker_is_out_of_sight_is_not_starved() -> None:
    """An unmarked blob alone in a sure friend's gate still goes to it, and with two unmarked
    blobs the nearer wins, as without the marker."""
    mean = np.array([[0.0, 0.0], [3.0, 0.0]])
    cov = np.stack([np.eye(2) * 0.04] * 2)
    belief = np.array([0.95, 0.0])
    z = np.array([[0.4, 0.1]])
    assert associate(z, mean, cov, GateParams(), np.zeros(1), belief).tolist() == [0]
    z2 = np.array([[0.4, 0.1], [-0.6, 0.2], [3.1, 0.0]])
    for a in ("optimal", "greedy"):
        gp = GateParams(assignment=a)
        assert associate(z2, mean, cov, gp, np.zeros(3), belief).tolist() == \
            associate(z2, mean, cov, gp).tolist() == [0, -1, 1]


def test_the_marker_term_rejects_bad_inputs() -> None:
    mean = np.zeros((2, 2))
    cov = np.stack([np.eye(2)] * 2)
    with pytest.raises(FusionInputError, match="marker must be"):
        associate(np.zeros((3, 2)), mean, cov, GateParams(), np.zeros(2), np.zeros(2))
    with pytest.raises(FusionInputError, match=r"MarkerParams\.miss"):
        MarkerParams(miss=0.0)
    with pytest.raises(FusionInputError, match=r"MarkerParams\.weight_m"):
        MarkerParams(weight_m=-1.0)
    with pytest.raises(FusionInputError, match=r"MarkerParams\.min_marked"):
        MarkerParams(min_marked=0.0)


def _crossing(seed: int, params: TrackerParams, hide_frames: int = 5, angle: float = 0.6):
    """A marked guard along y = 0 and an unmarked intruder crossing his path at ``angle`` rad,
    both at 1.2 m/s, seen by two cameras (σ 0.15 m); the guard unseen by both for
    ``hide_frames`` frames as they cross (the intruder in front of him). Returns per frame the
    id of the reported track nearest each person (-1: none within 0.7 m) and the times."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 9.0, DT)
    tc = 4.5
    guard = np.column_stack([5.0 + 1.2 * (t - tc), np.zeros_like(t)])
    intruder = np.array([5.0, 0.0]) + (1.2 * (t - tc))[:, None] * np.array(
        [math.cos(angle), math.sin(angle)])
    hidden = np.abs(t - tc) <= hide_frames * DT / 2
    tracker = Tracker(params)
    ids = np.full((t.shape[0], 2), -1)
    for k, tk in enumerate(t):
        for c, cam in enumerate(("cam0", "cam1")):
            xy = [intruder[k] + rng.normal(0.0, 0.15, 2)]
            mk = [0.0]
            if not hidden[k]:
                xy.append(guard[k] + rng.normal(0.0, 0.15, 2))
                mk.append(1.0)
            assert tracker.push(cam, k, tk + 0.004 * c, np.array(xy), np.array(mk))
        table = tracker.cycle(tk + 0.004)
        r = table.reported()
        for j, person in enumerate((guard, intruder)):
            if r.any():
                d = np.hypot(*(table.mean[r] - person[k]).T)
                if d.min() < 0.7:
                    ids[k, j] = table.ids[r][np.argmin(d)]
    return ids, t


def _majority(ids: np.ndarray) -> int:
    ids = ids[ids >= 0]
    assert ids.size, "person not tracked"
    return int(np.bincount(ids).argmax())


@pytest.mark.parametrize("seed", [1, 9, 10, 11, 14])
def test_guard_and_intruder_keep_their_ids_when_the_guard_is_unseen_as_they_cross(
    seed: int,
) -> None:
    """Of seeds 0-15 of this crossing, the paper's association (marker.weight_m 0) loses an
    identity on these five (swaps the ids, or gives the guard's to the intruder; measured when
    the test was written) and on no other; with the marker term on none: the guard's track
    waits for the guard instead of taking the intruder's unmarked blobs."""
    ids, t = _crossing(seed, TrackerParams(filter=FilterParams(seed=seed)))
    before, after = t < 3.5, t > 6.0
    for j in (0, 1):
        assert _majority(ids[before, j]) == _majority(ids[after, j])
    assert _majority(ids[after, 0]) != _majority(ids[after, 1])


def _walkers(seed: int, params: TrackerParams, marker: float | None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    truth = crossing_walkers(30.0, 15.0, rng, n_extra=3)
    batches = measure(truth, rng, cameras={"a": 0.0, "b": 0.004}, clutter_per_frame=1.0)
    tracker = Tracker(params)
    rows = []
    for k in range(0, len(batches), 2):
        for b in batches[k:k + 2]:
            mk = np.full(b.xy.shape[0], marker) if marker is not None else None
            tracker.push(b.camera, b.seq, b.t, b.xy, mk)
        table = tracker.cycle(batches[k].t + 0.004)
        rows.append(np.column_stack([table.rows(), table.friendly[table.reported()]]))
    return np.concatenate(rows)


@pytest.mark.parametrize("marker", [None, 0.0, 1.0])
def test_nothing_changes_when_no_marker_tells_people_apart(marker: float | None) -> None:
    """No marker (scores absent or all 0, as on ETH/UCY), or one everybody wears (all 1):
    the tracks are exactly those of the paper's association."""
    with_term = _walkers(4, TrackerParams(filter=FilterParams(seed=4)), marker)
    off = TrackerParams(filter=FilterParams(seed=4), marker=MarkerParams(weight_m=0.0))
    without = _walkers(4, off, marker)
    assert with_term.shape[0] > 1000
    np.testing.assert_array_equal(with_term, without)
