"""Camera model, renderer foot pixels, marker calibration (issue 3 tests)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from darkpath.sim.body import Appearance
from darkpath.sim.render import CameraRenderer, floor_texture
from darkpath.sim.sites import arena, camera_sees

GUARD = Appearance((0, 110, 255), (60, 40, 30), (55, 45, 40), (150, 180, 225), (25, 25, 30))


@pytest.fixture(scope="module")
def site():
    return arena()


@pytest.fixture(scope="module")
def renderers(site):
    obstacles = [b for b in site.boxes if b.kind != "scenery"]
    tex = floor_texture(site.extent, obstacles, site.markers)
    return [CameraRenderer(c, site.boxes, tex, site.extent, noise_sigma=0.0, noise_bank=1)
            for c in site.cameras]


def _ground_points_in_view(site, cam, n=60, seed=0):
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = site.extent
    pts = np.stack([rng.uniform(x0 + 0.3, x1 - 0.3, 4 * n), rng.uniform(y0 + 0.3, y1 - 0.3, 4 * n)], 1)
    pts = pts[site.grid.is_free_world(pts)]
    return pts[camera_sees(cam, pts, site.boxes, margin=10)][:n]


def test_project_matches_opencv(site):
    for cam in site.cameras:
        pts = np.concatenate([_ground_points_in_view(site, cam), np.full((60, 1), 0.0)], 1)
        pts[::2, 2] = 1.2
        ours, valid = cam.project(pts)
        ref, _ = cv2.projectPoints(pts, cam.rvec, cam.t, cam.K, cam.dist)
        assert valid.all()
        assert np.abs(ours - ref.reshape(-1, 2)).max() < 1e-6


def test_pixel_rays_invert_projection(site):
    for cam in site.cameras:
        vv, uu = np.mgrid[0:480:7, 0:640:7]
        uv = np.stack([uu.ravel(), vv.ravel()], 1).astype(float)
        rays = cam.pixel_rays(uv)
        back, _ = cam.project(cam.position + 4.0 * rays)
        assert np.abs(back - uv).max() < 1e-6


def test_foot_pixel_is_projection_and_bottom_of_silhouette(site, renderers):
    for cam, rend in zip(site.cameras, renderers, strict=True):
        for xy in _ground_points_in_view(site, cam, n=8, seed=1):
            clear = site.clearance()[tuple(site.grid.world_to_cell(xy))]
            if clear < 0.4:
                continue
            states = np.array([[xy[0], xy[1], 0.3, 0, 0.0, 0.0, 1.0]])
            img, truth = rend.render(states, [GUARD])
            ref, _ = cv2.projectPoints(np.array([[xy[0], xy[1], 0.0]]), cam.rvec, cam.t,
                                       cam.K, cam.dist)
            assert np.abs(truth.foot[0] - ref.ravel()).max() < 1.0
            if not truth.visible[0]:
                continue
            diff = np.abs(img.astype(int) - rend.bg.astype(int)).sum(2) > 30
            ys, xs = np.nonzero(diff)
            assert len(ys) > 50
            # the drawn body reaches down to the foot pixel (legs ~0.08 m around the point)
            assert abs(ys.max() - truth.foot[0, 1]) < 8
            assert xs.min() - 2 <= truth.foot[0, 0] <= xs.max() + 2


def _undistort(uv, cam):
    # iterate to convergence: OpenCV's default 5 iterations leave up to 0.65 px at the corners
    # of the wide-angle camera (k1 = -0.30)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    return cv2.undistortPoints(np.asarray(uv, float).reshape(-1, 1, 2), cam.K, cam.dist,
                               R=np.eye(3), P=cam.K, criteria=crit).reshape(-1, 2)


def test_markers_calibrate_the_ground_plane_within_3cm(site, tmp_path):
    from darkpath.sim.experiment import _marker_pixels

    marks = _marker_pixels(site)
    for cam in site.cameras:
        pairs = marks[cam.name]
        assert len(pairs) >= 4, f"{cam.name} sees only {len(pairs)} markers"
        uv = np.array([p for p, _ in pairs], float)
        xy = np.array([g for _, g in pairs], float)
        H, _ = cv2.findHomography(_undistort(uv, cam), xy, 0)
        test = _ground_points_in_view(site, cam, n=50, seed=2)
        foot, _ = cam.ground_to_pixel(test)
        fu = _undistort(foot, cam).reshape(-1, 1, 2)
        back = cv2.perspectiveTransform(fu, H).reshape(-1, 2)
        err = np.linalg.norm(back - test, axis=1)
        assert err.max() < 0.03, f"{cam.name}: max ground error {err.max():.3f} m"


def test_markers_are_painted_where_reported(site, renderers):
    from darkpath.sim.experiment import _marker_pixels

    marks = _marker_pixels(site)
    for rend in renderers:
        gray = cv2.cvtColor(rend.bg, cv2.COLOR_BGR2GRAY).astype(float)
        for uv, _ in marks[rend.cam.name]:
            u, v = np.round(uv).astype(int)
            patch = gray[v - 12: v + 13, u - 12: u + 13]
            assert gray[v, u] > np.median(patch) + 25  # a white cross on grey concrete


def test_people_have_realistic_size(site, renderers):
    """A 1.72 m guard projects to the same image height as a 1.72 m pole."""
    cam, rend = site.cameras[0], renderers[0]
    xy = np.array([5.5, 2.8])
    states = np.array([[xy[0], xy[1], 0.0, 0, 0.0, 0.0, 1.0]])
    _, truth = rend.render(states, [GUARD])
    top, _ = cam.project(np.array([[xy[0], xy[1], 1.72]]))
    foot, _ = cam.project(np.array([[xy[0], xy[1], 0.0]]))
    pole = foot[0, 1] - top[0, 1]
    box_h = truth.bbox[0, 3] - truth.bbox[0, 1]
    assert 0.85 * pole < box_h < 1.25 * pole


def test_resized_camera_sees_the_same_view_at_the_new_size(site):
    for cam in site.cameras:
        big = cam.resized((768, 576))
        assert big.image_size == (768, 576)
        pts = np.concatenate([_ground_points_in_view(site, cam), np.full((60, 1), 0.6)], 1)
        uv, valid = cam.project(pts)
        uv_big, valid_big = big.project(pts)
        assert valid.all() and valid_big.all()
        # a pixel's area scales: its centre (u + 0.5) moves by the size ratio
        assert np.abs((uv_big + 0.5) - (uv + 0.5) * 1.2).max() < 1e-6
        inside = cam.in_image(uv, margin=2)
        assert inside.any() and big.in_image(uv_big[inside]).all()
    with pytest.raises(ValueError, match="16x16"):
        site.cameras[0].resized((8, 480))
