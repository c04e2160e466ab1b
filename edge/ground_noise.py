"""How uncertain each blob's ground point is: a 2x2 ground covariance per blob.

A foot point found in the image errs by some pixels; the homography maps that error to the
ground through its Jacobian at the foot point, J = ∂(x, y)/∂(u, v) of (x, y) = H(u, v), so the
ground covariance is

    R = J diag(σ_u², σ_v²) Jᵀ + floor_m² I.

A pixel covers more ground the farther it looks, and more along the camera's ray (rows) than
across it, so R is long along the ray and grows with distance. The pixel error scales with how
big a person looks there: σ_u = σ_v = ``noise_ratio`` · e, e the (undistorted) pixel height
of a person standing at the foot point (edge/stacked.py's person_pixel_height), so a far,
small person's foot row errs by fewer pixels but each pixel is more ground. When the feet are hidden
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


def _jacobian_terms(H: np.ndarray, pixels_undistorted: np.ndarray) -> tuple[np.ndarray, ...]:
    """J's entries (B,) each: ∂x/∂u, ∂x/∂v, ∂y/∂u, ∂y/∂v of (x, y) = H(u, v)."""
    u, v = pixels_undistorted[:, 0], pixels_undistorted[:, 1]
    w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
    x = (H[0, 0] * u + H[0, 1] * v + H[0, 2]) / w
    y = (H[1, 0] * u + H[1, 1] * v + H[1, 2]) / w
    return ((H[0, 0] - x * H[2, 0]) / w, (H[0, 1] - x * H[2, 1]) / w,
            (H[1, 0] - y * H[2, 0]) / w, (H[1, 1] - y * H[2, 1]) / w)


def homography_jacobian(H: np.ndarray, pixels_undistorted: np.ndarray) -> np.ndarray:
    """(B, 2, 2) Jacobians ∂(x, y)/∂(u, v) of the ground point (x, y) = H(u, v) at each pixel."""
    with np.errstate(divide="ignore", invalid="ignore"):
        xu, xv, yu, yv = _jacobian_terms(H, pixels_undistorted)
    return np.stack([np.stack([xu, xv], -1), np.stack([yu, yv], -1)], 1)


def ground_covariance(H: np.ndarray, pixels_undistorted: np.ndarray, person_px: np.ndarray,
                      hidden: np.ndarray, noise_ratio: float, hidden_noise_ratio: float,
                      floor_m: float) -> np.ndarray:
    """(B, 2, 2) ground covariances (m²) of B foot points (undistorted pixels (B, 2)), a
    person's pixel height ``person_px`` (B,) at each and whether its feet are hidden (B,), by
    the module docstring's rule. The image part is capped at MAX_SD_M (its shape kept) and is
    MAX_SD_M² I where it cannot be computed (no person height, a point on the horizon)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        xu, xv, yu, yv = _jacobian_terms(H, pixels_undistorted)
        e = np.abs(np.asarray(person_px, dtype=np.float64))
        su2 = (noise_ratio * e) ** 2
        sv2 = np.where(np.asarray(hidden, bool), hidden_noise_ratio**2, noise_ratio**2) * e * e
        a = su2 * xu * xu + sv2 * xv * xv  # J diag(su², sv²) Jᵀ
        b = su2 * xu * yu + sv2 * xv * yv
        c = su2 * yu * yu + sv2 * yv * yv
        bad = ~(np.isfinite(a) & np.isfinite(b) & np.isfinite(c))
        top = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
        k = np.minimum(1.0, MAX_SD_M**2 / np.maximum(top, 1e-300))
    big = MAX_SD_M**2
    f2 = floor_m**2
    R = np.empty((a.shape[0], 2, 2))
    R[:, 0, 0] = np.where(bad, big, k * a) + f2
    R[:, 1, 1] = np.where(bad, big, k * c) + f2
    R[:, 0, 1] = R[:, 1, 0] = np.where(bad, 0.0, k * b)
    return R


def blob_covariance(foot: FootConfig, geometry: CameraGeometry, H: np.ndarray,
                    H_inv: np.ndarray, intrinsics: CameraIntrinsics | None, foot_px: np.ndarray,
                    ground: np.ndarray, hidden: np.ndarray) -> np.ndarray:
    """(B, 2, 2) ground covariances of one frame's blobs (raw foot pixels ``foot_px``, their
    ground points, hidden flags) with the ``foot`` section's ratios and floor. The person's
    height is taken in undistorted pixels, those H maps."""
    und = undistort_points(foot_px, intrinsics)
    e = person_pixel_height(geometry, H, None, und, ground, foot.person_height_m, H_inv)
    return ground_covariance(H, und, e, hidden, foot.noise_ratio, foot.hidden_noise_ratio,
                             foot.noise_floor_m)
