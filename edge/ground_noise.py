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

import math

import numpy as np

from darkpath.edge.calibration import CameraIntrinsics, undistort_points
from darkpath.edge.foot import CameraGeometry
from darkpath.edge.stacked import person_pixel_height
from darkpath.schemas.config import FootConfig

# the image part of a covariance is capped at this standard deviation (metres; fusion refuses
# covariances beyond fusion.feeder.COV_MAX_M), and stands in where it cannot be computed
MAX_SD_M = 10.0


def _jacobian_row(H: np.ndarray, u: float, v: float) -> tuple[float, float, float, float]:
    """J's entries ∂x/∂u, ∂x/∂v, ∂y/∂u, ∂y/∂v of (x, y) = H(u, v) at one undistorted pixel,
    NaN where the pixel is on the horizon (w = 0)."""
    (h00, h01, h02), (h10, h11, h12), (h20, h21, h22) = H.tolist()
    w = h20 * u + h21 * v + h22
    if w == 0.0:
        return (math.nan,) * 4
    x = (h00 * u + h01 * v + h02) / w
    y = (h10 * u + h11 * v + h12) / w
    return (h00 - x * h20) / w, (h01 - x * h21) / w, (h10 - y * h20) / w, (h11 - y * h21) / w


def homography_jacobian(H: np.ndarray, pixels_undistorted: np.ndarray) -> np.ndarray:
    """(B, 2, 2) Jacobians ∂(x, y)/∂(u, v) of the ground point (x, y) = H(u, v) at each pixel."""
    return np.array([_jacobian_row(H, u, v) for u, v in
                     np.asarray(pixels_undistorted, np.float64).reshape(-1, 2).tolist()]
                    ).reshape(-1, 2, 2)


def ground_covariance(H: np.ndarray, pixels_undistorted: np.ndarray, person_px: np.ndarray,
                      hidden: np.ndarray, noise_ratio: float, hidden_noise_ratio: float,
                      floor_m: float) -> np.ndarray:
    """(B, 2, 2) ground covariances (m²) of B foot points (undistorted pixels (B, 2)), a
    person's pixel height ``person_px`` (B,) at each and whether its feet are hidden (B,), by
    the module docstring's rule. The image part is capped at MAX_SD_M (its shape kept) and is
    MAX_SD_M² I where it cannot be computed (no person height, a point on the horizon)."""
    big = MAX_SD_M**2
    f2 = floor_m**2
    s_seen, s_hidden = noise_ratio**2, hidden_noise_ratio**2
    out = []
    # a few blobs a frame: plain floats
    for (u, v), e, hid in zip(np.asarray(pixels_undistorted, np.float64).reshape(-1, 2).tolist(),
                              np.asarray(person_px, np.float64).tolist(),
                              np.asarray(hidden, bool).tolist(), strict=True):
        xu, xv, yu, yv = _jacobian_row(H, u, v)
        e = abs(e)
        su = noise_ratio * e
        su2 = su * su
        sv2 = (s_hidden if hid else s_seen) * e * e
        a = su2 * xu * xu + sv2 * xv * xv  # J diag(su², sv²) Jᵀ
        b = su2 * xu * yu + sv2 * xv * yv
        c = su2 * yu * yu + sv2 * yv * yv
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
            out.append((big + f2, 0.0, 0.0, big + f2))
            continue
        d = a - c
        top = 0.5 * (a + c) + math.sqrt(0.25 * (d * d) + b * b)
        k = min(1.0, big / max(top, 1e-300))
        out.append((k * a + f2, k * b, k * b, k * c + f2))
    return np.array(out, np.float64).reshape(-1, 2, 2)


def blob_covariance(foot: FootConfig, geometry: CameraGeometry, H: np.ndarray,
                    H_inv: np.ndarray, intrinsics: CameraIntrinsics | None, foot_px: np.ndarray,
                    ground: np.ndarray, hidden: np.ndarray,
                    undistorted: np.ndarray | None = None) -> np.ndarray:
    """(B, 2, 2) ground covariances of one frame's blobs (raw foot pixels ``foot_px``, their
    ground points, hidden flags) with the ``foot`` section's ratios and floor. The person's
    height is taken in undistorted pixels, those H maps (``undistorted``: ``foot_px``
    undistorted, when the caller has them)."""
    und = undistort_points(foot_px, intrinsics) if undistorted is None else undistorted
    e = person_pixel_height(geometry, H, None, und, ground, foot.person_height_m, H_inv)
    return ground_covariance(H, und, e, hidden, foot.noise_ratio, foot.hidden_noise_ratio,
                             foot.noise_floor_m)
