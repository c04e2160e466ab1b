"""Per-blob ground covariances (edge/ground_noise.py) on a camera with known pose, and the
pipeline sending them."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.edge.calibration import CameraIntrinsics, image_to_ground
from darkpath.edge.foot import CameraGeometry
from darkpath.edge.ground_noise import MAX_SD_M, blob_covariance, ground_covariance, homography_jacobian
from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.edge.stacked import person_pixel_height
from darkpath.schemas.config import BackgroundConfig, FootConfig
from tests.edge import test_person as person

K = np.array([[300.0, 0, 320], [0, 300, 240], [0, 0, 1]])
CAM = np.array([0.0, 0.0, 3.0])  # camera centre, metres (z up), looking along +y


def _homography() -> np.ndarray:
    z = np.array([0.0, 8.0, -3.0])
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    return np.linalg.inv(K @ np.stack([R[:, 0], R[:, 1], -R @ CAM], axis=1))


H = _homography()
GEO = CameraGeometry.from_homography(H, K)


def _pixels(ground: np.ndarray) -> np.ndarray:
    g = np.column_stack([ground, np.ones(len(ground))]) @ np.linalg.inv(H).T
    return g[:, :2] / g[:, 2:3]


def _cov(ground: np.ndarray, hidden: np.ndarray | None = None, ratio: float = 0.05,
         hidden_ratio: float = 0.5, floor: float = 0.1) -> np.ndarray:
    px = _pixels(ground)
    e = person_pixel_height(GEO, H, None, px, ground, 1.7)
    hidden = np.zeros(len(ground), bool) if hidden is None else hidden
    return ground_covariance(H, px, e, hidden, ratio, hidden_ratio, floor)


def test_the_jacobian_is_the_homography_s_derivative() -> None:
    px = _pixels(np.array([[1.0, 4.0], [-2.0, 12.0]]))
    J = homography_jacobian(H, px)
    step = 1e-4
    for j in range(2):
        d = np.zeros(2)
        d[j] = step
        num = (image_to_ground(H, px + d) - image_to_ground(H, px - d)) / (2 * step)
        np.testing.assert_allclose(J[:, :, j], num, rtol=1e-5, atol=1e-9)


def test_longer_along_the_ray_and_growing_with_distance() -> None:
    ground = np.array([[0.0, 4.0], [0.0, 8.0], [0.0, 16.0], [3.0, 8.0]])
    R = _cov(ground, floor=0.01)
    w, v = np.linalg.eigh(R)
    ray = ground - CAM[:2]
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    # the long axis is the camera's ray, and clearly longer than the short one
    np.testing.assert_allclose(np.abs(np.sum(v[:, :, 1] * ray, axis=1)), 1.0, atol=0.02)
    assert np.all(w[:, 1] > 2.0 * w[:, 0])
    assert w[0, 1] < w[1, 1] < w[2, 1]
    np.testing.assert_allclose(R, np.swapaxes(R, 1, 2))


def test_hidden_feet_are_uncertain_along_the_ray_not_across_it() -> None:
    ground = np.array([[1.0, 8.0], [1.0, 8.0]])
    R = _cov(ground, np.array([False, True]))
    w = np.linalg.eigvalsh(R)
    assert w[1, 1] > 10 * w[0, 1]
    assert w[1, 0] == pytest.approx(w[0, 0], rel=0.05)


def test_the_floor_is_added_and_the_image_part_is_capped() -> None:
    ground = np.array([[0.0, 6.0]])
    base = _cov(ground, floor=0.01)
    floored = _cov(ground, floor=0.3)
    np.testing.assert_allclose(floored - base, (0.3**2 - 0.01**2) * np.eye(2)[None], atol=1e-12)
    far = _cov(np.array([[0.0, 500.0]]), np.array([True]), floor=0.1)
    assert np.sqrt(np.linalg.eigvalsh(far)[0, 1]) <= np.hypot(MAX_SD_M, 0.1) + 1e-9
    unknown = ground_covariance(H, _pixels(ground), np.array([np.nan]), np.array([False]),
                                0.05, 0.5, 0.1)
    np.testing.assert_allclose(unknown[0], (MAX_SD_M**2 + 0.01) * np.eye(2))


def test_blob_covariance_follows_the_foot_section() -> None:
    ground = np.array([[0.5, 7.0]])
    px = _pixels(ground)
    R = blob_covariance(FootConfig(noise_ratio=0.07, noise_floor_m=0.15), GEO, H, np.linalg.inv(H),
                        None, px, ground, np.array([False]))
    np.testing.assert_allclose(R, _cov(ground, ratio=0.07, floor=0.15))


def _pipe(foot: FootConfig) -> EdgePipeline:
    p = EdgePipeline(EdgeParams(background=BackgroundConfig(train_frames=12, train_stride=1),
                                intrinsics=CameraIntrinsics(person.K, np.zeros(5)),
                                homography=person.H, fps=10.0, foot=foot))
    rng = np.random.default_rng(0)
    for _ in range(12):
        p.process(person._frame(rng, []))
    return p


def test_the_pipeline_sends_a_covariance_per_blob_unless_turned_off() -> None:
    frame = person._frame(np.random.default_rng(1), [person._person((3.0, 4.0))])
    pipe = _pipe(FootConfig())
    blobs = pipe.process(frame)
    assert len(blobs) == 1 and blobs.ground_cov is not None and blobs.foot_hidden is not None
    geo = pipe.locator.geometry
    assert geo is not None
    want = blob_covariance(FootConfig(), geo, person.H, np.linalg.inv(person.H),
                           CameraIntrinsics(person.K, np.zeros(5)), blobs.foot_px,
                           blobs.ground_xy, blobs.foot_hidden)
    np.testing.assert_allclose(blobs.ground_cov, want)
    assert np.all(np.linalg.eigvalsh(blobs.ground_cov) > 0)
    none = blobs.select(np.array([False])).ground_cov
    assert none is not None and none.shape == (0, 2, 2)
    off = _pipe(FootConfig(noise_ratio=0)).process(frame)
    assert len(off) == 1 and off.ground_cov is None
