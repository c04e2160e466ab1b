"""edge/calibration.py's pixel-edge undistortion table gives what the solver gives, and only
for the points it holds."""

from __future__ import annotations

import numpy as np

from darkpath.edge.calibration import CameraIntrinsics, PixelEdgeUndistortion, undistort_points

K = CameraIntrinsics(np.array([[300.0, 0, 159.5], [0, 300, 119.5], [0, 0, 1]]),
                     np.array([-0.25, 0.08, 0.001, -0.002, 0.0]))


def test_table_is_the_solver_on_lower_edge_centres() -> None:
    table = PixelEdgeUndistortion(K, (240, 320))
    rng = np.random.default_rng(3)
    c, r = rng.integers(0, 320, 500), rng.integers(0, 240, 500)
    pts = np.stack([c.astype(np.float64), r + 0.5], axis=1)
    got = table.lookup(pts)
    assert got is not None
    assert np.array_equal(got, undistort_points(pts, K))  # bit for bit
    empty = table.lookup(np.zeros((0, 2)))
    assert empty is not None and empty.shape == (0, 2)


def test_points_it_does_not_hold_are_refused() -> None:
    table = PixelEdgeUndistortion(K, (240, 320))
    assert table.lookup(np.array([[10.5, 20.5]])) is None  # not a column
    assert table.lookup(np.array([[10.0, 20.0]])) is None  # not a lower edge
    assert table.lookup(np.array([[320.0, 20.5]])) is None  # outside the image
    assert table.lookup(np.array([[3.0, -0.5]])) is None
