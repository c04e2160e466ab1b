"""The person model (edge/person.py) and the horizon test in the pipeline, on a camera with
known pose: rendered upright cylinders standing on the floor."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from darkpath.edge.calibration import CameraIntrinsics
from darkpath.edge.pipeline import FLAG_JOINED, FLAG_SPLIT, EdgeParams, EdgePipeline
from darkpath.edge.stacked import person_pixel_width
from darkpath.schemas.config import BackgroundConfig
from tests.edge.test_foot import K, _cylinder_mask, _homography, _pose

R = _pose()
H = _homography(R)


def _floor() -> np.ndarray:
    rng = np.random.default_rng(3)
    base = cv2.resize(rng.normal(0, 1, (60, 80)).astype(np.float32), (640, 480),
                      interpolation=cv2.INTER_CUBIC)
    return 130 + 20 * base / np.abs(base).max()


FLOOR = _floor()


def _frame(rng: np.random.Generator, masks: list[np.ndarray]) -> np.ndarray:
    f = FLOOR.copy()
    for m in masks:
        f[m > 0] = 35.0
    f += rng.normal(0, 1.5, f.shape).astype(np.float32)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


def _person(centre: tuple[float, float], lo: float = 0.0, hi: float = 1.7,
            radius: float = 0.22) -> np.ndarray:
    """A person's silhouette between heights lo and hi (a cylinder slice)."""
    full = _cylinder_mask(R, centre, radius, hi)
    if lo <= 0:
        return full
    below = _cylinder_mask(R, centre, radius, lo)
    return cv2.subtract(full, below)


@pytest.fixture()
def pipe() -> EdgePipeline:
    p = EdgePipeline(EdgeParams(background=BackgroundConfig(train_frames=12, train_stride=1),
                                intrinsics=CameraIntrinsics(K, np.zeros(5)), homography=H,
                                fps=10.0))
    rng = np.random.default_rng(0)
    for _ in range(12):
        p.process(_frame(rng, []))
    assert p.state == "running"
    return p


def test_a_person_split_by_clothing_matching_the_floor_is_joined(pipe: EdgePipeline) -> None:
    rng = np.random.default_rng(1)
    torso = _person((3.0, 4.0), 0.85, 1.7)
    feet = _person((3.0, 4.0), 0.0, 0.12)
    blobs = pipe.process(_frame(rng, [torso, cv2.subtract(feet, torso)]))
    assert len(blobs) == 1, blobs.bbox
    assert np.linalg.norm(blobs.ground_xy[0] - [3.0, 4.0]) < 0.3
    assert pipe.last_flags[0] & FLAG_JOINED
    assert pipe.counts["joined"] == 1


def test_two_people_side_by_side_are_split(pipe: EdgePipeline) -> None:
    rng = np.random.default_rng(2)
    # side by side as seen from the camera: along the image's horizontal at the same range
    left, right = (2.75, 4.06), (3.25, 3.84)
    both = cv2.bitwise_or(_person(left, radius=0.26), _person(right, radius=0.26))
    _assert_cut_in_two(pipe, rng, both, (left, right))


def _assert_cut_in_two(pipe: EdgePipeline, rng: np.random.Generator, both: np.ndarray,
                       truths: tuple[tuple[float, float], ...]) -> None:
    """``both`` is one blob before the person model (they touch) and two people after it."""
    n, _ = cv2.connectedComponents(both)
    assert n == 2
    blobs = pipe.process(_frame(rng, [both]))
    assert len(blobs) == 2, blobs.bbox
    for truth in truths:
        assert np.linalg.norm(blobs.ground_xy - truth, axis=1).min() < 0.35
    assert np.all(pipe.last_flags & FLAG_SPLIT)


def test_one_person_is_not_split_or_dropped(pipe: EdgePipeline) -> None:
    rng = np.random.default_rng(3)
    for centre in ((3.0, 4.0), (1.0, 6.5), (4.5, 2.5)):
        blobs = pipe.process(_frame(rng, [_person(centre)]))
        assert len(blobs) == 1
        assert np.linalg.norm(blobs.ground_xy[0] - centre) < 0.25
        assert pipe.last_flags[0] == 0


def test_blobs_too_small_for_a_person_there_are_dropped(pipe: EdgePipeline) -> None:
    rng = np.random.default_rng(4)
    tape = _cylinder_mask(R, (2.0, 5.0), 0.3, 0.3)  # a 0.3 m tall thing, 0.6 m wide
    assert cv2.countNonZero(tape) > 200  # the pixel-size floor alone keeps it
    blobs = pipe.process(_frame(rng, [tape, _person((4.0, 3.5))]))
    assert len(blobs) == 1
    assert np.linalg.norm(blobs.ground_xy[0] - [4.0, 3.5]) < 0.25
    assert pipe.counts["not_a_person"] == 1


def test_a_blob_above_the_horizon_is_dropped_and_counted(pipe: EdgePipeline) -> None:
    rng = np.random.default_rng(5)
    # the camera looks 35 degrees down with a 77 degree field: the horizon is near row 30
    sky = np.zeros((480, 640), np.uint8)
    sky[2:24, 300:330] = 255
    blobs = pipe.process(_frame(rng, [sky, _person((3.0, 4.0))]))
    assert len(blobs) == 1
    assert np.all(np.isfinite(blobs.ground_xy))
    assert pipe.counts["above_horizon"] == 1


def test_ignore_polygons_remove_their_foreground() -> None:
    poly = [(250.0, 100.0), (420.0, 100.0), (420.0, 479.0), (250.0, 479.0)]
    p = EdgePipeline(EdgeParams(background=BackgroundConfig(train_frames=12, train_stride=1),
                                intrinsics=CameraIntrinsics(K, np.zeros(5)), homography=H,
                                fps=10.0, ignore=[poly]))
    rng = np.random.default_rng(6)
    for _ in range(12):
        p.process(_frame(rng, []))
    m = _person((3.0, 4.0))
    x, _, w, _ = cv2.boundingRect(m)
    assert x >= 250 and x + w <= 420  # the person is inside the ignored region
    assert len(p.process(_frame(rng, [m]))) == 0
    assert len(p.process(_frame(rng, [_person((0.5, 6.0))]))) == 1


def _headed(centre: tuple[float, float], body: float = 0.2) -> np.ndarray:
    """A person with a head: a body to 1.45 m and a narrower head to 1.7 m."""
    return cv2.bitwise_or(_cylinder_mask(R, centre, body, 1.45), _person(centre, 1.4, 1.7, 0.1))


def test_two_heads_in_a_blob_too_narrow_for_two_bodies_are_cut_at_the_neck(
        pipe: EdgePipeline) -> None:
    rng = np.random.default_rng(7)
    # shoulder to shoulder across the line of sight: the rows are not two persons wide
    left, right = (2.8, 4.07), (3.2, 3.93)
    both = cv2.bitwise_or(_headed(left), _headed(right))
    rows = np.count_nonzero(both, axis=1)
    geo = pipe.locator.geometry
    assert geo is not None
    width = person_pixel_width(geo, np.linalg.inv(H), None, np.array([[3.0, 4.0]]), 0.5, 1.7)
    # not wide enough to be cut as people side by side by its rows
    assert np.median(rows[rows > 0]) < pipe.params.foot.split_width_ratio * width[0]
    _assert_cut_in_two(pipe, rng, both, (left, right))


def test_a_hand_raised_beside_the_head_is_no_second_head(pipe: EdgePipeline) -> None:
    rng = np.random.default_rng(8)
    centre = (3.0, 4.0)
    arm = _person((3.0, 3.78), 1.0, 1.8, 0.04)  # a forearm raised above the head, at his side
    m = cv2.bitwise_or(_headed(centre), arm)
    assert cv2.connectedComponents(m)[0] == 2
    blobs = pipe.process(_frame(rng, [m]))
    assert len(blobs) == 1
    assert np.linalg.norm(blobs.ground_xy[0] - centre) < 0.3
    assert pipe.last_flags[0] == 0
