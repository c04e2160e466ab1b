"""Obstacles as 3-D boxes (a rotated rectangle on the floor extruded to a height).

A box is rasterised into an OccupancyGrid for the map and ray-cast for the renderer, so the
map the scorer reads and the pictures the cameras take come from one description.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from darkpath.scorer.grid import OccupancyGrid

__all__ = ["Box", "boxes_to_grid", "ray_boxes"]


@dataclass(frozen=True)
class Box:
    """A box standing on the floor.

    center: (x, y) of the footprint centre in metres; size: (length along the box's own x,
    width along its own y); yaw: rotation of the box's x axis from the world x axis (rad);
    height: metres; color: BGR 0-255; kind: 'obstacle' (in the map) or 'wall' (in the map,
    drawn in wall colour) or 'scenery' (drawn, outside the map).
    """

    center: tuple[float, float]
    size: tuple[float, float]
    height: float
    yaw: float = 0.0
    color: tuple[int, int, int] = (128, 128, 128)
    kind: str = "obstacle"

    def __post_init__(self) -> None:
        if min(self.size) <= 0 or self.height <= 0:
            raise ValueError(f"box size and height must be > 0, got {self.size}, {self.height}")
        if self.kind not in ("obstacle", "wall", "scenery"):
            raise ValueError(f"box kind must be obstacle|wall|scenery, got {self.kind!r}")

    def polygon(self) -> np.ndarray:
        """(4, 2) footprint corners in world metres, counter-clockwise."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)


def boxes_to_grid(
    boxes: list[Box], extent: tuple[float, float, float, float], resolution: float
) -> OccupancyGrid:
    """Rasterise the footprints of every non-scenery box; cells touched by a footprint are
    occupied (cv2.fillPoly on sub-cell coordinates, then any overlap counts)."""
    x0, x1, y0, y1 = extent
    cols = round((x1 - x0) / resolution)
    rows = round((y1 - y0) / resolution)
    if rows <= 0 or cols <= 0:
        raise ValueError(f"empty map extent {extent}")
    shift = 3  # fixed-point bits for sub-cell precision
    occ = np.zeros((rows, cols), np.uint8)
    for box in boxes:
        if box.kind == "scenery":
            continue
        poly = box.polygon()
        cells = np.stack([(poly[:, 0] - x0) / resolution, (poly[:, 1] - y0) / resolution], -1)
        pts = np.round((cells - 0.5) * (1 << shift)).astype(np.int32)
        cv2.fillPoly(occ, [pts], 1, lineType=cv2.LINE_8, shift=shift)
    return OccupancyGrid(occ.astype(bool), resolution, (x0, y0))


def ray_boxes(
    origin: np.ndarray, dirs: np.ndarray, boxes: list[Box]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of rays from one origin against boxes (slab test in each box's frame).

    origin: (3,); dirs: (N, 3) unit vectors. Returns t (N,) distance (inf where no box is hit),
    index (N,) of the box hit (-1 where none) and face (N,) 0..4 = -x, +x, -y, +y, top.
    """
    n = len(dirs)
    best_t = np.full(n, np.inf)
    best_i = np.full(n, -1, np.int32)
    best_f = np.full(n, -1, np.int8)
    for i, box in enumerate(boxes):
        c, s = np.cos(box.yaw), np.sin(box.yaw)
        ox, oy = origin[0] - box.center[0], origin[1] - box.center[1]
        lo = np.array([-box.size[0] / 2, -box.size[1] / 2, 0.0])
        hi = np.array([box.size[0] / 2, box.size[1] / 2, box.height])
        o = np.array([c * ox + s * oy, -s * ox + c * oy, origin[2]])
        d = np.stack([c * dirs[:, 0] + s * dirs[:, 1], -s * dirs[:, 0] + c * dirs[:, 1], dirs[:, 2]], -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1 = (lo - o) * inv
            t2 = (hi - o) * inv
        tmin = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf)
        tmax = np.nan_to_num(np.maximum(t1, t2), nan=np.inf)
        t_enter = tmin.max(axis=1)
        t_exit = tmax.min(axis=1)
        hit = (t_enter <= t_exit) & (t_enter > 1e-6) & (t_enter < best_t)
        if not hit.any():
            continue
        axis = tmin.argmax(axis=1)
        # which of the two faces of that axis: the ray enters the low face when moving +
        sign = np.take_along_axis(d, axis[:, None], 1)[:, 0] > 0
        face = np.where(axis == 2, 4, axis * 2 + (~sign).astype(int))
        best_t[hit] = t_enter[hit]
        best_i[hit] = i
        best_f[hit] = face[hit]
    return best_t, best_i, best_f
