"""Office sites generate for every seed (seed 41 once failed: a room too narrow for its door),
and runs on them have what their labels say."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.sim.actors import ROUTE_CLEARANCE
from darkpath.sim.covert import CovertParams, covert_intruder
from darkpath.sim.experiment import simulate
from darkpath.sim.planning import inflate, main_region
from darkpath.sim.sites import MIN_ROOM_W, arena, office


@pytest.mark.parametrize("seed", [7, 41])
def test_office_seeds_that_had_narrow_rooms_generate(seed: int) -> None:
    site = office(seed)
    assert 4 <= len(site.cameras) <= 8
    for x0, x1, _, _ in site.rooms[1:]:
        assert x1 - x0 >= MIN_ROOM_W


def test_a_beat_waypoint_in_a_closed_off_pocket_is_moved_into_the_main_region() -> None:
    # site seed 47: a waypoint of the generated beat once fell in a pocket no route reaches
    # ("no route from ... to ..."); every one now lies where the others can be reached
    site = office(47)
    sc = simulate(site, label="overt", seed=702, duration_s=10)
    reach = main_region(inflate(site.grid, ROUTE_CLEARANCE))
    rc = site.grid.world_to_cell(sc.guard.info["beat"].points)
    assert reach[rc[:, 0], rc[:, 1]].mean() > 0.95


def test_a_short_run_on_a_large_floor_has_its_labelled_intruder() -> None:
    # site 67 / seed 706: the guard's long walk to his beat once put the intruder's entry
    # after the end of a 30 s run, which then carried a label for somebody absent
    sc = simulate(office(67), label="overt", seed=706, duration_s=30)
    assert sc.intruder.track.present[: sc.n_frames].sum() > 5 * 15


def test_a_covert_intruder_far_from_his_goal_gets_the_time_to_creep_there() -> None:
    # office site 42 / seed 703 once failed so: "goal ... unreachable within 60.0 s", a crouched
    # intruder cannot creep 30-40 m of corridor within the planner's horizon. The same on the
    # arena with a horizon too short for its route (the office case takes minutes to plan)
    sc = simulate(arena(), label="overt", seed=703, duration_s=60)
    n, fps = sc.n_frames, 15.0
    short = CovertParams(horizon_s=6.0)
    assert np.hypot(*(sc.goal - sc.start)) > 2.0 * short.speed * short.horizon_s
    a = covert_intruder(2, 7032, sc.site.grid, n, fps, sc.start, sc.goal, 4.0, sc.guard, short)
    assert a.track.present[:n].any()
    assert a.info["t_done"] - a.info["t_enter"] > short.horizon_s
    last = np.flatnonzero(a.track.present)[-1]
    assert np.hypot(a.track.x[last] - sc.goal[0], a.track.y[last] - sc.goal[1]) < 1.0
