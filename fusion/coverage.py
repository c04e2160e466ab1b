"""Where a person can be detected: a detection-probability (p_D) map on the ground plane.

The paper deletes a filter whose cumulative weight was below the threshold in a majority of
the last τ frames. Behind a box no camera sees, that rule deletes a person who is merely
hidden, and re-births him with a new id when he steps out. A missed detection is evidence
against a track only where a detection was expected, so the tracker asks this map:

- ``p_detect(xy)``: p_D at ground points. A free cell is *covered* when at least one camera
  has its foot point inside the image and an unobstructed line of sight to it; covered cells
  have ``detect_prob`` (the detector's own miss rate stays in), uncovered free cells 0.
  Occupied cells (nobody stands inside a box) and points outside the map (a person who left
  the site is not hidden) have ``detect_prob`` too, so "no detection" is evidence there.
- Line of sight (``hidden_from``): the segment from the camera centre (its nadir and height,
  from the calibration) down to the ground point, sampled at half a cell; it is blocked where
  it passes over an occupied cell lower than ``occluder_height_m``. The map has no heights, so
  one height stands for the site's furniture (boxes, desks, shelves); walls near the target
  block, and walls near the camera (under a high ray) do not.

Pure: arrays in, arrays out. The camera geometry (which cells each camera's image contains,
where the camera is) is computed by the configuration shell (fusion/configure.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fusion.errors import FusionInputError


@dataclass(frozen=True)
class CameraFootprint:
    """One camera as the coverage map needs it, on the coverage grid."""

    name: str
    in_view: np.ndarray  # (rows, cols) bool: the cell centre's foot pixel is inside the image
    nadir: np.ndarray | None  # (2,) ground point under the camera, metres; None: no line of sight
    height: float  # camera centre above the ground, metres


def hidden_from(
    occupied: np.ndarray, resolution: float, origin: tuple[float, float], nadir: np.ndarray,
    height: float, occluder_height_m: float, chunk: int = 4096,
) -> np.ndarray:
    """(rows, cols) bool: cells whose ground point the camera at ``nadir``/``height`` cannot see
    because the ray passes over an occupied cell lower than ``occluder_height_m``."""
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise FusionInputError(f"occupied must be a 2-D grid, got shape {occ.shape}")
    if not (resolution > 0 and height > 0 and occluder_height_m >= 0):
        raise FusionInputError("resolution, height must be > 0 and occluder_height_m >= 0")
    rows, cols = occ.shape
    ox, oy = float(origin[0]), float(origin[1])
    rr, cc = np.mgrid[0:rows, 0:cols]
    pts = np.column_stack([ox + (cc.ravel() + 0.5) * resolution,
                           oy + (rr.ravel() + 0.5) * resolution])
    nadir = np.asarray(nadir, dtype=np.float64).reshape(2)
    out = np.zeros(pts.shape[0], dtype=bool)
    dist = np.hypot(*(pts - nadir).T)
    n_steps = max(int(np.ceil(dist.max(initial=0.0) / (0.5 * resolution))), 1)
    s = (np.arange(n_steps) + 0.5) / n_steps  # fraction of the way from the nadir to the cell
    # the ray only matters where it is lower than the occluders: s > 1 - h_o / h
    s = s[s > 1.0 - occluder_height_m / height]
    if s.size == 0:
        return out.reshape(rows, cols)
    for a in range(0, pts.shape[0], chunk):
        p = pts[a:a + chunk]
        q = nadir[None, None, :] + s[None, :, None] * (p[:, None, :] - nadir[None, None, :])
        c = np.floor((q[..., 0] - ox) / resolution).astype(np.int64)
        r = np.floor((q[..., 1] - oy) / resolution).astype(np.int64)
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        # the cell the target stands in does not hide its own ground point
        own = (r == (np.floor((p[:, 1] - oy) / resolution).astype(np.int64))[:, None]) & (
            c == (np.floor((p[:, 0] - ox) / resolution).astype(np.int64))[:, None])
        hit = np.zeros(r.shape, dtype=bool)
        hit[inside] = occ[r[inside], c[inside]]
        out[a:a + chunk] = np.any(hit & ~own, axis=1)
    return out.reshape(rows, cols)


@dataclass
class CoverageMap:
    """p_D on a grid (row 0 at the lowest y, as scorer.grid.OccupancyGrid)."""

    p_d: np.ndarray  # (rows, cols) float in [0, 1]
    resolution: float
    origin: tuple[float, float]
    covered_by: np.ndarray  # (n_cameras, rows, cols) bool: the camera sees the cell's floor
    cameras: tuple[str, ...]

    def __post_init__(self) -> None:
        self.p_d = np.asarray(self.p_d, dtype=np.float32)
        if self.p_d.ndim != 2 or not np.all((self.p_d >= 0) & (self.p_d <= 1)):
            raise FusionInputError("p_d must be a 2-D grid of probabilities in [0, 1]")
        if not self.resolution > 0:
            raise FusionInputError(f"resolution must be > 0, got {self.resolution}")
        self._outside = float(self.p_d.max(initial=1.0))

    @classmethod
    def build(
        cls, occupied: np.ndarray, resolution: float, origin: tuple[float, float],
        cameras: list[CameraFootprint], occluder_height_m: float = 1.0,
        detect_prob: float = 0.9, margin_cells: int = 1,
    ) -> CoverageMap:
        """From the site's occupancy (on the coverage grid) and its cameras. ``margin_cells``
        shrinks the covered area by that many cells (a person at the edge of a camera's view
        or right behind a box is often half detected)."""
        occ = np.asarray(occupied, dtype=bool)
        if not 0 < detect_prob <= 1:
            raise FusionInputError(f"detect_prob must be in (0, 1], got {detect_prob}")
        per_cam = []
        for cam in cameras:
            if cam.in_view.shape != occ.shape:
                raise FusionInputError(
                    f"camera {cam.name}: in_view {cam.in_view.shape} does not match the grid "
                    f"{occ.shape}")
            seen = np.asarray(cam.in_view, dtype=bool) & ~occ
            if cam.nadir is not None:
                seen &= ~hidden_from(occ, resolution, origin, cam.nadir, cam.height,
                                     occluder_height_m)
            per_cam.append(seen)
        covered_by = (np.stack(per_cam) if per_cam
                      else np.zeros((0, *occ.shape), dtype=bool))
        covered = _erode(covered_by.any(axis=0), margin_cells) | occ
        p_d = np.where(covered, detect_prob, 0.0)
        return cls(p_d, float(resolution), (float(origin[0]), float(origin[1])), covered_by,
                   tuple(c.name for c in cameras))

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        r = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        rows, cols = self.p_d.shape
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        return np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1), inside

    def p_detect(self, xy: np.ndarray) -> np.ndarray:
        """p_D at ground points (..., 2) -> (...) float32."""
        xy = np.asarray(xy)
        r, c, inside = self._cells(xy)
        return np.where(inside, self.p_d[r, c], np.float32(self._outside))

    def seen_by(self, camera: str, xy: np.ndarray) -> np.ndarray:
        """(...) bool: does ``camera`` see the floor at ground points (..., 2)? True for a
        camera the map does not know and for points outside the map."""
        xy = np.asarray(xy)
        if camera not in self.cameras:
            return np.ones(xy.shape[:-1], dtype=bool)
        r, c, inside = self._cells(xy)
        return ~inside | self.covered_by[self.cameras.index(camera)][r, c]

    def covered_fraction(self) -> float:
        """Share of the map's cells where a person would be detected."""
        return float(np.mean(self.p_d > 0))


def _erode(mask: np.ndarray, n: int) -> np.ndarray:
    """Binary erosion by a (2n+1)² square; cells beyond the grid count as inside."""
    out = mask.copy()
    for _ in range(max(int(n), 0)):
        p = np.pad(out, 1, mode="edge")
        acc = p[1:-1, 1:-1].copy()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                acc &= p[1 + dr: p.shape[0] - 1 + dr, 1 + dc: p.shape[1] - 1 + dc]
        out = acc
    return out


__all__ = ["CameraFootprint", "CoverageMap", "hidden_from"]
