"""Office sites generate for every seed (seed 41 once failed: a room too narrow for its door),
and runs on them have what their labels say."""

from __future__ import annotations

import pytest

from darkpath.sim.actors import ROUTE_CLEARANCE
from darkpath.sim.experiment import simulate
from darkpath.sim.planning import inflate, main_region
from darkpath.sim.sites import MIN_ROOM_W, office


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
    # site 42 / seed 703: the goal was farther than a crouched intruder creeps within the
    # planner's 60 s horizon ("goal ... unreachable within 60.0 s")
    sc = simulate(office(42), label="covert", seed=703, duration_s=30)
    assert sc.intruder.track.present[: sc.n_frames].any()
    assert sc.intruder.info["t_done"] > 30.0
