"""Feet hidden behind furniture: which blobs stand behind an obstacle, and where they can stand.

A camera that sees a person's upper body over a box sees no feet: the blob's lower edge is the
box's top edge, and the ground ray through it (edge/foot.py) lands beyond the box — beyond the
person too, by up to the box height's share of the range (r · h_o / h_cam). Two cameras then
disagree by a metre and a filter fed by both sits between them.

The site map and the camera's calibration say which floor a camera cannot see: the map's
occupied cells, extruded to one ``height_m`` (the map has no heights; one stands for the site's
boxes, desks and shelves: it must reach the tallest of them; an over-estimate only flags more
blobs, an under-estimate misses the tall ones), seen from the camera centre (nadir and height
from H and K, edge.foot.CameraGeometry). A ground point is hidden when the line of sight to it
passes over an occupied cell lower than ``height_m`` (its own cell included). A blob whose
near edge has hidden floor just in front of it (edge.foot.HIDDEN_PROBE_M) rests on an
obstacle's image: its **foot is hidden**; so is a blob cut by the image's bottom border.

Where a hidden foot can be: on the blob's ground ray from the nadir, at most at the near edge
the ray gives (``r_near``) and no nearer than the far side of the obstacle — the stretch of
free floor this camera cannot see, ending at ``r_near`` (or, when ``r_near`` lies inside another
obstacle, at that obstacle's near side). ``hidden_span`` returns that stretch;
the locator puts the footprint centre ``hidden_fraction`` of the way along it (default half:
the least worst guess without a height prior, which crouching people defeat) and flags the
blob, so the fusion takes it as presence rather than as a position. On rendered arena runs
half way tracked better than the ray's end or right behind the obstacle.

Pure: arrays in, arrays out; the map is given as an occupancy array (configure shells load it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class OccluderError(ValueError):
    """Bad occluder parameters or map."""


@dataclass(frozen=True)
class Occluders:
    """The site's obstacles as a camera's line of sight meets them.

    ``occupied`` (rows, cols) bool with row 0 at the lowest y (scorer.grid.OccupancyGrid);
    cell (r, c) spans x in origin_x + [c, c+1)·resolution, y likewise.
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float]
    height_m: float = 1.0
    _ringed_flat: np.ndarray = field(init=False, repr=False, compare=False)
    _origin_xy: np.ndarray = field(init=False, repr=False, compare=False)
    _last_cr: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise OccluderError(f"occupied must be a non-empty 2-D grid, got shape {occ.shape}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise OccluderError(f"resolution must be > 0 m, got {self.resolution}")
        if not (np.isfinite(self.height_m) and self.height_m > 0):
            raise OccluderError(f"occluder height_m must be > 0 m, got {self.height_m}")
        object.__setattr__(self, "occupied", occ)
        # the map with a ring of free cells: a point outside it is looked up in the ring
        object.__setattr__(self, "_ringed_flat", np.pad(occ, 1).ravel())
        object.__setattr__(self, "_origin_xy", np.array(self.origin, np.float64))
        object.__setattr__(self, "_last_cr", np.array(occ.shape[::-1], np.int64))

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        """The cells of ground points (..., 2), both coordinates at once."""
        cr = np.floor((xy - self._origin_xy) / self.resolution).astype(np.int64)
        # the ring's index for points outside (np.clip is slower on small arrays)
        cr = np.minimum(np.maximum(cr, -1), self._last_cr)
        return self._ringed_flat[(cr[..., 1] + 1) * (self.occupied.shape[1] + 2) + cr[..., 0] + 1]

    def occupied_at(self, xy: np.ndarray) -> np.ndarray:
        """(...) bool: ground points (..., 2) inside an occupied cell (outside the map: False)."""
        xy = np.asarray(xy, dtype=np.float64)
        return self._cells(xy)

    def sight_blocked(self, xy: np.ndarray, nadir: np.ndarray, cam_height: float,
                      max_steps: int = 2048) -> np.ndarray:
        """(n,) bool: does the line of sight from the camera (above ``nadir`` at ``cam_height``)
        to ground points ``xy`` (n, 2) pass over an occupied cell below ``height_m``?

        The ray is below the occluders' tops for the last h_o / h_cam of its horizontal run;
        that part is sampled at half a cell, end point included (a ground point inside a box
        is looked at through the box).
        """
        return self._sight(xy, nadir, cam_height, max_steps, False)

    def unseen(self, xy: np.ndarray, nadir: np.ndarray, cam_height: float,
               max_steps: int = 2048) -> np.ndarray:
        """(n,) bool: ground points ``xy`` (n, 2) in an occupied cell or whose line of sight is
        blocked (``occupied_at`` | ``sight_blocked``, their cells looked up at once)."""
        return self._sight(xy, nadir, cam_height, max_steps, True)

    def _sight(self, xy: np.ndarray, nadir: np.ndarray, cam_height: float, max_steps: int,
               own_cell: bool) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if xy.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        if not cam_height > 0:
            raise OccluderError(f"camera height must be > 0 m, got {cam_height}")
        nadir = np.asarray(nadir, dtype=np.float64).reshape(1, 2)
        d = xy - nadir
        s0 = max(1.0 - self.height_m / cam_height, 0.0)
        run = float(np.hypot(d[:, 0], d[:, 1]).max()) * (1.0 - s0)
        n = int(min(max(np.ceil(run / (0.5 * self.resolution)), 1), max_steps))
        s = s0 + (1.0 - s0) * np.arange(1, n + 1) / n  # (n,), ends at the ground point
        q = np.empty((xy.shape[0], n + own_cell, 2))
        np.multiply(s[None, :, None], d[:, None, :], out=q[:, :n])
        q[:, :n] += nadir[0]
        if own_cell:
            q[:, n] = xy
        # (n,): numpy types any() as maybe a scalar
        return np.asarray(self._cells(q).any(axis=1))

    def hidden_span(self, nadir: np.ndarray, unit: np.ndarray, r_near: np.ndarray,
                    cam_height: float) -> tuple[np.ndarray, np.ndarray]:
        """(start, end), each (n,): the ranges on each ground ray ``nadir + r · unit`` (unit
        (n, 2)) between which lies the free floor the camera cannot see, ending at ``r_near``.
        A near edge inside an obstacle (a ray over one obstacle's top that lands on another) is
        first moved toward the camera past it (``end``); the stretch then runs toward the
        camera to the first ground point that is occupied or seen (``start``); it is at most
        end · h_o / h_cam long (the shadow of an obstacle that high)."""
        unit = np.asarray(unit, dtype=np.float64).reshape(-1, 2)
        r_near = np.asarray(r_near, dtype=np.float64).reshape(-1)
        n = r_near.shape[0]
        if n == 0:
            return np.zeros(0), np.zeros(0)
        nadir = np.asarray(nadir, dtype=np.float64).reshape(2)
        step = 0.5 * self.resolution
        k0 = int(min(np.ceil(r_near.max() / step), 4096)) + 1
        r0 = r_near[:, None] - np.arange(k0) * step  # (n, k0), from r_near toward the camera
        inside = self.occupied_at(nadir + r0[..., None] * unit[:, None, :]) & (r0 > 0)
        lead = np.where(inside.all(axis=1), k0, np.argmin(inside, axis=1))
        end = np.maximum(r_near - lead * step, 0.0)
        longest = end * min(self.height_m / cam_height, 1.0)
        k = int(min(np.ceil(longest.max() / step), 2048)) + 1
        back = np.arange(1, k + 1) * step  # (k,) distance nearer than end
        r = end[:, None] - back[None, :]  # (n, k)
        pts = nadir + r[..., None] * unit[:, None, :]
        free_hidden = ~self.occupied_at(pts)
        blocked = self.sight_blocked(pts.reshape(-1, 2), nadir, cam_height).reshape(n, k)
        free_hidden &= blocked & (r > 0)
        # the first sample (toward the camera) that is occupied or seen ends the stretch
        stop = np.where(free_hidden.all(axis=1), k, np.argmin(free_hidden, axis=1))
        start = end - np.minimum(stop * step, longest)
        return np.maximum(start, 0.0), end

__all__ = ["OccluderError", "Occluders"]
