"""Actors: guard beat, overt and covert motion, obstacle clearance, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.sim.experiment import simulate
from darkpath.sim.planning import general_visibility_hat
from darkpath.sim.sites import arena


@pytest.fixture(scope="module")
def site():
    return arena()


@pytest.fixture(scope="module")
def runs(site):
    return {label: [simulate(site, label=label, seed=s) for s in (11, 12, 13)]
            for label in ("covert", "overt")}


def _speed(actor, fps=15.0):
    tr = actor.track
    k = np.nonzero(tr.present)[0]
    xy = np.stack([tr.x[k], tr.y[k]], 1)
    return np.linalg.norm(np.diff(xy, axis=0), axis=1) * fps, xy


def test_nobody_walks_through_obstacles(site, runs):
    clear = site.clearance()
    for sc in runs["covert"] + runs["overt"]:
        for a in sc.actors:
            _, xy = _speed(a)
            rc = site.grid.world_to_cell(xy)
            assert site.grid.in_bounds(rc).all()
            assert clear[rc[:, 0], rc[:, 1]].min() >= 0.2 - site.grid.resolution


def test_guard_patrols_a_closed_beat_at_constant_speed(runs):
    for sc in runs["overt"]:
        g = sc.guard
        beat = g.info["beat"]
        assert np.linalg.norm(beat.points[0] - beat.points[-1]) < 0.1  # closed
        v, xy = _speed(g)
        on_beat = np.isfinite(g.info["phase"][g.track.present])[1:]
        walking = v[on_beat][v[on_beat] > 0.2]
        assert np.median(walking) == pytest.approx(g.info["speed"], rel=0.05)
        assert np.percentile(walking, 95) / np.percentile(walking, 5) < 1.3
        # heading is the direction of motion
        k = np.nonzero(g.track.present)[0]
        d = np.diff(xy, axis=0)
        moving = np.linalg.norm(d, axis=1) > 0.03
        ang = np.arctan2(d[moving, 1], d[moving, 0])
        err = np.angle(np.exp(1j * (g.track.heading[k[:-1]][moving] - ang)))
        assert np.median(np.abs(err)) < 0.15


def test_overt_walks_covert_creeps(runs):
    for sc in runs["overt"]:
        v, _ = _speed(sc.intruder)
        moving = v[v > 0.2]
        assert 0.7 < np.median(moving) < 1.5
        assert not sc.intruder.track.crouched.any()
    waits = 0
    for sc in runs["covert"]:
        v, _ = _speed(sc.intruder)
        moving = v[v > 0.1]
        assert np.percentile(moving, 95) <= 0.75  # never runs
        assert 0.25 < np.median(moving) < 0.7
        tr = sc.intruder.track
        assert tr.crouched[tr.present].all()
        waits += (v < 0.05).sum() > 15
    assert waits >= 1  # hides and waits somewhere (others time their entry at the door)


def test_covert_waits_hidden_behind_cover(site, runs):
    """Where the covert intruder stands still it is in low generalized visibility: below the
    site's median V̂ and below where it moves (it hides behind obstacles, not in the open)."""
    vhat = general_visibility_hat(site.grid)
    still_v, moving_v = [], []
    for sc in runs["covert"]:
        v, xy = _speed(sc.intruder)
        rc = site.grid.world_to_cell(xy[1:])
        here = vhat[rc[:, 0], rc[:, 1]]
        still_v.append(here[v < 0.05])
        moving_v.append(here[v >= 0.05])
    still, moving = np.concatenate(still_v), np.concatenate(moving_v)
    assert len(still) > 30
    assert still.mean() < np.nanmedian(vhat)
    assert still.mean() < moving.mean()


def test_guard_patrols_before_intruder_enters_and_beat_crosses_the_floor(site, runs):
    """The paper's protocol: the guard is on his beat when the intruder enters; the beat is a
    loop around the middle of the arena (it encloses the centre, spans half of each side)."""
    x0, x1, y0, y1 = site.extent
    for sc in runs["covert"] + runs["overt"]:
        i0 = np.argmax(sc.intruder.track.present)
        assert np.isfinite(sc.guard.info["phase"][i0])
        pts = sc.guard.info["beat"].points
        assert (np.ptp(pts, axis=0) >= 0.5 * np.array([x1 - x0, y1 - y0])).all()
        ang = np.unwrap(np.arctan2(pts[:, 1] - (y0 + y1) / 2, pts[:, 0] - (x0 + x1) / 2))
        assert abs(ang[-1] - ang[0]) > 1.8 * np.pi  # winds once round the centre


def test_intruder_enters_second_and_reaches_goal(runs):
    for sc in runs["covert"] + runs["overt"]:
        g0 = np.argmax(sc.guard.track.present)
        i0 = np.argmax(sc.intruder.track.present)
        assert 30 < g0 < i0  # empty frames for background training, then the guard
        k = np.nonzero(sc.intruder.track.present)[0][-1]
        end = np.array([sc.intruder.track.x[k], sc.intruder.track.y[k]])
        assert np.linalg.norm(end - sc.goal) < 0.3


def test_same_seed_same_actors_other_seed_differs(site):
    a = simulate(site, label="covert", seed=5)
    b = simulate(site, label="covert", seed=5)
    c = simulate(site, label="covert", seed=6)
    for x, y in zip(a.actors, b.actors, strict=True):
        assert np.array_equal(x.track.x, y.track.x) and np.array_equal(x.track.y, y.track.y)
    assert not np.allclose(a.start, c.start) or not np.allclose(a.goal, c.goal)


def test_covert_replans_when_guard_stops(site):
    """A guard pause puts him off the predicted beat; the covert intruder re-plans."""
    for seed in range(1, 40):
        sc = simulate(site, label="covert", seed=seed)
        pauses = sc.guard.info["pauses"]
        t_in = np.argmax(sc.intruder.track.present) / 15.0
        t_out = sc.intruder.info["t_done"]
        if pauses and t_in < pauses[0][0] < t_out - 2:
            assert sc.intruder.info["replans"] >= 1
            return
    pytest.fail("no seed with a guard pause during the covert run")


def test_others_walkers_standing_guard_robot(site):
    sc = simulate(site, label="overt", seed=3, walkers=2, standing_guards=1, robots=1,
                  duration_s=30.0)
    roles = [a.role for a in sc.actors]
    assert roles.count("walker") == 2 and roles.count("robot") == 1 and roles.count("guard") == 2
    ids = [a.id for a in sc.actors]
    assert len(set(ids)) == len(ids)
    standing = next(a for a in sc.actors if a.info.get("standing"))
    k = standing.track.present
    assert np.ptp(standing.track.x[k]) == 0 and np.ptp(standing.track.y[k]) == 0
    robot = next(a for a in sc.actors if a.role == "robot")
    v, _ = _speed(robot)
    assert 0.3 < np.median(v) < 0.7


@pytest.mark.parametrize("seed", [4, 61])  # 61: the lead stops, the companion stays beside
def test_pairs_walk_side_by_side_and_standers_stand_through_training(site, seed):
    sc = simulate(site, label="overt", seed=seed, pairs=2, standers=2, duration_s=30.0)
    ids = [a.id for a in sc.actors]
    assert len(set(ids)) == len(ids)
    clear = site.clearance()
    pairs = [a for a in sc.actors if "beside" in a.info]
    assert len(pairs) == 2
    for b in pairs:
        lead = next(a for a in sc.actors if a.id == b.info["beside"])
        k = lead.track.present & b.track.present
        assert k.sum() > 30 and (b.track.present == lead.track.present).all()
        gap = np.hypot(lead.track.x[k] - b.track.x[k], lead.track.y[k] - b.track.y[k])
        assert 0.4 < np.median(gap) < 0.8 and gap.max() < 1.0
        # never on the lead, also where he stands (after his first gap of path)
        lxy = np.column_stack([lead.track.x[k], lead.track.y[k]])
        walked = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(lxy, axis=0).T))])
        assert gap[walked > 0.6].min() > 0.3
        _, xy = _speed(b)
        rc = site.grid.world_to_cell(xy)
        assert clear[rc[:, 0], rc[:, 1]].min() >= 0.2 - site.grid.resolution
    standers = [a for a in sc.actors if "stand_s" in a.info]
    assert len(standers) == 2
    for s in standers:
        k = round(s.info["stand_s"] * 15.0)
        tr = s.track
        assert tr.present[:k].all() and 4.0 <= s.info["stand_s"] <= 14.0
        assert np.ptp(tr.x[:k]) == 0 and np.ptp(tr.y[:k]) == 0
        v, _ = _speed(s)
        assert np.median(v[k:]) > 0.5  # then walks off


def test_lingerers_walk_in_stand_past_absorption_and_leave(site):
    sc = simulate(site, label="overt", seed=9, lingerers=2, duration_s=120.0, fps=7.0)
    lingerers = [a for a in sc.actors if "t_stand" in a.info]
    assert len(lingerers) == 2
    for a in lingerers:
        tr, fps = a.track, 7.0
        k0 = round(a.info["t_stand"] * fps)
        k1 = k0 + round(a.info["stand_s"] * fps)
        assert not tr.present[0]  # not there while the background trains
        assert 40.0 <= a.info["stand_s"] <= 70.0
        assert tr.present[k0:k1].all()
        assert np.ptp(tr.x[k0:k1]) == 0 and np.ptp(tr.y[k0:k1]) == 0
        _, xy = _speed(a)
        rc = site.grid.world_to_cell(xy)
        assert site.clearance()[rc[:, 0], rc[:, 1]].min() >= 0.2 - site.grid.resolution
        after = np.flatnonzero(tr.present[k1:])
        assert after.size > 0  # then walks off
        step = np.hypot(np.diff(tr.x[k1 + after]), np.diff(tr.y[k1 + after]))
        assert np.median(step) * fps > 0.5
