"""Image → ground plane: the paper's DLT homography (section 3), undistortion, intrinsics.

Pixels of the raw (distorted) frame are first undistorted with the camera's intrinsics
(``undistort_points``, points only, never whole frames), then mapped to the ground plane in
metres by a homography H fitted from n ≥ 4 marked image↔ground pairs (``fit_homography``).

Conventions: pixel coordinates are OpenCV's (u right, v down, pixel centres at integers);
H maps an undistorted pixel (u, v, 1) to ground (X, Y, Z) and the ground point is (X/Z, Y/Z)
(eq. 3–4 with the division the paper writes as "letting Z = 1").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

DistortionModel = Literal["standard", "fisheye"]

# iterate undistortion to convergence: the default leaves ~0.6 px in wide-angle corners
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
_EYE3 = np.eye(3)
_ZERO3 = np.zeros(3)


class CalibrationError(ValueError):
    """Calibration input that cannot give a unique, well-defined answer."""


# ----------------------------------------------------------------------------- homography


def _as_points(name: str, pts: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    arr = np.asarray(pts, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise CalibrationError(f"{name} must be an (N, 2) array of points, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(f"{name} holds NaN or infinite coordinates")
    return arr


def hartley_normalisation(pts: np.ndarray) -> np.ndarray:
    """3×3 similarity T moving the centroid to the origin, mean distance to √2 (Hartley 1997)."""
    centre = pts.mean(axis=0)
    mean_dist = float(np.mean(np.linalg.norm(pts - centre, axis=1)))
    if mean_dist <= 0.0:
        raise CalibrationError("all points coincide")
    s = np.sqrt(2.0) / mean_dist
    return np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])


def _apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:2, :2].T + T[:2, 2]


def dlt_matrix(image_xy: np.ndarray, ground_xy: np.ndarray) -> np.ndarray:
    """The 2n×9 matrix A of A h = 0: two rows per pair, eqs. 13 and 14 of the paper."""
    x, y = image_xy[:, 0], image_xy[:, 1]
    X, Y = ground_xy[:, 0], ground_xy[:, 1]
    n = image_xy.shape[0]
    one, zero = np.ones(n), np.zeros(n)
    row_x = np.stack([x, y, one, zero, zero, zero, -x * X, -y * X, -X], axis=1)  # eq. 13
    row_y = np.stack([zero, zero, zero, x, y, one, -x * Y, -y * Y, -Y], axis=1)  # eq. 14
    A = np.empty((2 * n, 9))
    A[0::2] = row_x
    A[1::2] = row_y
    return A


def _collinear(pts: np.ndarray, tol: float = 1e-6) -> bool:
    """True when all points lie on one line (relative to their spread)."""
    c = pts - pts.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    return bool(s[0] <= 0.0 or s[-1] / s[0] < tol)


def _check_pairs(image_xy: np.ndarray, ground_xy: np.ndarray) -> None:
    n = image_xy.shape[0]
    if ground_xy.shape[0] != n:
        raise CalibrationError(
            f"got {n} image points but {ground_xy.shape[0]} ground points; they must pair up"
        )
    if n < 4:
        raise CalibrationError(f"a homography needs at least 4 point pairs, got {n}")
    for name, pts in (("image", image_xy), ("ground", ground_xy)):
        if _collinear(pts):
            raise CalibrationError(f"the {name} points are collinear; a homography needs "
                                   "at least 4 points with no line through all of them")
    if n == 4:
        for drop in range(4):
            keep = [i for i in range(4) if i != drop]
            for name, pts in (("image", image_xy), ("ground", ground_xy)):
                if _collinear(pts[keep]):
                    raise CalibrationError(
                        f"with 4 pairs no 3 may be collinear, but {name} points {keep} are"
                    )


def dlt_homography(image_xy: np.ndarray, ground_xy: np.ndarray) -> np.ndarray:
    """H with ground ~ H @ (u, v, 1), by the paper's SVD (eqs. 3–15) on Hartley-normalised points.

    A = U D Vᵀ (eq. 15); h is the right singular vector of the smallest singular value.
    Raises CalibrationError for fewer than 4 pairs, collinear points, or a rank-deficient A.
    """
    image_xy = _as_points("image points", image_xy)
    ground_xy = _as_points("ground points", ground_xy)
    _check_pairs(image_xy, ground_xy)
    return _dlt_unchecked(image_xy, ground_xy)


def _dlt_unchecked(image_xy: np.ndarray, ground_xy: np.ndarray) -> np.ndarray:
    Ti = hartley_normalisation(image_xy)
    Tg = hartley_normalisation(ground_xy)
    A = dlt_matrix(_apply(Ti, image_xy), _apply(Tg, ground_xy))
    _, s, vt = np.linalg.svd(A)
    # a unique solution needs rank(A) = 8: the second smallest singular value must not vanish
    if s[7] < 1e-9 * s[0]:
        raise CalibrationError("the point pairs do not determine a unique homography "
                               "(degenerate configuration)")
    Hn = vt[-1].reshape(3, 3)
    H = np.linalg.inv(Tg) @ Hn @ Ti
    scale = H[2, 2] if abs(H[2, 2]) > 1e-12 * np.abs(H).max() else np.linalg.norm(H)
    H = H / scale
    if abs(np.linalg.det(H)) < 1e-12 * np.abs(H).max() ** 3:
        raise CalibrationError("the fitted homography is singular (degenerate point pairs)")
    return H


def image_to_ground(H: np.ndarray, pixels_undistorted: np.ndarray) -> np.ndarray:
    """Map undistorted pixels (N, 2) to ground metres (N, 2): X = H x, then divide by Z."""
    p = np.asarray(pixels_undistorted, dtype=np.float64).reshape(-1, 2)
    X = p @ H[:, :2].T + H[:, 2]
    return X[:, :2] / X[:, 2:3]


@dataclass
class HomographyFit:
    """A fitted H with its per-pair reprojection error on the ground (metres)."""

    H: np.ndarray
    errors_m: np.ndarray
    inliers: np.ndarray
    rms_m: float = field(init=False)

    def __post_init__(self) -> None:
        e = self.errors_m[self.inliers]
        self.rms_m = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def fit_homography(
    image_xy: np.ndarray | Sequence[Sequence[float]],
    ground_xy: np.ndarray | Sequence[Sequence[float]],
    *,
    ransac_threshold_m: float = 0.15,
    ransac_iterations: int = 2000,
    confidence: float = 0.999,
    seed: int = 0,
) -> HomographyFit:
    """Fit H (undistorted pixels → ground metres); RANSAC over 4-pair samples when n > 4.

    With more than four pairs, the largest set of pairs within ``ransac_threshold_m`` of their
    ground position is found from minimal DLT samples, and H is refitted on all of them. Pairs
    outside are reported as outliers (``inliers`` False), never silently used.
    """
    image_xy = _as_points("image points", image_xy)
    ground_xy = _as_points("ground points", ground_xy)
    _check_pairs(image_xy, ground_xy)
    n = image_xy.shape[0]
    inliers = np.ones(n, dtype=bool)
    if n > 4:
        inliers = _ransac(image_xy, ground_xy, ransac_threshold_m, ransac_iterations,
                          confidence, seed)
        if inliers.sum() < 4:
            raise CalibrationError(
                f"only {int(inliers.sum())} of {n} pairs agree within {ransac_threshold_m} m; "
                "check the marked points"
            )
    H = dlt_homography(image_xy[inliers], ground_xy[inliers])
    errors = np.linalg.norm(image_to_ground(H, image_xy) - ground_xy, axis=1)
    return HomographyFit(H=H, errors_m=errors, inliers=inliers)


def _ransac(image_xy: np.ndarray, ground_xy: np.ndarray, thr: float, max_iter: int,
            confidence: float, seed: int) -> np.ndarray:
    n = image_xy.shape[0]
    rng = np.random.default_rng(seed)
    best = np.zeros(n, dtype=bool)
    best_err = np.inf
    need = max_iter
    it = 0
    while it < min(need, max_iter):
        it += 1
        idx = rng.choice(n, size=4, replace=False)
        try:
            _check_pairs(image_xy[idx], ground_xy[idx])
            H = _dlt_unchecked(image_xy[idx], ground_xy[idx])
        except CalibrationError:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            err = np.linalg.norm(image_to_ground(H, image_xy) - ground_xy, axis=1)
        inl = err < thr
        score = float(np.sum(np.minimum(err, thr)))
        if inl.sum() > best.sum() or (inl.sum() == best.sum() and score < best_err):
            best, best_err = inl, score
            w = inl.mean()
            if w >= 1.0:
                break
            need = int(np.ceil(np.log(1 - confidence) / np.log(max(1e-12, 1 - w**4))))
    if best.sum() >= 4:
        # one refinement: refit on the inliers and re-select (guards against a lucky sample)
        try:
            H = _dlt_unchecked(image_xy[best], ground_xy[best])
            err = np.linalg.norm(image_to_ground(H, image_xy) - ground_xy, axis=1)
            if (err < thr).sum() >= best.sum():
                best = err < thr
        except CalibrationError:
            pass
    return best


def ground_area_scale(H: np.ndarray, pixels_undistorted: np.ndarray) -> np.ndarray:
    """|det J| of the image→ground map at each pixel: m² of ground per px² (= det H / w³)."""
    p = np.asarray(pixels_undistorted, dtype=np.float64).reshape(-1, 2)
    Hn = H / H[2, 2] if abs(H[2, 2]) > 0 else H
    w = p @ Hn[2, :2] + Hn[2, 2]
    return np.abs(np.linalg.det(Hn) / w**3)


# ----------------------------------------------------------------------------- undistortion


@dataclass
class CameraIntrinsics:
    """K and distortion; ``model`` 'standard' (k1 k2 p1 p2 [k3 ...]) or 'fisheye' (k1..k4)."""

    camera_matrix: np.ndarray
    distortion: np.ndarray
    model: DistortionModel = "standard"

    def __post_init__(self) -> None:
        self.camera_matrix = np.asarray(self.camera_matrix, dtype=np.float64)
        self.distortion = np.asarray(self.distortion, dtype=np.float64).ravel()
        if self.camera_matrix.shape != (3, 3):
            raise CalibrationError(f"camera_matrix must be 3x3, got {self.camera_matrix.shape}")
        if self.model not in ("standard", "fisheye"):
            raise CalibrationError(f"distortion model must be standard or fisheye, "
                                   f"got {self.model!r}")
        n = self.distortion.size
        if self.model == "fisheye" and n not in (0, 4):
            raise CalibrationError(f"fisheye distortion has 4 coefficients, got {n}")
        if self.model == "standard" and n not in (0, 4, 5, 8, 12, 14):
            raise CalibrationError(f"standard distortion has 4, 5, 8, 12 or 14 coefficients, "
                                   f"got {n}")
        if self.model == "fisheye" and n == 0:
            self.distortion = np.zeros(4)

    @classmethod
    def from_mapping(cls, m: dict) -> CameraIntrinsics:
        return cls(np.asarray(m["camera_matrix"], dtype=np.float64),
                   np.asarray(m.get("distortion") or [], dtype=np.float64),
                   m.get("model", "standard"))

    def to_mapping(self) -> dict:
        return {"camera_matrix": self.camera_matrix.tolist(),
                "distortion": self.distortion.tolist(), "model": self.model}


def undistort_points(pixels: np.ndarray, intrinsics: CameraIntrinsics | None) -> np.ndarray:
    """Raw (distorted) pixels (N, 2) → undistorted pixels (N, 2) in the same K (P = K)."""
    p = np.ascontiguousarray(np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2))
    if intrinsics is None or p.shape[0] == 0:
        return p.reshape(-1, 2).copy()
    K, D = intrinsics.camera_matrix, intrinsics.distortion
    if intrinsics.model == "fisheye":
        out = cv2.fisheye.undistortPoints(p, K, D, R=_EYE3, P=K, criteria=_UNDISTORT_CRITERIA)
    else:
        out = cv2.undistortPoints(p, K, D, R=_EYE3, P=K, criteria=_UNDISTORT_CRITERIA)
    return out.reshape(-1, 2).astype(np.float64)


class PixelEdgeUndistortion:
    """``undistort_points`` of every pixel's lower edge centre (column x, row r: (x, r + ½)),
    computed once for an image size: the points of lower envelopes are looked up, not solved
    again each frame (the solver treats each point alone, so the values are the same)."""

    ROWS_PER_BLOCK = 32  # solved a block of rows at a time: no image-sized temporaries

    def __init__(self, intrinsics: CameraIntrinsics, shape: tuple[int, int]) -> None:
        h, w = shape
        self.shape = (h, w)
        self.table = np.empty((h, w, 2))
        xs = np.arange(w, dtype=np.float64)
        for r0 in range(0, h, self.ROWS_PER_BLOCK):
            r1 = min(r0 + self.ROWS_PER_BLOCK, h)
            grid = np.stack([np.tile(xs, r1 - r0), np.repeat(np.arange(r0, r1) + 0.5, w)],
                            axis=1)
            self.table[r0:r1] = undistort_points(grid, intrinsics).reshape(r1 - r0, w, 2)

    def lookup(self, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(N, 2) undistorted lower edge centres of pixels (``cols``, ``rows``) (N,) int, inside
        the image."""
        return self.table[rows, cols]


def distort_points(pixels_undistorted: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Inverse of ``undistort_points`` (undistorted pixels → raw pixels), for tests and sims."""
    p = np.asarray(pixels_undistorted, dtype=np.float64).reshape(-1, 2).tolist()
    K, D = intrinsics.camera_matrix, intrinsics.distortion
    (fx, _, cx), (_, fy, cy), _ = K.tolist()
    # normalised image coordinates, in plain floats (a few points a call)
    if intrinsics.model == "fisheye":
        norm = np.array([((u - cx) / fx, (v - cy) / fy) for u, v in p], np.float64)
        out = cv2.fisheye.distortPoints(norm.reshape(-1, 1, 2), K, D)
    else:
        obj = np.array([((u - cx) / fx, (v - cy) / fy, 1.0) for u, v in p], np.float64)
        out, _ = cv2.projectPoints(obj.reshape(-1, 1, 3), _ZERO3, _ZERO3, K, D)
    return out.reshape(-1, 2)


# ----------------------------------------------------------------------------- intrinsics


@dataclass
class IntrinsicsFit:
    intrinsics: CameraIntrinsics
    rms_px: float
    image_size: tuple[int, int]
    used: list[str]
    rejected: list[str]


def board_object_points(board: tuple[int, int], square: float) -> np.ndarray:
    """(cols·rows, 3) corner coordinates of a chessboard with ``board`` = (cols, rows) corners."""
    cols, rows = board
    g = np.zeros((rows * cols, 3), np.float32)
    g[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return g


def find_board(gray: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel chessboard corners (N, 1, 2) float32, or None when the board is not found."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(gray, board, flags=flags)
    if not ok:
        return None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)
    return cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), crit)


def calibrate_intrinsics(
    images: Sequence[np.ndarray],
    names: Sequence[str] | None = None,
    *,
    board: tuple[int, int] = (9, 6),
    square: float = 0.025,
    fisheye: bool = False,
    min_views: int = 3,
    progress: object | None = None,
) -> IntrinsicsFit:
    """K, distortion and RMS reprojection error (px) from chessboard views.

    ``board`` is (columns, rows) of inner corners. Views where the board is not found are
    skipped and listed in ``rejected``; fewer than ``min_views`` usable views raise a
    CalibrationError naming the images without a board. All views must share one size.
    """
    names = list(names) if names is not None else [f"image {i}" for i in range(len(images))]
    if len(names) != len(images):
        raise CalibrationError("names and images differ in length")
    if not images:
        raise CalibrationError("no images given")
    obj = board_object_points(board, square)
    obj_pts, img_pts, used, rejected = [], [], [], []
    size: tuple[int, int] | None = None
    for i, (img, name) in enumerate(zip(images, names, strict=True)):
        if img is None or img.size == 0:
            rejected.append(name)
            continue
        gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        wh = (gray.shape[1], gray.shape[0])
        if size is None:
            size = wh
        elif wh != size:
            raise CalibrationError(f"{name} is {wh[0]}x{wh[1]} but earlier images are "
                                   f"{size[0]}x{size[1]}; calibrate one camera size at a time")
        corners = find_board(gray, board)
        if callable(progress):
            progress(i + 1, len(images))
        if corners is None:
            rejected.append(name)
            continue
        obj_pts.append(obj)
        img_pts.append(corners)
        used.append(name)
    if len(used) < min_views or size is None:
        raise CalibrationError(
            f"chessboard {board[0]}x{board[1]} found in {len(used)} image(s), need {min_views}; "
            f"not found in: {', '.join(rejected) or '(none)'}"
        )
    if fisheye:
        K: np.ndarray = np.eye(3)
        D: np.ndarray = np.zeros((4, 1))
        flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-7)
        rms, K, D, _, _ = cv2.fisheye.calibrate(
            [o.reshape(-1, 1, 3).astype(np.float64) for o in obj_pts],
            [c.reshape(-1, 1, 2).astype(np.float64) for c in img_pts],
            size, K, D, flags=flags, criteria=crit)
        intr = CameraIntrinsics(K, D.ravel(), "fisheye")
    else:
        rms, K, D, _, _ = cv2.calibrateCamera(obj_pts, img_pts, size, None, None)
        intr = CameraIntrinsics(K, D.ravel(), "standard")
    return IntrinsicsFit(intrinsics=intr, rms_px=float(rms), image_size=size, used=used,
                         rejected=rejected)
