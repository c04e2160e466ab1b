"""Pinhole cameras with OpenCV's standard lens distortion (k1, k2, p1, p2, k3).

World frame: x, y on the floor, z up, metres. Camera frame (OpenCV): x right, y down, z forward.
``project`` is the forward model (world -> raw, distorted pixel), identical to
cv2.projectPoints; ``pixel_rays`` is its inverse (raw pixel -> unit world ray), solved by Newton
iterations on the distortion polynomial.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Camera", "look_at"]


@dataclass(frozen=True)
class Camera:
    """name; K (3, 3); dist (5,) [k1, k2, p1, p2, k3]; R (3, 3) world->camera rotation;
    position (3,) camera centre in the world; image_size (width, height)."""

    name: str
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    position: np.ndarray
    image_size: tuple[int, int] = (640, 480)
    r_max: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, float))
        object.__setattr__(self, "dist", np.asarray(self.dist, float).reshape(5))
        object.__setattr__(self, "R", np.asarray(self.R, float))
        object.__setattr__(self, "position", np.asarray(self.position, float).reshape(3))
        object.__setattr__(self, "r_max", self._monotonic_radius())

    def resized(self, image_size: tuple[int, int]) -> Camera:
        """The same camera (pose, field of view, lens) with a sensor of ``image_size`` pixels:
        K's rows scaled by the width and height ratios (pixel centres kept at integers)."""
        w, h = image_size
        if w < 16 or h < 16:
            raise ValueError(f"image size must be at least 16x16, got {w}x{h}")
        sx, sy = w / self.image_size[0], h / self.image_size[1]
        K = self.K.copy()
        K[0, 0], K[0, 1], K[1, 1] = K[0, 0] * sx, K[0, 1] * sx, K[1, 1] * sy
        K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * sx - 0.5, (K[1, 2] + 0.5) * sy - 0.5
        return Camera(self.name, K, self.dist, self.R, self.position, (int(w), int(h)))

    @property
    def t(self) -> np.ndarray:
        return -self.R @ self.position

    @property
    def rvec(self) -> np.ndarray:
        import cv2

        return cv2.Rodrigues(self.R)[0].ravel()

    def _monotonic_radius(self) -> float:
        """Largest undistorted radius up to which the radial polynomial is increasing; points
        beyond it would fold back into the image, so they are treated as out of view."""
        k1, k2, _, _, k3 = self.dist
        r = np.linspace(0, 5, 5001)
        deriv = 1 + 3 * k1 * r**2 + 5 * k2 * r**4 + 7 * k3 * r**6
        bad = np.nonzero(deriv <= 0.05)[0]
        return float(r[bad[0] - 1]) if len(bad) else 5.0

    def to_camera(self, pts: np.ndarray) -> np.ndarray:
        return (np.asarray(pts, float) - self.position) @ self.R.T

    def distort(self, xn: np.ndarray) -> np.ndarray:
        """(N, 2) normalised undistorted -> normalised distorted coordinates."""
        k1, k2, p1, p2, k3 = self.dist
        x, y = xn[:, 0], xn[:, 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.stack([xd, yd], -1)

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> (N, 2) raw pixels, (N,) bool valid (in front of the camera
        and inside the lens's monotonic range; not clipped to the image)."""
        pc = self.to_camera(np.asarray(pts, float).reshape(-1, 3))
        z = pc[:, 2]
        valid = z > 1e-3
        zs = np.where(valid, z, 1.0)
        xn = pc[:, :2] / zs[:, None]
        valid &= np.hypot(xn[:, 0], xn[:, 1]) < self.r_max
        xd = self.distort(xn)
        uv = xd @ self.K[:2, :2].T + self.K[:2, 2]
        return uv, valid

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        w, h = self.image_size
        return (
            (uv[:, 0] >= margin) & (uv[:, 0] <= w - 1 - margin)
            & (uv[:, 1] >= margin) & (uv[:, 1] <= h - 1 - margin)
        )

    def undistort_normalised(self, uv: np.ndarray, iters: int = 20, tol: float = 1e-10
                             ) -> np.ndarray:
        """(N, 2) raw pixels -> (N, 2) normalised undistorted coordinates (Newton's method with
        the analytic Jacobian of the distortion; stops when every point has converged)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        kinv = np.linalg.inv(self.K)
        xd = uv @ kinv[:2, :2].T + kinv[:2, 2]
        k1, k2, p1, p2, k3 = self.dist
        x = xd[:, 0].copy()
        y = xd[:, 1].copy()
        for _ in range(iters):
            r2 = x * x + y * y
            L = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            M = 2 * k1 + r2 * (4 * k2 + 6 * k3 * r2)
            fx = x * L + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd[:, 0]
            fy = y * L + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - xd[:, 1]
            a = L + x * M * x + 2 * p1 * y + 6 * p2 * x
            b = x * M * y + 2 * p1 * x + 2 * p2 * y
            c = y * M * x + 2 * p2 * y + 2 * p1 * x
            d = L + y * M * y + 6 * p1 * y + 2 * p2 * x
            det = a * d - b * c
            det = np.where(np.abs(det) < 1e-12, 1e-12, det)
            dx = (d * fx - b * fy) / det
            dy = (-c * fx + a * fy) / det
            x -= dx
            y -= dy
            r = np.hypot(x, y)
            over = r > self.r_max
            if over.any():
                x[over] *= self.r_max / r[over]
                y[over] *= self.r_max / r[over]
            if max(np.abs(dx).max(), np.abs(dy).max()) < tol:
                break
        return np.stack([x, y], -1)

    def normalised_to_rays(self, xn: np.ndarray) -> np.ndarray:
        """(N, 2) normalised undistorted coordinates -> (N, 3) unit world rays."""
        d = np.concatenate([xn, np.ones((len(xn), 1))], 1) @ self.R
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixel_rays(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) raw pixels -> (N, 3) unit world ray directions."""
        return self.normalised_to_rays(self.undistort_normalised(uv))

    def ground_to_pixel(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xy = np.asarray(xy, float).reshape(-1, 2)
        return self.project(np.concatenate([xy, np.zeros((len(xy), 1))], 1))

    def intrinsics_yaml(self) -> dict:
        return {
            "camera_matrix": self.K.round(6).tolist(),
            "distortion": self.dist.round(8).tolist(),
            "model": "standard",
        }


def look_at(
    name: str,
    position: tuple[float, float, float],
    target: tuple[float, float, float],
    *,
    f: float,
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0),
    image_size: tuple[int, int] = (640, 480),
) -> Camera:
    """A camera at ``position`` looking at ``target`` with no roll (image x stays horizontal)."""
    c = np.asarray(position, float)
    fwd = np.asarray(target, float) - c
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-6:
        right = np.array([0.0, -1.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])
    w, h = image_size
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    return Camera(name, K, np.asarray(dist, float), R, c, image_size)
