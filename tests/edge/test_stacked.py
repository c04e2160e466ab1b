"""Two people one behind the other in one blob (edge/stacked.py), on a camera with known pose."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.edge.calibration import CameraIntrinsics
from darkpath.edge.foot import CameraGeometry, FootLocator
from darkpath.edge.stacked import head_ground, person_pixel_height, split_stacked
from darkpath.schemas.config import FootConfig
from tests.edge.test_foot import CAM, K, _blob, _cylinder_mask, _homography, _pose

NEAR = np.array([3.0, 4.0])
RAY = (NEAR - CAM[:2]) / np.linalg.norm(NEAR - CAM[:2])


def _locator(R: np.ndarray) -> FootLocator:
    return FootLocator(FootConfig(half_depth_m=0.15), _homography(R), CameraIntrinsics(K, np.zeros(5)))


def test_person_pixel_height_is_the_projected_height() -> None:
    R = _pose()
    loc = _locator(R)
    assert loc.geometry is not None and loc.H is not None
    for centre in ((3.0, 4.0), (0.0, 5.0), (5.5, 2.0)):
        bbox, masks = _blob(_cylinder_mask(R, centre, 0.15, 1.7))
        r = loc.locate_all(bbox, masks)
        e = person_pixel_height(loc.geometry, loc.H, loc.intrinsics, r.foot_px, r.ground, 1.7)
        assert e[0] == pytest.approx(bbox[0, 3] - bbox[0, 1], rel=0.06), centre


def test_a_person_behind_another_gets_his_own_ground_point() -> None:
    R = _pose()
    loc = _locator(R)
    assert loc.geometry is not None and loc.H is not None
    far = NEAR + 2.0 * RAY
    mask = _cylinder_mask(R, tuple(NEAR), 0.15, 1.7) | _cylinder_mask(R, tuple(far), 0.15, 1.7)
    bbox, masks = _blob(mask)
    import cv2

    assert cv2.connectedComponents(mask)[0] == 2  # one blob for both
    one = loc.locate_all(bbox, masks)
    assert np.linalg.norm(one.ground[0] - NEAR) < 0.1  # without the split: the near one only
    e = person_pixel_height(loc.geometry, loc.H, loc.intrinsics, one.foot_px, one.ground, 1.7)
    boxes, parts, source = split_stacked(bbox, masks, e, 1.4)  # 1.45 times one person here
    assert boxes.shape[0] == 2 and source.tolist() == [0, 0]
    g = loc.locate_all(boxes, parts).ground
    assert np.linalg.norm(g[0] - NEAR) < 0.1
    # a second ground point beyond the near one, on the far one's side (his feet are hidden
    # by the near one here, so the cut maps beyond him)
    assert np.linalg.norm(g[1] - NEAR) > np.linalg.norm(far - NEAR) - 0.2
    d = g[1] - NEAR
    assert abs(float(RAY[0] * d[1] - RAY[1] * d[0])) < 0.3  # on the same ray


def test_the_far_person_stands_where_his_head_says() -> None:
    """His feet hidden by the near one, his head top and the person model place him."""
    R = _pose()
    loc = _locator(R)
    assert loc.geometry is not None and loc.H is not None
    for gap in (1.0, 2.0, 3.0):
        far = NEAR + gap * RAY
        bbox, masks = _blob(_cylinder_mask(R, tuple(NEAR), 0.15, 1.7)
                            | _cylinder_mask(R, tuple(far), 0.15, 1.7))
        cols = np.flatnonzero(masks[0][:2].any(axis=0))
        head = np.array([[bbox[0, 0] + cols.mean(), bbox[0, 1] - 0.5]])
        foot_px, g = head_ground(loc.geometry, loc.H, loc.intrinsics, head, 1.7)
        assert np.linalg.norm(g[0] - far) < 0.25, gap
        # and the round trip: a person standing there has his head top at that pixel
        e = person_pixel_height(loc.geometry, loc.H, loc.intrinsics, foot_px, g, 1.7)
        assert foot_px[0, 1] - e[0] == pytest.approx(head[0, 1], abs=1e-6)


def test_one_person_is_not_split() -> None:
    R = _pose()
    loc = _locator(R)
    assert loc.geometry is not None and loc.H is not None
    for centre in ((3.0, 4.0), (0.0, 5.0), (5.5, 2.0), (2.0, 7.5)):
        bbox, masks = _blob(_cylinder_mask(R, centre, 0.15, 1.7))
        r = loc.locate_all(bbox, masks)
        e = person_pixel_height(loc.geometry, loc.H, loc.intrinsics, r.foot_px, r.ground, 1.7)
        boxes, _, _ = split_stacked(bbox, masks, e, 1.4)
        assert boxes.shape[0] == 1


def test_camera_geometry_scale_images_a_point_above_the_ground() -> None:
    R = _pose()
    geo = CameraGeometry.from_homography(_homography(R), K)
    g = np.array([3.0, 4.0, 1.0])
    x = geo.scale * (np.linalg.inv(_homography(R)) @ g) + 1.7 * geo.vertical_vp
    c = (np.array([3.0, 4.0, 1.7]) - CAM) @ R.T @ K.T
    np.testing.assert_allclose(x[:2] / x[2], c[:2] / c[2], atol=1e-6)


def test_bad_stack_parameters_are_named() -> None:
    with pytest.raises(ValueError, match="stack_ratio"):
        FootConfig(stack_ratio=0.5)
    with pytest.raises(ValueError, match="person_height_m"):
        FootConfig(person_height_m=3.0)
