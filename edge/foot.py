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

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from darkpath.edge.calibration import CameraIntrinsics, distort_points, image_to_ground, undistort_points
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


def blob_shapes(bbox: np.ndarray, masks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray,
                                                                      np.ndarray]:
    """Centroids (B, 2), lower-envelope points (P, 2) and each blob's first point index (B,),
    in one pass over the masks (raw pixel coordinates)."""
    B = len(masks)
    cen = np.empty((B, 2))
    starts = np.empty(B, np.int64)
    pts, n = [], 0
    for i, m in enumerate(masks):
        starts[i] = n
        env_i = _mask_shape(m, float(bbox[i, 0]), float(bbox[i, 1]), cen[i])
        n += env_i.shape[0]
        pts.append(env_i)
    env = np.concatenate(pts) if pts else np.zeros((0, 2))
    return cen, env, starts


def shadow_extensions(bbox: np.ndarray, masks: list[np.ndarray], raw_fg: np.ndarray,
                      reach: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Lower envelopes of each blob's raw-foreground region (before shadow removal).

    Per blob, in a window of the box widened by a quarter of its width each side and extended
    below it by ``reach`` box heights (legs are about as long as the body above them), the raw
    foreground is closed (3×3) and the connected parts touching the blob's own pixels are
    kept; returns the lower edge of their lowest pixel per column (P, 2) and each blob's first
    point index (B,).
    """
    Hh, Ww = raw_fg.shape
    pts, starts, n = [], np.empty(len(bbox), np.int64), 0
    for i, (x0, y0, x1, y1) in enumerate(np.asarray(bbox, np.int64)):
        starts[i] = n
        # nothing continues below the blob: no raw foreground just under its bottom row
        if y1 + 2 >= Hh or cv2.countNonZero(raw_fg[y1:y1 + 2, x0:x1]) < 2:
            continue
        pad = max(2, int(x1 - x0) // 4)
        wx0, wx1 = max(int(x0) - pad, 0), min(int(x1) + pad, Ww)
        wy0 = max(int(y1) - 2, int(y0))
        wy1 = min(int(y1) + int(reach * (y1 - y0)) + 1, Hh)
        win = cv2.morphologyEx(raw_fg[wy0:wy1, wx0:wx1], cv2.MORPH_CLOSE, _K3)
        k, lab = cv2.connectedComponents(win, connectivity=8, ltype=cv2.CV_16U)
        # the parts touching the blob's bottom rows (where it was cut from its legs)
        env_i = _touching_envelope(lab, k, masks[i][wy0 - y0:, :], int(x0 - wx0), float(wx0),
                                   float(wy0))
        if env_i.shape[0] == 0:
            continue
        n += env_i.shape[0]
        pts.append(env_i)
    return (np.concatenate(pts).astype(np.float64) if pts else np.zeros((0, 2))), starts


def box_bottom_centres(bbox: np.ndarray) -> np.ndarray:
    """Bottom centre of each box (B, 2) float64, in continuous pixel coordinates."""
    b = np.asarray(bbox, dtype=np.float64).reshape(-1, 4)
    return np.stack([(b[:, 0] + b[:, 2] - 1.0) * 0.5, b[:, 3] - 0.5], axis=1)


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
        if H is not None:
            self._Hinv = np.linalg.inv(H)
            if intrinsics is not None:
                self.geometry = CameraGeometry.from_homography(H, intrinsics.camera_matrix)

    def _ground(self, raw: np.ndarray) -> np.ndarray:
        assert self.H is not None  # callers check
        return image_to_ground(self.H, undistort_points(raw, self.intrinsics))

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
        cen, env, starts = blob_shapes(bbox, masks)
        if self.H is None or self.geometry is None:
            foot = np.stack([cen[:, 0], bb[:, 3] - 0.5], axis=1)
            if self.H is None:
                return FootResult(foot, np.full((B, 2), np.nan), cut)
            return FootResult(foot, self._shift_image_up(foot), cut)
        foot, ground, hidden = self._radial(cen, env, starts, bbox, masks, raw_fg)
        return FootResult(foot, ground, hidden | cut)

    def _shift_image_up(self, foot: np.ndarray) -> np.ndarray:
        """Ground of the foot pixel, moved by the half-depth along image-up's ground direction."""
        B = foot.shape[0]
        g = self._ground(np.concatenate([foot, foot - [0.0, 1.0]]))
        g0, up = g[:B], g[B:] - g[:B]
        if self.params.half_depth_m == 0:
            return g0
        n = np.linalg.norm(up, axis=1, keepdims=True)
        return g0 + self.params.half_depth_m * up / np.where(n > 0, n, 1.0)

    def _radial(self, cen: np.ndarray, env: np.ndarray, starts: np.ndarray, bbox: np.ndarray,
                masks: list[np.ndarray], raw_fg: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        geo = self.geometry
        assert geo is not None
        B = cen.shape[0]
        p = self.params
        below, bstarts = (shadow_extensions(bbox, masks, raw_fg)
                          if raw_fg is not None and p.shadow_reach_m > 0 else
                          (np.zeros((0, 2)), np.zeros(B, np.int64)))
        g = self._ground(np.concatenate([cen, env, below]))
        # per blob: the nearest envelope point's range (legs lost as shadow: the removed part's,
        # when it reaches further than a floor shadow can) and the ground ray's direction
        near, unit, edge = _nearest_on_rays(g, B, len(env), starts, bstarts, geo.nadir,
                                            p.shadow_reach_m)
        hidden = np.zeros(B, dtype=bool)
        r_centre = near + self.params.half_depth_m
        occ = self.occluders
        if occ is not None:
            probes = np.concatenate([geo.nadir + np.maximum(near - d, 0.0)[:, None] * unit
                                     for d in HIDDEN_PROBE_M])
            unseen = occ.occupied_at(probes) | occ.sight_blocked(probes, geo.nadir, geo.height)
            hidden = unseen.reshape(len(HIDDEN_PROBE_M), B).any(axis=0)
            if hidden.any():
                start = occ.hidden_span(geo.nadir, unit[hidden], near[hidden], geo.height)
                f = self.params.hidden_fraction
                r_centre[hidden] = (1 - f) * start + f * near[hidden] + self.params.half_depth_m
        ground = geo.nadir + r_centre[:, None] * unit
        assert self._Hinv is not None  # set with H, which a geometry needs
        foot = image_to_ground(self._Hinv, edge)
        if self.intrinsics is not None:
            foot = distort_points(foot, self.intrinsics)
        return foot, ground, hidden


@njit(cache=True, nogil=True, error_model="numpy")
def _mask_shape(m: np.ndarray, x0: float, y0: float, cen: np.ndarray) -> np.ndarray:
    """One blob mask's centroid (written to ``cen``) and lower envelope (P, 2): for each
    occupied column, the lower edge of its lowest foreground pixel (raw pixel coordinates)."""
    h, w = m.shape
    last = np.full(w, -1, np.int64)
    tot = sx = sy = 0
    for r in range(h):
        for c in range(w):
            if m[r, c] != 0:
                tot += 1
                sx += c
                sy += r
                last[c] = r
    cen[0] = x0 + float(sx) / float(tot)
    cen[1] = y0 + float(sy) / float(tot)
    env = np.empty((np.count_nonzero(last >= 0), 2))
    j = 0
    for c in range(w):
        if last[c] >= 0:
            env[j, 0] = c + x0
            env[j, 1] = (h - 0.5 + y0) - (h - 1 - last[c])
            j += 1
    return env


@njit(cache=True, nogil=True)
def _touching_envelope(lab: np.ndarray, k: int, m: np.ndarray, dx: int, wx0: float,
                       wy0: float) -> np.ndarray:
    """Lower envelope (P, 2) of the labelled parts of a window ``lab`` (``k`` labels) that
    touch the blob pixels ``m`` (the blob's rows from the window's top, columns from ``dx``);
    raw pixel coordinates with the window at (``wx0``, ``wy0``). Empty when none touches."""
    hh, ww = lab.shape
    keep = np.zeros(k, np.bool_)
    for r in range(min(m.shape[0], hh)):
        for c in range(m.shape[1]):
            if m[r, c] != 0:
                keep[lab[r, dx + c]] = True
    keep[0] = False
    last = np.full(ww, -1, np.int64)
    for r in range(hh):
        for c in range(ww):
            if keep[lab[r, c]]:
                last[c] = r
    env = np.empty((np.count_nonzero(last >= 0), 2))
    j = 0
    for c in range(ww):
        if last[c] >= 0:
            env[j, 0] = c + wx0
            env[j, 1] = (hh - 0.5 + wy0) - (hh - 1 - last[c])
            j += 1
    return env


@njit(cache=True, nogil=True)
def _nearest_on_rays(g: np.ndarray, B: int, E: int, starts: np.ndarray, bstarts: np.ndarray,
                     nadir: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``g``: ground points of the B centroids, the E envelope points (blob i's from
    ``starts[i]``) and the points below (from ``bstarts[i]``). Per blob: the range of its
    nearest envelope point from the nadir, or of the part below when that is nearer by more
    than ``reach``; the unit ground direction of its ray (the centroid's azimuth, or the
    nearest envelope point's — the last on ties — when the centroid gives none); the near
    edge on that ray. NaN propagates as in numpy's minimum."""
    L = g.shape[0] - B - E
    near = np.empty(B)
    unit = np.empty((B, 2))
    edge = np.empty((B, 2))
    for i in range(B):
        e0 = starts[i]
        e1 = starts[i + 1] if i + 1 < B else E
        m = np.inf
        for j in range(e0, e1):
            r = np.hypot(g[B + j, 0] - nadir[0], g[B + j, 1] - nadir[1])
            if j == e0 or (m == m and (r != r or r < m)):
                m = r
        b0 = bstarts[i]
        b1 = bstarts[i + 1] if i + 1 < B else L
        if b1 > b0:
            nb = np.inf
            for j in range(b0, b1):
                r = np.hypot(g[B + E + j, 0] - nadir[0], g[B + E + j, 1] - nadir[1])
                if j == b0 or (nb == nb and (r != r or r < nb)):
                    nb = r
            if m - nb > reach:
                m = nb
        near[i] = m
        k = E - 1  # no envelope point at that range: numpy's index -1
        for j in range(e0, e1):
            if np.hypot(g[B + j, 0] - nadir[0], g[B + j, 1] - nadir[1]) == m:
                k = j
        ex, ey = g[B + k, 0] - nadir[0], g[B + k, 1] - nadir[1]
        cx, cy = g[i, 0] - nadir[0], g[i, 1] - nadir[1]
        az = np.sqrt(cx * cx + cy * cy)
        if not np.isfinite(az) or az < 1e-9 or cx * ex + cy * ey <= 0:
            d = m if (m != m or m > 1e-12) else 1e-12
            unit[i, 0], unit[i, 1] = ex / d, ey / d
        else:
            d = az if az > 0 else 1.0
            unit[i, 0], unit[i, 1] = cx / d, cy / d
        edge[i, 0] = nadir[0] + m * unit[i, 0]
        edge[i, 1] = nadir[1] + m * unit[i, 1]
    return near, unit, edge
