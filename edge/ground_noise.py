"""How uncertain each blob's ground point is: a 2x2 ground covariance per blob.

A foot point found in the image errs by some pixels; the homography maps that error to the
ground through its Jacobian at the foot point, J = ∂(x, y)/∂(u, v) of (x, y) = H(u, v), so the
ground covariance is

    R = J diag(σ_u², σ_v²) Jᵀ + floor_m² I.

A pixel covers more ground the farther it looks, and more along the camera's ray (rows) than
across it, so R is long along the ray and grows with distance. The pixel error scales with how
big a person looks there: σ_u = σ_v = ``noise_ratio`` · e, e the pixel height of a person
standing at the foot point (edge/stacked.py's person_pixel_height), so a far, small person's
foot row errs by fewer pixels but each pixel is more ground. When the feet are hidden
(edge/occluders.py) the foot row is a guess: σ_v = ``hidden_noise_ratio`` · e. ``floor_m``
covers what the image cannot see (a person's footprint, the calibration's own error).
The tracker uses R in its gate and in eq. 20 in place of σ_m² I (fusion/association.py).
"""

from __future__ import annotations

import numpy as np

from darkpath.edge.calibration import CameraIntrinsics, undistort_points
from darkpath.edge.foot import CameraGeometry
from darkpath.edge.stacked import person_pixel_height
from darkpath.schemas.config import FootConfig

# the image part of a covariance is capped at this standard deviation (metres; fusion refuses
# covariances beyond fusion.feeder.COV_MAX_M), and stands in where it cannot be computed
MAX_SD_M = 10.0


def homography_jacobian(H: np.ndarray, pixels_undistorted: np.ndarray) -> np.ndarray:
    """(B, 2, 2) Jacobians ∂(x, y)/∂(u, v) of the ground point (x, y) = H(u, v) at each pixel."""
    uv1 = np.column_stack([pixels_undistorted, np.ones(pixels_undistorted.shape[0])])
    p = uv1 @ H.T  # (B, 3) homogeneous ground points
    with np.errstate(divide="ignore", invalid="ignore"):
        g = p[:, :2] / p[:, 2:3]
        J = (H[None, :2, :2] - g[:, :, None] * H[None, 2:3, :2]) / p[:, 2, None, None]
    return J


def ground_covariance(H: np.ndarray, pixels_undistorted: np.ndarray, person_px: np.ndarray,
                      hidden: np.ndarray, noise_ratio: float, hidden_noise_ratio: float,
                      floor_m: float) -> np.ndarray:
    """(B, 2, 2) ground covariances (m²) of B foot points (undistorted pixels (B, 2)), a
    person's pixel height ``person_px`` (B,) at each and whether its feet are hidden (B,), by
    the module docstring's rule. The image part is capped at MAX_SD_M (its shape kept) and is
    MAX_SD_M² I where it cannot be computed (no person height, a point on the horizon)."""
    J = homography_jacobian(H, pixels_undistorted)
    e = np.abs(np.asarray(person_px, dtype=np.float64))
    su = noise_ratio * e
    sv = np.where(np.asarray(hidden, bool), hidden_noise_ratio, noise_ratio) * e
    # J diag(su², sv²) Jᵀ, column by column
    R = (su[:, None, None] ** 2 * J[:, :, 0, None] * J[:, None, :, 0]
         + sv[:, None, None] ** 2 * J[:, :, 1, None] * J[:, None, :, 1])
    bad = ~np.isfinite(R).all(axis=(1, 2))
    R[bad] = MAX_SD_M**2 * np.eye(2)
    a, b, c = R[:, 0, 0], R[:, 0, 1], R[:, 1, 1]
    top = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
    R *= np.minimum(1.0, MAX_SD_M**2 / np.maximum(top, 1e-300))[:, None, None]
    R[:, 0, 0] += floor_m**2
    R[:, 1, 1] += floor_m**2
    return R


def blob_covariance(foot: FootConfig, geometry: CameraGeometry, H: np.ndarray,
                    H_inv: np.ndarray, intrinsics: CameraIntrinsics | None, foot_px: np.ndarray,
                    ground: np.ndarray, hidden: np.ndarray) -> np.ndarray:
    """(B, 2, 2) ground covariances of one frame's blobs (raw foot pixels ``foot_px``, their
    ground points, hidden flags) with the ``foot`` section's ratios and floor."""
    e = person_pixel_height(geometry, H, intrinsics, foot_px, ground, foot.person_height_m, H_inv)
    return ground_covariance(H, undistort_points(foot_px, intrinsics), e, hidden,
                             foot.noise_ratio, foot.hidden_noise_ratio, foot.noise_floor_m)
