"""The blind fourth family (sim.patrol_world), validity only: everybody stays in free cells at
human speeds without jumps, runs reach GOAL, the guard looks around while standing, and the
labels' ground truth holds (the covert are in the guard's view less than the overt)."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.scorer.visibility import sentry_proximity_pairs
from darkpath.sim.patrol_world import COVERT, DT, FOV, OVERT, TURN, World, simulate_patrol_world
from darkpath.sim.sites import arena, clearance

MAX_S = 240.0


@pytest.fixture(scope="module")
def site():
    st = arena()
    return st.grid, World(st.grid)


def _people(run) -> list[np.ndarray]:
    return [run.subject] + [run.companions[:, c] for c in range(run.companions.shape[1])]


def _in_view(grid, run, xy: np.ndarray) -> float:
    ok = np.isfinite(xy[:, 0])
    vis, _ = sentry_proximity_pairs(grid, run.guard[ok], run.guard_facing[ok], xy[ok], FOV)
    return float(vis.mean())


@pytest.mark.parametrize(("label", "kind"), [("covert", k) for k in COVERT]
                         + [("overt", k) for k in OVERT])
def test_free_cells_human_speeds_and_goal_reached(site, label, kind):
    grid, world = site
    clear = clearance(grid)
    for scenario in ("speed", "matched"):
        run = simulate_patrol_world(grid, label, scenario, 1, MAX_S, world, kind)
        assert run.kind == kind and run.label == label
        assert run.t[-1] < MAX_S - 1.0  # reached GOAL before the cap
        assert np.isfinite(run.guard).all() and np.isfinite(run.guard_facing).all()
        for xy in [run.guard, *_people(run)]:
            ok = np.isfinite(xy[:, 0])
            assert ok.sum() > 10
            assert np.all(np.diff(np.nonzero(ok)[0]) == 1)  # present in one stretch
            rc = grid.world_to_cell(xy[ok])
            assert grid.is_free_world(xy[ok]).all()
            assert clear[rc[:, 0], rc[:, 1]].min() >= 0.2
            speed = np.hypot(*np.diff(xy[ok], axis=0).T) / DT
            assert speed.max() <= 2.5  # human, no teleports
        if kind == "group":
            assert run.companions.shape[1] in (1, 2)
            gap = np.hypot(*(run.companions[:, 0] - run.subject).T)
            assert np.nanmedian(gap) < 2.0  # they walk together


def test_guard_looks_around_while_standing_and_turns_like_a_person(site):
    grid, world = site
    run = simulate_patrol_world(grid, "overt", "speed", 2, MAX_S, world, "waiter")
    step = np.hypot(*np.diff(run.guard, axis=0).T)
    turn = np.abs(np.angle(np.exp(1j * np.diff(run.guard_facing))))
    assert turn.max() <= TURN * DT + 1e-9
    standing = step < 1e-9
    assert standing.mean() > 0.1
    assert turn[standing].sum() > 2.0  # scanning on the spot: facing is not motion then
    walking = step > 0.05
    motion = np.arctan2(*np.diff(run.guard, axis=0)[walking][:, ::-1].T)
    off = np.abs(np.angle(np.exp(1j * (run.guard_facing[1:][walking] - motion))))
    assert np.median(off) < 0.2 and np.mean(off > 0.4) > 0.01  # faces ahead, glances aside


def test_covert_are_in_the_guards_view_less_than_overt(site):
    grid, world = site
    view: dict[tuple[str, str], list[float]] = {}
    for seed in range(6):
        for label, scenario in (("covert", "speed"), ("overt", "speed"), ("overt", "matched")):
            run = simulate_patrol_world(grid, label, scenario, seed, MAX_S, world)
            view.setdefault((label, scenario), []).append(
                float(np.mean([_in_view(grid, run, xy) for xy in _people(run)])))
    covert = np.mean(view[("covert", "speed")])  # the covert behave alike in both scenarios
    for scenario in ("speed", "matched"):
        assert covert < 0.85 * np.mean(view[("overt", scenario)])


def test_matched_overt_walk_as_slowly_as_the_covert(site):
    grid, world = site
    pace: dict[str, list[float]] = {"covert": [], "speed": [], "matched": []}
    for seed in range(4):
        for key, label, scenario in (("covert", "covert", "speed"), ("speed", "overt", "speed"),
                                     ("matched", "overt", "matched")):
            run = simulate_patrol_world(grid, label, scenario, seed, MAX_S, world, None)
            xy = run.subject[np.isfinite(run.subject[:, 0])]
            v = np.hypot(*np.diff(xy, axis=0).T) / DT
            pace[key].append(float(np.median(v[v > 0.1])))
    assert np.mean(pace["speed"]) > 1.3 * np.mean(pace["covert"])
    assert np.mean(pace["matched"]) < 1.2 * np.mean(pace["covert"])


def test_bad_arguments_are_named(site):
    grid, world = site
    with pytest.raises(ValueError, match="scenario"):
        simulate_patrol_world(grid, "covert", "fast", 0, 10.0, world)
    with pytest.raises(ValueError, match="kind"):
        simulate_patrol_world(grid, "covert", "speed", 0, 10.0, world, "commuter")
