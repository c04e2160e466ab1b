"""The seeded office generator: size, rooms, furniture, 4-8 covering cameras, markers."""

from __future__ import annotations

import numpy as np

from darkpath.sim.planning import inflate, shortest_path
from darkpath.sim.sites import camera_coverage, camera_sees, office


def test_office_layout_cameras_and_markers():
    a = office(3)
    b = office(3)
    assert np.array_equal(a.grid.occupied, b.grid.occupied)
    assert not np.array_equal(a.grid.occupied, office(4).grid.occupied)
    x0, x1, y0, y1 = a.extent
    assert (x1 - x0, y1 - y0) == (40.0, 25.0)
    assert len(a.rooms) >= 5 and sum(bx.kind == "obstacle" for bx in a.boxes) >= 10
    assert 4 <= len(a.cameras) <= 8
    _, seen = camera_coverage(a, step=0.5)
    assert seen.any(0).mean() > 0.75
    for cam in a.cameras:
        assert camera_sees(cam, a.markers, a.boxes, margin=15).sum() >= 4
    # the floor is one connected space: corridor to the far corner rooms
    g = inflate(a.grid, 0.35)
    free = np.argwhere(g.free)
    pts = g.cell_to_world(free)
    far = pts[np.argmax(pts[:, 0] + pts[:, 1])]
    near = pts[np.argmin(pts[:, 0] + pts[:, 1])]
    assert len(shortest_path(g, near, far)) > 10
