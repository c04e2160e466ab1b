"""edge/calibration.py's pixel-edge undistortion table gives what the solver gives, bit for bit."""

from __future__ import annotations

import numpy as np

from darkpath.edge.calibration import CameraIntrinsics, PixelEdgeUndistortion, undistort_points

K = CameraIntrinsics(np.array([[300.0, 0, 159.5], [0, 300, 119.5], [0, 0, 1]]),
                     np.array([-0.25, 0.08, 0.001, -0.002, 0.0]))


def test_table_is_the_solver_on_lower_edge_centres() -> None:
    table = PixelEdgeUndistortion(K, (240, 320))  # 240 rows: the last block of rows is partial
    rng = np.random.default_rng(3)
    c, r = rng.integers(0, 320, 500), rng.integers(0, 240, 500)
    pts = np.stack([c.astype(np.float64), r + 0.5], axis=1)
    assert np.array_equal(table.lookup(c, r), undistort_points(pts, K))  # bit for bit
    corners = np.array([[0, 0], [319, 0], [0, 239], [319, 239]])
    want = undistort_points(corners + np.array([0.0, 0.5]), K)
    assert np.array_equal(table.lookup(corners[:, 0], corners[:, 1]), want)
    assert table.lookup(np.zeros(0, np.int64), np.zeros(0, np.int64)).shape == (0, 2)
