"""Office sites generate for every seed (seed 41 once failed: a room too narrow for its door)."""

from __future__ import annotations

import pytest

from darkpath.sim.sites import MIN_ROOM_W, office


@pytest.mark.parametrize("seed", [7, 41])
def test_office_seeds_that_had_narrow_rooms_generate(seed: int) -> None:
    site = office(seed)
    assert 4 <= len(site.cameras) <= 8
    for x0, x1, _, _ in site.rooms[1:]:
        assert x1 - x0 >= MIN_ROOM_W
