"""Homography (paper eqs. 3-15), undistortion and chessboard intrinsics."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import pytest

from darkpath.edge.calibration import (
    CalibrationError,
    CameraIntrinsics,
    calibrate_intrinsics,
    distort_points,
    dlt_homography,
    fit_homography,
    ground_area_scale,
    image_to_ground,
    undistort_points,
)

H_TRUE = np.array([[0.02, 0.003, -4.0], [0.001, 0.05, -6.0], [0.0002, 0.004, 1.0]])


def _pixels(n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform([20, 200], [620, 470], (n, 2))


def test_dlt_agrees_with_cv2_find_homography() -> None:
    rng = np.random.default_rng(1)
    px = _pixels(12, rng)
    gr = image_to_ground(H_TRUE, px) + rng.normal(0, 0.01, (12, 2))
    ours = dlt_homography(px, gr)
    ref, _ = cv2.findHomography(px, gr, 0)
    probe = _pixels(50, rng)
    # both minimise an algebraic error on normalised points: same solution to ~mm
    assert np.abs(image_to_ground(ours, probe) - image_to_ground(ref, probe)).max() < 5e-3
    exact = dlt_homography(px[:4], image_to_ground(H_TRUE, px[:4]))
    ref4, _ = cv2.findHomography(px[:4], image_to_ground(H_TRUE, px[:4]), 0)
    np.testing.assert_allclose(exact / exact[2, 2], ref4 / ref4[2, 2], rtol=1e-4, atol=1e-8)
    np.testing.assert_allclose(exact / exact[2, 2], H_TRUE, rtol=1e-8, atol=1e-12)


def test_recovers_known_homography_from_noisy_points() -> None:
    rng = np.random.default_rng(2)
    px = _pixels(30, rng)
    gr_true = image_to_ground(H_TRUE, px)
    fit = fit_homography(px + rng.normal(0, 0.5, px.shape), gr_true)
    probe = _pixels(200, rng)
    err = np.linalg.norm(image_to_ground(fit.H, probe) - image_to_ground(H_TRUE, probe), axis=1)
    assert err.max() < 0.05
    assert fit.inliers.all()
    assert 0 < fit.rms_m < 0.05


def test_ransac_flags_an_outlier() -> None:
    rng = np.random.default_rng(3)
    px = _pixels(10, rng)
    gr = image_to_ground(H_TRUE, px)
    gr[4] += (2.0, -1.5)
    fit = fit_homography(px, gr, ransac_threshold_m=0.1)
    assert not fit.inliers[4] and fit.inliers.sum() == 9
    assert fit.errors_m[4] > 1.0
    assert fit.rms_m < 1e-6


def test_eth_h_txt_reproduced_from_sampled_pairs(shared_data: Path) -> None:
    # ETH's H.txt maps (row, col, 1) to world; we fit on (u, v) = (col, row)
    H_rc = np.loadtxt(shared_data / "eth_ucy" / "seq_eth" / "H.txt")
    rng = np.random.default_rng(4)
    uv = rng.uniform([0, 0], [640, 480], (20, 2))
    world = image_to_ground(H_rc, uv[:, ::-1])
    fit = fit_homography(uv, world + rng.normal(0, 0.005, world.shape))
    swap = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1]], float)
    expect = H_rc @ swap
    np.testing.assert_allclose(fit.H / fit.H[2, 2], expect / expect[2, 2], rtol=0.05, atol=2e-4)
    probe = rng.uniform([0, 0], [640, 480], (100, 2))
    err = np.linalg.norm(image_to_ground(fit.H, probe) - image_to_ground(H_rc, probe[:, ::-1]),
                         axis=1)
    assert err.max() < 0.05


@pytest.mark.parametrize(
    ("px", "gr", "words"),
    [
        ([[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0, 1]], "at least 4"),
        ([[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]], [[0, 0], [1, 0], [0, 1], [1, 1], [2, 3]],
         "collinear"),
        ([[0, 0], [10, 0], [20, 0], [5, 9]], [[0, 0], [1, 0], [0, 1], [1, 1]], "collinear"),
        ([[0, 0], [1, 0], [0, 1], [1, 1]], [[0, 0], [1, 0], [0, 1]], "pair up"),
        ([[0, 0], [1, 0], [0, 1], [np.nan, 1]], [[0, 0], [1, 0], [0, 1], [1, 1]], "NaN"),
    ],
)
def test_degenerate_input_raises_clear_error(px: list, gr: list, words: str) -> None:
    with pytest.raises(CalibrationError, match=words):
        fit_homography(np.array(px, float), np.array(gr, float))


def test_ground_area_scale_matches_finite_differences() -> None:
    p = np.array([[300.0, 400.0], [100.0, 250.0]])
    s = ground_area_scale(H_TRUE, p)
    g0 = image_to_ground(H_TRUE, p)
    gu = image_to_ground(H_TRUE, p + np.array([1e-3, 0])) - g0
    gv = image_to_ground(H_TRUE, p + np.array([0, 1e-3])) - g0
    fd = np.abs(gu[:, 0] * gv[:, 1] - gu[:, 1] * gv[:, 0]) / 1e-6
    np.testing.assert_allclose(s, fd, rtol=1e-3)


@pytest.mark.parametrize("model", ["standard", "fisheye"])
def test_undistort_inverts_distortion(model: Literal["standard", "fisheye"]) -> None:
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    D = [-0.28, 0.09, 0.001, -0.0005, -0.01] if model == "standard" else [0.05, -0.02, 0.01, 0]
    intr = CameraIntrinsics(K, np.array(D), model)
    rng = np.random.default_rng(5)
    und = rng.uniform([40, 40], [600, 440], (100, 2))
    raw = distort_points(und, intr)
    assert np.abs(raw - und).max() > 2.0  # the lens really moves points
    np.testing.assert_allclose(undistort_points(raw, intr), und, atol=0.05)
    np.testing.assert_allclose(undistort_points(raw, None), raw)


def _read_cv_yaml(path: Path, key: str) -> np.ndarray:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        return fs.getNode(key).mat()
    finally:
        fs.release()


def _read_gray(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert img is not None, f"cannot read {path}"
    return img


def test_chessboard_calibration_matches_reference(shared_data: Path) -> None:
    d = shared_data / "opencv_calib"
    files = sorted(d.glob("left*.jpg"))
    fit = calibrate_intrinsics([_read_gray(f) for f in files],
                               [f.name for f in files], board=(9, 6), square=0.025)
    assert fit.rejected == [] and len(fit.used) == 13
    assert fit.rms_px < 0.6
    K = fit.intrinsics.camera_matrix
    ref_K = _read_cv_yaml(d / "left_intrinsics.yml", "camera_matrix")
    ref_D = _read_cv_yaml(d / "left_intrinsics.yml", "distortion_coefficients").ravel()
    np.testing.assert_allclose(K[[0, 1], [0, 1]], ref_K[[0, 1], [0, 1]], rtol=0.01)
    np.testing.assert_allclose(K[:2, 2], ref_K[:2, 2], atol=3.0)
    # the stereo reference (intrinsics.yml, M1 = left camera): same K within 1 % / 8 px
    M1 = _read_cv_yaml(d / "intrinsics.yml", "M1")
    np.testing.assert_allclose(K[[0, 1], [0, 1]], M1[[0, 1], [0, 1]], rtol=0.01)
    np.testing.assert_allclose(K[:2, 2], M1[:2, 2], atol=8.0)
    # distortion compared by its effect: undistorted positions over the frame agree
    grid = np.stack(np.meshgrid(np.linspace(20, 620, 13), np.linspace(20, 460, 10)), -1)
    grid = grid.reshape(-1, 2)
    ours = undistort_points(grid, fit.intrinsics)
    ref = undistort_points(grid, CameraIntrinsics(ref_K, ref_D, "standard"))
    assert np.abs(ours - ref).max() < 2.0
    assert np.abs(ours - grid).max() > 20.0  # and the lens distortion is real


def test_board_not_found_names_the_images() -> None:
    blank = [np.full((120, 160), 128, np.uint8) for _ in range(3)]
    with pytest.raises(CalibrationError, match=r"not found in: a\.png, b\.png, c\.png"):
        calibrate_intrinsics(blank, ["a.png", "b.png", "c.png"])
