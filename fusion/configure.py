"""Site configuration -> the tracker (the boundary between pydantic and the core).

The coverage (p_D) map is built here from what the site file already holds: the map, and per
camera its image size, intrinsics and ground calibration (the same homography the edge fits,
edge.pipeline.EdgeParams). A cell is in a camera's view when its ground point, mapped through
H⁻¹ and the lens distortion, lands inside the raw image (and maps back to itself, so the far
side of a strongly distorted lens does not fold back in); the camera's centre (nadir and
height) comes from H and K (edge.foot.CameraGeometry). Without intrinsics a camera has a
footprint but no line-of-sight test.
"""

from __future__ import annotations

import numpy as np

from edge.calibration import distort_points, ground_to_image, undistort_points
from edge.foot import CameraGeometry
from edge.pipeline import EdgeParams
from fusion.coverage import CameraFootprint, CoverageMap
from fusion.tracker import Tracker, TrackerParams
from schemas.config import CameraConfig, SiteConfig
from scorer.grid import OccupancyGrid, load_map

COVERAGE_RESOLUTION_M = 0.1


def tracker_from_site(site: SiteConfig) -> Tracker:
    coverage = coverage_from_site(site) if site.fusion.coverage and site.cameras else None
    return Tracker(TrackerParams(**site.fusion.tracker_overrides()), coverage)


def coarse_occupancy(grid: OccupancyGrid, resolution: float) -> tuple[np.ndarray, float]:
    """The map on cells of about ``resolution`` (whole multiples of the map's): a coarse cell
    is occupied when any of its map cells is."""
    k = max(round(resolution / grid.resolution), 1)
    occ = np.asarray(grid.occupied, dtype=bool)
    rows, cols = -(-occ.shape[0] // k), -(-occ.shape[1] // k)
    pad = np.ones((rows * k, cols * k), dtype=bool)
    pad[: occ.shape[0], : occ.shape[1]] = occ
    return pad.reshape(rows, k, cols, k).any(axis=(1, 3)), grid.resolution * k


def camera_footprint(name: str, cam: CameraConfig, shape: tuple[int, int], resolution: float,
                     origin: tuple[float, float]) -> CameraFootprint:
    params = EdgeParams.from_mapping(cam.model_dump(mode="python"))
    H = params.homography
    if H is None:
        raise ValueError(f"camera {name}: no ground calibration (homography or ground_points)")
    rr, cc = np.mgrid[0: shape[0], 0: shape[1]]
    ground = np.column_stack([origin[0] + (cc.ravel() + 0.5) * resolution,
                              origin[1] + (rr.ravel() + 0.5) * resolution])
    Hinv = np.linalg.inv(H)
    w = ground @ Hinv[2, :2] + Hinv[2, 2]
    g0 = H @ np.array([*(np.asarray(cam.image_size, float) / 2), 1.0])
    front = np.sign(w) == np.sign(Hinv[2] @ (g0 / g0[2]))  # same side as the image centre
    und = ground_to_image(H, ground)
    ok = front & np.all(np.isfinite(und), axis=1)
    width, height = cam.image_size
    in_view = np.zeros(ground.shape[0], dtype=bool)
    nadir, cam_h = None, 0.0
    if params.intrinsics is not None:
        raw = np.full_like(und, np.nan)
        raw[ok] = distort_points(und[ok], params.intrinsics)
        back = np.full_like(und, np.nan)
        good = ok & np.all(np.isfinite(raw), axis=1)
        back[good] = undistort_points(raw[good], params.intrinsics)
        ok = good & (np.hypot(*(back - und).T) < 2.0)
        geo = CameraGeometry.from_homography(H, params.intrinsics.camera_matrix)
        nadir, cam_h = geo.nadir, geo.height
    else:
        raw = und
    in_view[ok] = ((raw[ok, 0] >= 0) & (raw[ok, 0] < width) & (raw[ok, 1] >= 0)
                   & (raw[ok, 1] < height))
    return CameraFootprint(name, in_view.reshape(shape), nadir, cam_h)


def coverage_from_site(site: SiteConfig) -> CoverageMap:
    grid = load_map(site.map.path)
    occ, res = coarse_occupancy(grid, max(COVERAGE_RESOLUTION_M, grid.resolution))
    cams = [camera_footprint(n, c, occ.shape, res, grid.origin) for n, c in site.cameras.items()]
    f = site.fusion
    return CoverageMap.build(occ, res, grid.origin, cams, f.occluder_height_m, f.detect_prob)
