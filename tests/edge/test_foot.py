"""The footprint-centre ground point (edge/foot.py) on a camera with known pose."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from darkpath.edge.calibration import CameraIntrinsics, image_to_ground
from darkpath.edge.foot import CameraGeometry, FootLocator
from darkpath.schemas.config import FootConfig

K = np.array([[300.0, 0, 320], [0, 300, 240], [0, 0, 1]])
CAM = np.array([0.5, -1.0, 4.0])  # camera centre, metres (z up)


def _pose(look_at: tuple[float, float, float] = (3.0, 4.0, 0.0)) -> np.ndarray:
    """World → camera rotation R (rows: camera x, y, z axes) looking at ``look_at``."""
    z = np.asarray(look_at) - CAM
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def _homography(R: np.ndarray) -> np.ndarray:
    t = -R @ CAM
    return np.linalg.inv(K @ np.stack([R[:, 0], R[:, 1], t], axis=1))


def _project(R: np.ndarray, pts: np.ndarray) -> np.ndarray:
    c = (pts - CAM) @ R.T
    uv = c @ K.T
    return uv[:, :2] / uv[:, 2:3]


def _cylinder_mask(R: np.ndarray, centre: tuple[float, float], radius: float, height: float,
                   shape: tuple[int, int] = (480, 640)) -> np.ndarray:
    """The silhouette of an upright cylinder standing at ``centre`` (filled convex hull)."""
    a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)], 1)
    pts = np.concatenate([np.c_[ring, np.zeros(64)], np.c_[ring, np.full(64, height)]])
    hull = cv2.convexHull(np.round(_project(R, pts) * 8).astype(np.int32))
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, hull, 255, shift=3)
    return mask


def _blob(mask: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    x, y, w, h = cv2.boundingRect(mask)
    return np.array([[x, y, x + w, y + h]]), [mask[y:y + h, x:x + w]]


def test_camera_geometry_recovers_the_nadir_and_height_from_h_and_k() -> None:
    R = _pose()
    geo = CameraGeometry.from_homography(_homography(R) * -3.7, K)  # H only up to scale
    np.testing.assert_allclose(geo.nadir, CAM[:2], atol=1e-9)
    assert geo.height == pytest.approx(CAM[2])
    vp = geo.vertical_vp[:2] / geo.vertical_vp[2]
    np.testing.assert_allclose(vp, _project(R, np.array([[0.5, -1.0, -50.0]]))[0], atol=1e-6)


@pytest.mark.parametrize("centre", [(3.0, 4.0), (0.0, 5.0), (5.5, 2.0), (2.0, 7.5)])
def test_upright_cylinder_ground_point_is_its_centre(centre: tuple[float, float]) -> None:
    R = _pose()
    H = _homography(R)
    radius = 0.15
    mask = _cylinder_mask(R, centre, radius, 1.7)
    bbox, masks = _blob(mask)
    loc = FootLocator(FootConfig(half_depth_m=radius), H, CameraIntrinsics(K, np.zeros(5)))
    foot, ground = loc.locate(bbox, masks)
    err = np.linalg.norm(ground[0] - centre)
    # within a pixel and a half of ground at the foot (the silhouette is rasterised)
    px = np.linalg.norm(np.diff(image_to_ground(H, foot[0] + [[0, 0], [0, 1.0]]), axis=0))
    assert err < 0.01 + 1.5 * px, (ground, centre, px)
    # the paper's bottom centre of the box lands on the near edge or beside it
    box = FootLocator(FootConfig(axis="box", half_depth_m=0.0), H, None)
    _, g_box = box.locate(bbox, masks)
    assert np.linalg.norm(g_box[0] - centre) > err + 0.1
    # the foot pixel is the near edge of the footprint: on the ray to the nadir
    edge = image_to_ground(H, foot)[0]
    assert np.linalg.norm(edge - centre) == pytest.approx(radius, abs=float(0.01 + 1.5 * px))


def test_an_arm_out_to_one_side_barely_moves_the_ground_point() -> None:
    R = _pose()
    H = _homography(R)
    centre = (3.0, 4.0)
    mask = _cylinder_mask(R, centre, 0.15, 1.7)
    loc = FootLocator(FootConfig(half_depth_m=0.15), H, CameraIntrinsics(K, np.zeros(5)))
    g0 = loc.locate(*_blob(mask))[1][0]
    arm = _project(R, np.array([[3.1, 4.0, 1.4], [3.7, 4.2, 0.9]]))
    cv2.line(mask, tuple(int(v) for v in arm[0]), tuple(int(v) for v in arm[1]), 255, 3)
    bbox, masks = _blob(mask)
    g1 = loc.locate(bbox, masks)[1][0]
    box = FootLocator(FootConfig(axis="box", half_depth_m=0.15), H,
                      CameraIntrinsics(K, np.zeros(5)))
    g_box = box.locate(bbox, masks)[1][0]
    assert np.linalg.norm(g1 - g0) < 0.05
    assert np.linalg.norm(g_box - np.asarray(centre)) > 2 * np.linalg.norm(g1 - np.asarray(
        centre))


def test_legs_lost_as_shadow_are_recovered_from_the_raw_foreground() -> None:
    R = _pose()
    H = _homography(R)
    centre = (3.0, 4.0)
    raw = _cylinder_mask(R, centre, 0.15, 1.7)
    hip = _project(R, np.array([[*centre, 0.85]]))[0]
    mask = raw.copy()
    mask[int(hip[1]):] = 0  # the legs fell inside the shadow band
    loc = FootLocator(FootConfig(half_depth_m=0.15), H, CameraIntrinsics(K, np.zeros(5)))
    bbox, masks = _blob(mask)
    without = loc.locate(bbox, masks)[1][0]
    recovered = loc.locate(bbox, masks, raw)[1][0]
    assert np.linalg.norm(without - centre) > 0.5
    assert np.linalg.norm(recovered - centre) < 0.05
    # a floor shadow below the feet (reaching less than shadow_reach_m) is not taken
    shadow = raw.copy()
    ring = _project(R, np.array([[centre[0] + 0.3 * np.cos(a), centre[1] + 0.3 * np.sin(a), 0]
                                 for a in np.linspace(0, 2 * np.pi, 32)]))
    cv2.fillConvexPoly(shadow, np.round(ring).astype(np.int32), 255)
    bbox, masks = _blob(raw)
    np.testing.assert_allclose(loc.locate(bbox, masks, shadow)[1][0], loc.locate(bbox, masks)[1][0])


def test_without_intrinsics_the_column_through_the_centroid_is_used() -> None:
    H = np.array([[0.01, 0, -3.2], [0, -0.02, 9.6], [0, -0.001, 1.0]])
    mask = np.zeros((480, 640), np.uint8)
    mask[100:300, 200:230] = 255
    mask[150:160, 230:300] = 255  # an arm: the box widens, the centroid barely moves
    bbox, masks = _blob(mask)
    foot, ground = FootLocator(FootConfig(half_depth_m=0.0), H, None).locate(bbox, masks)
    assert foot[0, 1] == 299.5
    assert 214.5 < foot[0, 0] < 230 < (200 + 300 - 1) / 2
    np.testing.assert_allclose(ground[0], image_to_ground(H, foot)[0])


def test_bad_foot_parameters_are_named() -> None:
    with pytest.raises(ValueError, match="axis"):
        FootConfig(axis="middle")
    with pytest.raises(ValueError, match="half_depth_m"):
        FootConfig(half_depth_m=-0.1)


def _extensions_whole_window(bbox: np.ndarray, masks: list[np.ndarray],
                             raw_fg: np.ndarray) -> list[np.ndarray]:
    """shadow_extensions' rule, closing and labelling each blob's whole window: per blob, the
    (col, row) of the lowest kept pixel of each column."""
    out = []
    Hh, Ww = raw_fg.shape
    for (x0, y0, x1, y1), m in zip(bbox.tolist(), masks, strict=True):
        if y1 + 2 >= Hh or cv2.countNonZero(raw_fg[y1:y1 + 2, x0:x1]) < 2:
            out.append(np.zeros((0, 2), np.int64))
            continue
        pad = max(2, (x1 - x0) // 4)
        wx0, wx1, wy0 = max(x0 - pad, 0), min(x1 + pad, Ww), max(y1 - 2, y0)
        wy1 = min(y1 + (y1 - y0) + 1, Hh)
        win = cv2.morphologyEx(raw_fg[wy0:wy1, wx0:wx1], cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        _k, lab = cv2.connectedComponents(win, connectivity=8)
        own = set(np.unique(lab[:y1 - wy0, x0 - wx0:x1 - wx0][m[wy0 - y0:] > 0]).tolist()) - {0}
        kept = np.isin(lab, list(own))
        cols = np.flatnonzero(kept.any(axis=0))
        rows = np.array([np.flatnonzero(kept[:, c]).max() for c in cols], np.int64)
        out.append(np.stack([cols + wx0, rows + wy0], axis=1))
    return out


def test_shadow_extensions_equal_closing_and_labelling_the_whole_window() -> None:
    from darkpath.edge.foot import shadow_extensions

    rng = np.random.default_rng(11)
    for _ in range(30):
        raw = (rng.random((120, 160)) < 0.04).astype(np.uint8) * 255  # noise, some of it near
        bbox, masks = [], []
        for _ in range(3):
            x0, y0 = int(rng.integers(0, 130)), int(rng.integers(0, 80))
            w, h = int(rng.integers(6, 30)), int(rng.integers(6, 35))
            x1, y1 = min(x0 + w, 160), min(y0 + h, 118)
            raw[y0:y1, x0:x1] = 255
            legs = int(rng.integers(0, 25))  # foreground continuing below, with a gap or not
            gap = int(rng.integers(0, 2))
            raw[min(y1 + gap, 119):min(y1 + gap + legs, 120), x0 + 1:max(x0 + 2, x1 - 2)] = 255
            bbox.append((x0, y0, x1, y1))
        bb = np.asarray(bbox, np.int64)
        masks = [raw[y0:y1, x0:x1].copy() for x0, y0, x1, y1 in bbox]
        cols, rows, blobs, starts = shadow_extensions(bb, masks, raw)
        want = _extensions_whole_window(bb, masks, raw)
        assert blobs.tolist() == [i for i, w in enumerate(want) if len(w)]
        ends = np.append(starts, len(cols))
        for j, i in enumerate(blobs.tolist()):
            got = np.stack([cols[ends[j]:ends[j + 1]], rows[ends[j]:ends[j + 1]]], axis=1)
            assert np.array_equal(got, want[i])
