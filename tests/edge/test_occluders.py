"""Feet hidden behind an obstacle (edge/occluders.py, edge/foot.py) on a camera with known pose."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from darkpath.edge.calibration import CameraIntrinsics
from darkpath.edge.foot import FootLocator
from darkpath.edge.occluders import OccluderError, Occluders
from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.schemas.config import FootConfig
from tests.edge.test_foot import CAM, K, _blob, _cylinder_mask, _homography, _pose, _project

RES = 0.05
BOX = ((2.45, 3.55), (2.95, 3.95))  # x range, y range of a 1 m box between camera and person
BOX_H = 1.0
PERSON = (3.0, 4.5)


def _grid() -> np.ndarray:
    occ = np.zeros((200, 200), bool)  # 10 m × 10 m from the origin
    (x0, x1), (y0, y1) = BOX
    occ[int(y0 / RES):int(y1 / RES), int(x0 / RES):int(x1 / RES)] = True
    return occ


def _box_image(R: np.ndarray, shape: tuple[int, int] = (480, 640)) -> np.ndarray:
    (x0, x1), (y0, y1) = BOX
    corners = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (0.0, BOX_H)])
    hull = cv2.convexHull(np.round(_project(R, corners) * 8).astype(np.int32))
    m = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(m, hull, 255, shift=3)
    return m > 0


def _locators(H: np.ndarray) -> tuple[FootLocator, FootLocator]:
    intr = CameraIntrinsics(K, np.zeros(5))
    occ = Occluders(_grid(), RES, (0.0, 0.0), BOX_H)
    return (FootLocator(FootConfig(half_depth_m=0.15), H, intr),
            FootLocator(FootConfig(half_depth_m=0.15), H, intr, occ))


def test_a_person_seen_over_a_box_is_flagged_and_moved_back_toward_him() -> None:
    R = _pose()
    H = _homography(R)
    # the camera sees only the upper body: the box's image covers the legs
    mask = _cylinder_mask(R, PERSON, 0.15, 1.7)
    mask[_box_image(R)] = 0
    bbox, masks = _blob(mask)
    plain, aware = _locators(H)
    _, g_plain = plain.locate(bbox, masks)
    r = aware.locate_all(bbox, masks)
    err_plain = np.linalg.norm(g_plain[0] - PERSON)
    err = np.linalg.norm(r.ground[0] - PERSON)
    assert err_plain > 0.4  # the ground ray through the box's top edge lands far beyond him
    assert r.hidden[0]
    assert err < 0.6 * err_plain
    # the moved point stays on the same ray from the camera's nadir, beyond the box
    a = (g_plain[0] - CAM[:2]) / np.linalg.norm(g_plain[0] - CAM[:2])
    b = (r.ground[0] - CAM[:2]) / np.linalg.norm(r.ground[0] - CAM[:2])
    assert np.dot(a, b) > 0.9999
    assert aware.occluders is not None
    assert not aware.occluders.occupied_at(r.ground[:1])[0]


@pytest.mark.parametrize("centre", [(3.0, 4.5), (5.5, 2.0), (1.0, 6.0)])
def test_a_person_in_full_view_is_not_flagged_and_not_moved(centre: tuple[float, float]) -> None:
    R = _pose()
    H = _homography(R)
    if centre == PERSON:  # the same spot with the box taken away: the feet are seen
        mask = _cylinder_mask(R, centre, 0.15, 1.7)
        plain, _ = _locators(H)
        aware = FootLocator(FootConfig(half_depth_m=0.15), H, CameraIntrinsics(K, np.zeros(5)),
                            Occluders(np.zeros((200, 200), bool), RES, (0.0, 0.0), BOX_H))
    else:
        mask = _cylinder_mask(R, centre, 0.15, 1.7)
        plain, aware = _locators(H)
    bbox, masks = _blob(mask)
    _, g_plain = plain.locate(bbox, masks)
    r = aware.locate_all(bbox, masks)
    assert not r.hidden[0]
    np.testing.assert_allclose(r.ground, g_plain)


def test_a_blob_cut_by_the_bottom_of_the_frame_is_flagged() -> None:
    R = _pose()
    H = _homography(R)
    mask = _cylinder_mask(R, (5.5, 2.0), 0.15, 1.7)
    bbox, masks = _blob(mask)
    plain, _ = _locators(H)
    assert not plain.locate_all(bbox, masks, image_height=480).hidden[0]
    y1 = int(bbox[0, 3])
    cut = mask[: y1 - 10]
    bbox2, masks2 = _blob(cut)
    assert plain.locate_all(bbox2, masks2, image_height=cut.shape[0]).hidden[0]


def test_sight_lines_and_hidden_span() -> None:
    occ = Occluders(_grid(), RES, (0.0, 0.0), BOX_H)
    nadir, h = CAM[:2], CAM[2]
    # right behind the box (from the camera) the floor is hidden; in front of it, seen
    assert occ.sight_blocked(np.array([[2.9, 4.1]]), nadir, h)[0]
    assert not occ.sight_blocked(np.array([[2.2, 3.0]]), nadir, h)[0]
    assert occ.sight_blocked(np.array([[2.7, 3.7]]), nadir, h)[0]  # inside the box
    # the hidden stretch behind the box ends at the box's far side
    u = np.array([[2.9, 4.4]]) - nadir
    r_far = np.linalg.norm(u)
    u /= r_far
    start, end = (v[0] for v in occ.hidden_span(nadir, u, np.array([r_far]), h))
    assert end == r_far  # the near edge is on free floor
    exit_r = max(r for r in np.arange(0, r_far, 0.01) if occ.occupied_at(nadir + r * u[0]))
    assert exit_r - 0.05 <= start <= exit_r + 0.06
    with pytest.raises(OccluderError, match="height_m"):
        Occluders(_grid(), RES, (0.0, 0.0), 0.0)


def test_unseen_is_occupied_or_sight_blocked() -> None:
    occ = Occluders(_grid(), RES, (0.0, 0.0), BOX_H)
    rng = np.random.default_rng(5)
    pts = np.concatenate([rng.uniform(-1.0, 11.0, (400, 2)),  # some outside the map
                          rng.uniform((2.3, 2.8), (3.7, 4.6), (200, 2))])  # at and behind the box
    nadir = CAM[:2]
    want = occ.occupied_at(pts) | occ.sight_blocked(pts, nadir, CAM[2])
    assert want.any() and not want.all()
    assert np.array_equal(occ.unseen(pts, nadir, CAM[2]), want)
    assert occ.unseen(np.zeros((0, 2)), nadir, CAM[2]).shape == (0,)


def _pipeline(seen_height_m: float) -> EdgePipeline:
    return EdgePipeline(EdgeParams(
        intrinsics=CameraIntrinsics(K, np.zeros(5)), homography=_homography(_pose()),
        foot=FootConfig(half_depth_m=0.15, seen_height_m=seen_height_m),
        occluders=Occluders(_grid(), RES, (0.0, 0.0), BOX_H)))


def test_a_whole_person_behind_a_box_lower_than_the_map_says_is_located_as_seen() -> None:
    """The map has no heights: a box lower than occluder_height_m "hides" floor the camera
    sees. A blob as tall as a person at its near edge shows his feet: not hidden, not moved."""
    R = _pose()
    far = (3.0, 5.2)  # behind the box, inside its unseen stretch at BOX_H
    bbox, masks = _blob(_cylinder_mask(R, far, 0.15, 1.7))
    flagged = _pipeline(0.0)._locate(bbox, masks, None, 480)
    assert flagged.hidden[0] and np.linalg.norm(flagged.ground[0] - far) > 0.4
    pipe = _pipeline(1.55)
    r = pipe._locate(bbox, masks, None, 480)
    assert not r.hidden[0]
    assert np.linalg.norm(r.ground[0] - far) < 0.15
    assert pipe.counts["feet_in_view"] == 1
    # his legs behind the box: the blob is short for a person there, still hidden
    mask = _cylinder_mask(R, PERSON, 0.15, 1.7)
    mask[_box_image(R)] = 0
    bbox, masks = _blob(mask)
    assert pipe._locate(bbox, masks, None, 480).hidden[0]


def test_a_near_edge_inside_a_farther_obstacle_ends_the_hidden_floor_before_it() -> None:
    occ = _grid()
    far = ((3.3, 3.6), (4.9, 5.3))  # a second box beyond the first, on the same line of sight
    (x0, x1), (y0, y1) = far
    occ[int(y0 / RES):int(y1 / RES), int(x0 / RES):int(x1 / RES)] = True
    o = Occluders(occ, RES, (0.0, 0.0), BOX_H)
    nadir, h = CAM[:2], CAM[2]
    target = np.array([3.45, 5.1])  # inside the far box
    u = (target - nadir) / np.linalg.norm(target - nadir)
    r_far = float(np.linalg.norm(target - nadir))
    start, end = (v[0] for v in o.hidden_span(nadir, u[None], np.array([r_far]), h))
    r = np.arange(0.0, r_far, 0.01)
    inside = o.occupied_at(nadir + r[:, None] * u)
    first_exit = r[np.flatnonzero(inside)[0]:][np.argmin(inside[np.flatnonzero(inside)[0]:])]
    entry = r[(r > first_exit) & inside].min()  # the far box's near side
    assert entry - 0.06 <= end <= entry + 0.01
    assert first_exit - 0.06 <= start < end  # the near box's far side
    assert not o.occupied_at(nadir + 0.5 * (start + end) * u)
