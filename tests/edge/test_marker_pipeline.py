"""Friendly-marker score, ground projection of blobs, configuration from a camera section."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from darkpath.edge.calibration import CameraIntrinsics, distort_points, image_to_ground, undistort_points
from darkpath.edge.marker import hsv_in_range, marker_scores
from darkpath.edge.pipeline import EdgeConfigError, EdgeParams, EdgePipeline
from darkpath.schemas.config import BackgroundConfig, CameraConfig, MarkerConfig

from .synth import floor, render

ORANGE_BGR = (0, 128, 255)  # OpenCV HSV (15, 255, 255)
ORANGE = MarkerConfig(hsv_lower=(5, 150, 120), hsv_upper=(22, 255, 255))
RED_BGR = (10, 0, 250)  # hue ~178: just below the wrap


def _blob_frame(colour: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, list]:
    frame = np.full((100, 100, 3), 90, np.uint8)
    frame[20:80, 30:50] = (40, 40, 40)
    frame[20:50, 30:50] = colour  # the top half of the blob wears the marker
    frame[0:10, 0:100] = colour  # marker colour outside the blob must not count
    mask = np.full((60, 20), 255, np.uint8)
    return frame, np.array([[30, 20, 50, 80]]), [mask]


def test_marker_score_is_fraction_of_blob_pixels() -> None:
    frame, bbox, masks = _blob_frame(ORANGE_BGR)
    s = marker_scores(frame, bbox, masks, ORANGE)
    assert s[0] == pytest.approx(0.5)
    none = marker_scores(frame, bbox, masks, MarkerConfig(hsv_lower=(100, 150, 120),
                                                          hsv_upper=(130, 255, 255)))
    assert none[0] == 0.0
    masks[0][:30] = 0  # the blob is only its bottom half
    assert marker_scores(frame, bbox, masks, ORANGE)[0] == 0


def test_marker_hue_wraps_around_red() -> None:
    frame, bbox, masks = _blob_frame(RED_BGR)
    wrap = MarkerConfig(hsv_lower=(170, 150, 120), hsv_upper=(8, 255, 255))
    assert marker_scores(frame, bbox, masks, wrap)[0] == pytest.approx(0.5)
    hsv = cv2.cvtColor(np.array([[[0, 0, 255], [0, 255, 0]]], np.uint8), cv2.COLOR_BGR2HSV)
    assert list(hsv_in_range(hsv, (170, 100, 100), (8, 255, 255))[0]) == [255, 0]
    with pytest.raises(ValueError, match="S range is empty"):
        MarkerConfig(hsv_lower=(0, 200, 0), hsv_upper=(10, 100, 255))
    with pytest.raises(ValueError, match="H 0-179"):
        MarkerConfig(hsv_lower=(0, 0, 0), hsv_upper=(200, 255, 255))


def _site_camera(H: np.ndarray, intr: CameraIntrinsics | None = None) -> CameraConfig:
    cam = {"source": "x.avi", "fps": 10.0, "background": {"train_frames": 20, "train_stride": 1},
           "blobs": {"min_area_px": 40, "min_area_m2": 0.05, "morph_kernel": 3},
           "shadow": {"enabled": True},
           "marker": {"hsv_lower": [5, 150, 120], "hsv_upper": [22, 255, 255]}}
    rng = np.random.default_rng(0)
    px = rng.uniform([10, 10], [310, 230], (8, 2))
    gr = image_to_ground(H, px)
    raw = distort_points(px, intr) if intr is not None else px
    cam["ground_points"] = [{"pixel": list(p), "ground": list(g)} for p, g in zip(raw, gr,
                                                                                  strict=True)]
    if intr is not None:
        cam["intrinsics"] = intr.to_mapping()
    return CameraConfig.model_validate(cam)


def test_pipeline_projects_foot_points_through_undistortion_and_homography() -> None:
    H = np.array([[0.02, 0.0, -3.0], [0.0, 0.03, -1.0], [0.0, 0.0005, 1.0]])
    intr = CameraIntrinsics(np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]]),
                            np.array([-0.2, 0.05, 0, 0, 0]))
    params = EdgeParams.from_camera(_site_camera(H, intr))
    assert params.blobs.min_area_px == 40 and params.blobs.min_area_m2 == 0.05
    p = EdgePipeline(params)
    rng = np.random.default_rng(1)
    base = floor(1, colour=True)
    for _ in range(20):
        p.process(render(base, rng, rect=None, noise=1.0))
    frame = render(base, rng, rect=(100, 50, 130, 140), value=(0, 128, 255), noise=1.0)
    frame[50:140, 100:130] = ORANGE_BGR
    blobs = p.process(frame)
    assert len(blobs) == 1
    foot = blobs.foot_px[0]
    # the foot pixel is the footprint's near edge: undistorted then H it lies half_depth_m
    # nearer the camera's nadir than the reported ground point, on the same ray
    edge = image_to_ground(H, undistort_points(foot[None], intr))[0]
    assert p.locator.geometry is not None
    nadir = p.locator.geometry.nadir
    away = blobs.ground_xy[0] - nadir
    assert np.linalg.norm(away) - np.linalg.norm(edge - nadir) == pytest.approx(
        params.foot.half_depth_m, abs=1e-6)
    e = edge - nadir
    assert away[0] * e[1] - away[1] * e[0] == pytest.approx(0.0, abs=1e-6)
    assert blobs.marker[0] > 0.95
    assert blobs.area_m2[0] > 0.05
    assert set(p.timings) >= {"segment", "shadow", "blobs", "ground", "marker", "total"}
    # the same blob is dropped when the ground-area floor is above its area
    params.blobs = params.blobs.model_copy(update={"min_area_m2": float(blobs.area_m2[0]) * 1.5})
    assert len(p.process(frame)) == 0


def test_camera_section_errors_name_the_field() -> None:
    with pytest.raises(EdgeConfigError, match="ground_points"):
        EdgeParams.from_camera(CameraConfig.model_validate(
            {"source": "x.avi", "ground_points": [{"pixel": [0, 0], "ground": [0, 0]}] * 4}))
    with pytest.raises(ValueError, match="trian_frames"):
        BackgroundConfig.model_validate({"trian_frames": 3})
    with pytest.raises(ValueError, match="colour mode needs BGR"):
        EdgePipeline(EdgeParams(background=BackgroundConfig(color=True))).process(
            np.zeros((10, 10), np.uint8))


def test_marker_evidence_counts_a_vest_not_stray_pixels() -> None:
    from darkpath.edge.marker import marker_evidence

    ev = marker_evidence(np.array([0.0, 0.03, 0.05, 0.075, 0.1, 0.3, 1.0]), 0.1)
    assert ev[0] == 0 and ev[1] == 0 and ev[2] == 0
    assert 0.4 < ev[3] < 0.6
    assert ev[4] == 1 and ev[5] == 1 and ev[6] == 1
    assert np.all(np.diff(ev) >= 0)
