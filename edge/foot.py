"""The ground point of a blob: the centre of a person's footprint, not the near edge of the box.

The paper (section 2–3) takes the bottom centre of the tight box as the foot point and maps it
through H (eq. 3). Seen by a camera above and in front, the bottom of a silhouette is the point
of the footprint *nearest the camera*, and the box's mid-column moves with an arm swung out or
a shadow fringe on one side. Both are measurable biases (on rendered arena video: 0.19–0.22 m
toward the camera, lateral ±15 px), so the foot point is found from the camera geometry:

- **azimuth** from the blob's centroid. A standing or walking person is vertical; the image of
  the vertical through the person's ground point P passes through the silhouette's centroid c
  and the vertical vanishing point, so H(c) lies on the ground ray from the camera's nadir N
  through P. An arm, a leg in stride or a shadow fringe moves the centroid by its share of the
  area, not the box edge by its full reach.
- **range** from the silhouette's lower envelope (the lowest foreground pixel of each column):
  on the ground the envelope point nearest to N is the near edge of the footprint (every body
  point above the floor maps beyond its own foot).
- **footprint half-depth**: the ground point is moved away from the camera by ``half_depth_m``.
  The near edge is the leading foot: standing, ~0.15 m in front of the centre (half a foot
  length, or the near foot's outer edge side-on); walking, the feet are up to ±0.35 m apart
  along the heading, ~0.25 m on average seen from a random direction. Default 0.18 m; on
  rendered arena video the hit rate (within 0.25 m) is flat from 0.15 to 0.24 m.
- **legs lost as shadow**: eq. 2 cannot tell grey trousers on a lighter floor (ratio 0.8–1.0)
  from a shadow, so a blob can end at the hips. A floor shadow from overhead light lies under
  the feet and reaches at most ~0.3 m beyond them; if the foreground *before* shadow removal
  continues below the blob and its near edge is more than ``shadow_reach_m`` (0.5 m) nearer
  the camera than the blob's, the removed part held the legs and its near edge is used.
  (Long low-sun shadows would defeat this; 0 disables it.)

P = N + (r_near + half_depth) · (H(c) − N)/|H(c) − N|.

N and the vanishing point come from H and K (H⁻¹ = λ K [r₁ r₂ t], r₃ = r₁ × r₂, camera centre
C = −Rᵀt, N = (C_x, C_y)), so they need the intrinsics. Without them the image column through
the centroid stands for the vertical, the foot pixel is that column at the box bottom, and
"away from the camera" is the ground direction of image-up at the foot pixel.
``axis="box"`` keeps the paper's bottom centre (with the same half-depth shift).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
import numpy.typing as npt

from darkpath.edge.calibration import (
    CameraIntrinsics,
    PixelEdgeUndistortion,
    distort_points,
    image_to_ground,
    undistort_points,
)
from darkpath.edge.occluders import Occluders
from darkpath.schemas.config import FootConfig

_K3 = np.ones((3, 3), np.uint8)


@dataclass(frozen=True)
class CameraGeometry:
    """The camera's nadir on the ground (metres) and vertical vanishing point (undistorted px,
    homogeneous), from H and K."""

    nadir: np.ndarray  # (2,)
    vertical_vp: np.ndarray  # (3,)
    height: float  # camera centre above the ground plane, metres (sign-free)
    scale: float = 1.0  # λ: a point h above ground g images at λ H⁻¹ g + h · vertical_vp

    @classmethod
    def from_homography(cls, H: np.ndarray, K: np.ndarray) -> CameraGeometry:
        M = np.linalg.inv(K) @ np.linalg.inv(H)
        lam = 2.0 / (np.linalg.norm(M[:, 0]) + np.linalg.norm(M[:, 1]))
        # a ground point seen at the principal point must lie in front of the camera
        g = H @ np.array([K[0, 2], K[1, 2], 1.0])
        if (M @ (g / g[2]))[2] * lam < 0:
            lam = -lam
        r1, r2, t = lam * M[:, 0], lam * M[:, 1], lam * M[:, 2]
        u, _, vt = np.linalg.svd(np.stack([r1, r2, np.cross(r1, r2)], axis=1))
        R = u @ vt  # nearest rotation (H from marked points is only nearly metric)
        C = -R.T @ t
        return cls(nadir=C[:2].copy(), vertical_vp=K @ R[:, 2], height=float(abs(C[2])),
                   scale=float(lam))


class _RowPlane:
    """A uint16 plane whose row r holds r + 1, grown to the largest mask seen: its top-left
    corner, kept where a mask is on, has each column's lowest on row + 1 as its maximum."""

    plane = np.zeros((0, 0), np.uint16)

    @classmethod
    def lowest(cls, mask: np.ndarray) -> np.ndarray:
        """(w,) uint16: per column of a uint8 mask (h, w), 1 + the row of its lowest nonzero
        pixel, 0 where the column is empty (h < 65535)."""
        h, w = mask.shape
        if cls.plane.shape[0] < h or cls.plane.shape[1] < w:
            rows, cols = max(h, cls.plane.shape[0]), max(w, cls.plane.shape[1])
            cls.plane = np.repeat(np.arange(1, rows + 1, dtype=np.uint16)[:, None], cols, axis=1)
        rp = cls.plane[:h, :w]
        return cv2.reduce(cv2.bitwise_and(rp, rp, mask=mask), 0, cv2.REDUCE_MAX)[0]


def blob_shapes(bbox: np.ndarray, masks: list[np.ndarray]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centroids (B, 2) and lower envelopes: the lowest foreground pixel of each occupied column
    as columns (P,) and rows (P,) int64, each blob's first point index and point count (B,), in
    one pass over the masks (raw pixel coordinates)."""
    B = len(masks)
    cen = np.empty((B, 2))
    starts = np.empty(B, np.int64)
    counts = np.empty(B, np.int64)
    cols_out, rows_out, n = [], [], 0
    for i, (m, (x0, y0)) in enumerate(zip(masks, np.asarray(bbox, np.int64)[:, :2].tolist(),
                                                   strict=True)):
        h, w = m.shape
        on = m > 0
        # per column and per row counts (cv2 sums 0/1 bytes much faster than numpy sums bools)
        cols = cv2.reduce(on.view(np.uint8), 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[0]
        rows = cv2.reduce(on.view(np.uint8), 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0]
        tot = float(cv2.countNonZero(m))
        cen[i, 0] = float(x0) + float(cols @ np.arange(w)) / tot
        cen[i, 1] = float(y0) + float(rows @ np.arange(h)) / tot
        occ = np.flatnonzero(cols)
        starts[i] = n
        counts[i] = occ.size
        n += occ.size
        cols_out.append(occ + x0)
        rows_out.append((h - 1 + y0) - on[::-1].argmax(axis=0)[occ])
    if not cols_out:
        return cen, np.zeros(0, np.int64), np.zeros(0, np.int64), starts, counts
    return cen, np.concatenate(cols_out), np.concatenate(rows_out), starts, counts


def shadow_extensions(bbox: np.ndarray, masks: list[np.ndarray], raw_fg: np.ndarray,
                      reach: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray]:
    """Lower envelopes of each blob's raw-foreground region (before shadow removal).

    Per blob, in a window of the box widened by a quarter of its width each side and extended
    below it by ``reach`` box heights (legs are about as long as the body above them), the raw
    foreground is closed (3×3) and the connected parts touching the blob's own pixels are
    kept; returns the lowest pixel of each of their occupied columns as columns (P,) and rows
    (P,) int64, the blobs that have such points (b,) and the first point index of each (b,).
    """
    Hh, Ww = raw_fg.shape
    cols_out, rows_out, blobs, starts, n = [], [], [], [], 0
    for i, (x0, y0, x1, y1) in enumerate(np.asarray(bbox, np.int64).tolist()):
        # nothing continues below the blob: no raw foreground just under its bottom row
        if y1 + 2 >= Hh or cv2.countNonZero(raw_fg[y1:y1 + 2, x0:x1]) < 2:
            continue
        pad = max(2, (x1 - x0) // 4)
        wx0, wx1 = max(x0 - pad, 0), min(x1 + pad, Ww)
        wy0 = max(y1 - 2, y0)
        wy1 = min(y1 + int(reach * (y1 - y0)) + 1, Hh)
        # closed and labelled only around the window's foreground: the 3 × 3 closing reaches
        # one pixel beyond it, so 2 pixels around give what the whole window gives
        fx, fy, fw, fh = cv2.boundingRect(raw_fg[wy0:wy1, wx0:wx1])
        cx0, cy0 = max(wx0 + fx - 2, wx0), max(wy0 + fy - 2, wy0)
        cx1, cy1 = min(wx0 + fx + fw + 2, wx1), min(wy0 + fy + fh + 2, wy1)
        win = cv2.morphologyEx(raw_fg[cy0:cy1, cx0:cx1], cv2.MORPH_CLOSE, _K3)
        k, labels = cv2.connectedComponents(win, connectivity=8, ltype=cv2.CV_16U)
        lab = cast("npt.NDArray[np.uint16]", labels)
        # the parts touching the blob's bottom rows (where it was cut from its legs)
        ry0, ry1, rx0, rx1 = max(wy0, cy0), min(y1, cy1), max(x0, cx0), min(x1, cx1)
        if ry1 <= ry0 or rx1 <= rx0:
            continue
        m = masks[i][ry0 - y0:ry1 - y0, rx0 - x0:rx1 - x0] > 0
        keep = np.zeros(max(k, 256), np.uint8)
        keep[lab[ry0 - cy0:ry1 - cy0, rx0 - cx0:rx1 - cx0][m]] = 255
        keep[0] = 0
        kept = keep[:k].nonzero()[0]
        if kept.size == 0:
            continue
        if kept.size == k - 1:  # every part touches the blob: they are the foreground
            on = win
        elif kept.size == 1:
            on = cv2.compare(lab, int(kept[0]), cv2.CMP_EQ)  # type: ignore[call-overload]
        else:
            on = cv2.LUT(lab.astype(np.uint8), keep[:256]) if k <= 256 else keep[lab]
        low = _RowPlane.lowest(on)  # the lowest kept pixel of each column + 1 (0: empty)
        occ = np.flatnonzero(low)
        blobs.append(i)
        starts.append(n)
        n += occ.size
        cols_out.append(occ + cx0)
        rows_out.append(low[occ].astype(np.int64) + (cy0 - 1))
    if not cols_out:
        none = np.zeros(0, np.int64)
        return none, none, none, none
    return (np.concatenate(cols_out), np.concatenate(rows_out), np.asarray(blobs, np.int64),
            np.asarray(starts, np.int64))


def box_bottom_centres(bbox: np.ndarray) -> np.ndarray:
    """Bottom centre of each box (B, 2) float64, in continuous pixel coordinates."""
    b = np.asarray(bbox, dtype=np.float64).reshape(-1, 4).tolist()
    return np.array([((x0 + x1 - 1.0) * 0.5, y1 - 0.5) for x0, _, x1, y1 in b],
                    np.float64).reshape(-1, 2)


@dataclass(frozen=True)
class FootResult:
    """Per blob: the foot pixel, the ground point and whether the foot is hidden."""

    foot_px: np.ndarray  # (B, 2) raw pixels
    ground: np.ndarray  # (B, 2) metres, NaN without H
    hidden: np.ndarray  # (B,) bool: behind an obstacle or cut by the image's bottom border


# how far nearer than a blob's near edge the floor is tested for being seen (metres)
HIDDEN_PROBE_M = (0.05, 0.15)


class FootLocator:
    """Blobs (boxes and masks) → foot pixels (raw) and ground points (footprint centres).

    With ``occluders`` (the site's obstacles, edge/occluders.py) and a known camera pose, a
    blob whose near edge rests on an obstacle — the floor just nearer than it is hidden from
    this camera — is flagged ``hidden`` and its ground point is moved to the middle of the
    hidden floor on its ray (see edge/occluders.py).
    """

    def __init__(self, params: FootConfig | None, H: np.ndarray | None,
                 intrinsics: CameraIntrinsics | None, occluders: Occluders | None = None) -> None:
        self.params = params or FootConfig()
        self.H = H
        self.intrinsics = intrinsics
        self.occluders = occluders
        self.geometry: CameraGeometry | None = None
        self._Hinv: np.ndarray | None = None
        self._edges: PixelEdgeUndistortion | None = None
        if H is not None:
            self._Hinv = np.linalg.inv(H)
            if intrinsics is not None:
                self.geometry = CameraGeometry.from_homography(H, intrinsics.camera_matrix)

    def _ground(self, raw: np.ndarray) -> np.ndarray:
        assert self.H is not None  # callers check
        return image_to_ground(self.H, undistort_points(raw, self.intrinsics))

    def prepare(self, shape: tuple[int, int]) -> None:
        """Make the lower edges' undistortion table for images of ``shape`` (rows, cols) now,
        not at the first blob located (where it would delay that frame)."""
        if self.geometry is None or self.intrinsics is None or self.params.axis == "box":
            return  # no lower envelopes are located
        if self._edges is None or self._edges.shape != shape:
            self._edges = PixelEdgeUndistortion(self.intrinsics, shape)

    def _ground_with_edges(self, raw: np.ndarray, cols: np.ndarray, rows: np.ndarray,
                           shape: tuple[int, int] | None) -> np.ndarray:
        """``_ground`` of ``raw`` (N, 2) then of the lower edge centres (raw (col, row + ½), as
        lower envelopes are) of pixels ``cols``, ``rows`` (P,), in one batch; the edges'
        undistortion looked up in a table made for an image of ``shape`` once it is known."""
        assert self.H is not None  # callers check
        if shape is not None:
            self.prepare(shape)
        if self._edges is None:
            edges = np.stack([cols.astype(np.float64), rows + 0.5], axis=1)
            return self._ground(np.concatenate([raw, edges]))
        return image_to_ground(self.H, np.concatenate([undistort_points(raw, self.intrinsics),
                                                       self._edges.lookup(cols, rows)]))

    def locate(self, bbox: np.ndarray, masks: list[np.ndarray],
               raw_fg: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(foot_px (B, 2) raw pixels, ground_xy (B, 2) metres; NaN without H).

        ``raw_fg``: the foreground before shadow removal (uint8), for legs lost as shadow.
        """
        r = self.locate_all(bbox, masks, raw_fg)
        return r.foot_px, r.ground

    def locate_all(self, bbox: np.ndarray, masks: list[np.ndarray],
                   raw_fg: np.ndarray | None = None,
                   image_height: int | None = None) -> FootResult:
        """``locate`` plus the hidden-foot flag; ``image_height`` (pixels) flags blobs cut by
        the image's bottom border (their feet are below the frame)."""
        B = len(masks)
        p = self.params
        bb = np.asarray(bbox, np.float64).reshape(-1, 4)
        cut = (bb[:, 3] >= image_height) if image_height is not None else np.zeros(B, bool)
        if p.axis == "box" or B == 0:
            foot = box_bottom_centres(bbox)
            if self.H is None or B == 0:
                return FootResult(foot, np.full((B, 2), np.nan), cut)
            return FootResult(foot, self._shift_image_up(foot), cut)
        cen, env_cols, env_rows, starts, counts = blob_shapes(bbox, masks)
        if self.H is None or self.geometry is None:
            foot = np.stack([cen[:, 0], bb[:, 3] - 0.5], axis=1)
            if self.H is None:
                return FootResult(foot, np.full((B, 2), np.nan), cut)
            return FootResult(foot, self._shift_image_up(foot), cut)
        foot, ground, hidden = self._radial(cen, env_cols, env_rows, starts, counts, bbox,
                                            masks, raw_fg)
        return FootResult(foot, ground, hidden | cut)

    def image_at(self, ground: np.ndarray, height_m: float) -> np.ndarray:
        """(..., 2) raw pixels of the points ``height_m`` above ground points (..., 2)."""
        geo = self.geometry
        assert geo is not None and self._Hinv is not None
        g = np.ones((*ground.shape[:-1], 3))
        g[..., :2] = ground
        x = geo.scale * (g @ self._Hinv.T) + height_m * geo.vertical_vp
        with np.errstate(divide="ignore", invalid="ignore"):
            x = x[..., :2] / x[..., 2:3]
        flat = x.reshape(-1, 2)
        if self.intrinsics is not None:
            flat = distort_points(flat, self.intrinsics)
        return flat.reshape(x.shape)

    def _shift_image_up(self, foot: np.ndarray) -> np.ndarray:
        """Ground of the foot pixel, moved by the half-depth along image-up's ground direction."""
        B = foot.shape[0]
        g = self._ground(np.concatenate([foot, foot - [0.0, 1.0]]))
        g0, up = g[:B], g[B:] - g[:B]
        if self.params.half_depth_m == 0:
            return g0
        n = np.linalg.norm(up, axis=1, keepdims=True)
        return g0 + self.params.half_depth_m * up / np.where(n > 0, n, 1.0)

    def _radial(self, cen: np.ndarray, env_cols: np.ndarray, env_rows: np.ndarray,
                starts: np.ndarray, counts: np.ndarray, bbox: np.ndarray, masks: list[np.ndarray],
                raw_fg: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        geo = self.geometry
        assert geo is not None
        B = cen.shape[0]
        p = self.params
        b_cols = b_rows = b_blobs = b_starts = np.zeros(0, np.int64)
        if raw_fg is not None and p.shadow_reach_m > 0:
            b_cols, b_rows, b_blobs, b_starts = shadow_extensions(bbox, masks, raw_fg)
        P = len(env_cols)
        if b_blobs.size:
            env_cols, env_rows = (np.concatenate([env_cols, b_cols]),
                                  np.concatenate([env_rows, b_rows]))
        g = self._ground_with_edges(cen, env_cols, env_rows,
                                    None if raw_fg is None else raw_fg.shape[:2]) - geo.nadir
        gc, ge = g[:B], g[B:B + P]
        r_env = np.hypot(ge[:, 0], ge[:, 1])
        near = np.minimum.reduceat(r_env, starts)
        if b_blobs.size:
            gb = g[B + P:]
            nb = np.minimum.reduceat(np.hypot(gb[:, 0], gb[:, 1]), b_starts)
            # legs removed as shadow: the removed part reaches further than a floor shadow can
            legs = near[b_blobs] - nb > p.shadow_reach_m
            near[b_blobs[legs]] = nb[legs]
        # index of each blob's nearest envelope point (the last one on ties)
        on_near = r_env == np.repeat(near, counts)
        i_near = np.maximum.reduceat(np.where(on_near, np.arange(len(r_env)), -1), starts)
        # the rest is a few numbers per blob: plain floats (the same operations, in the same
        # order, as numpy's on (B,) arrays, which cost more in calls than in arithmetic)
        nx, ny = geo.nadir.tolist()
        hd = p.half_depth_m
        near_l = near.tolist()
        units, edges, r_centres = [], [], []
        for (cx, cy), (ex, ey), r in zip(gc.tolist(), ge[i_near].tolist(), near_l, strict=True):
            az = math.sqrt(cx * cx + cy * cy)
            # a centroid mapped behind the camera (taller than the camera) gives no azimuth:
            # use the nearest envelope point's
            if not math.isfinite(az) or az < 1e-9 or cx * ex + cy * ey <= 0:
                d = max(r, 1e-12)
                ux, uy = ex / d, ey / d
            else:
                ux, uy = cx / az, cy / az
            units.append((ux, uy))
            edges.append((nx + r * ux, ny + r * uy))
            r_centres.append(r + hd)
        hidden = np.zeros(B, dtype=bool)
        occ = self.occluders
        if occ is not None:
            # (probes, B): each probe range for every blob, the first probe's first
            probes = np.array([(nx + rp * ux, ny + rp * uy) for d in HIDDEN_PROBE_M
                               for rp, (ux, uy) in zip((max(r - d, 0.0) for r in near_l), units,
                                                       strict=True)]).reshape(-1, 2)
            unseen = occ.unseen(probes, geo.nadir, geo.height)
            hidden = np.asarray(unseen.reshape(len(HIDDEN_PROBE_M), B).any(axis=0))
            if hidden.any():
                unit = np.array(units)
                start, end = occ.hidden_span(geo.nadir, unit[hidden], near[hidden], geo.height)
                f = p.hidden_fraction
                for i, s in zip(np.flatnonzero(hidden).tolist(),
                                ((1 - f) * start + f * end).tolist(), strict=True):
                    r_centres[i] = s + hd
        ground = np.array([(nx + rc * ux, ny + rc * uy)
                           for rc, (ux, uy) in zip(r_centres, units, strict=True)]).reshape(-1, 2)
        assert self._Hinv is not None  # set with H, which a geometry needs
        foot = image_to_ground(self._Hinv, np.array(edges).reshape(-1, 2))
        if self.intrinsics is not None:
            foot = distort_points(foot, self.intrinsics)
        return foot, ground, hidden
