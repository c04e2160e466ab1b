"""People hidden by people: which tracks a camera frame cannot have seen, and holding them.

A ceiling camera sees a person walking behind another inside the near person's blob: the blob's
foot point is the near person's, so it goes to his track, and the far person's track gets no
measurement and would be deleted by the τ rule (deletion.py) within a fraction of a second,
and started again, under a new id, when he steps out. A track is *possibly hidden* in a camera
frame when it got no measurement of that frame, its predicted ground point, projected into the
image (the camera's ground homography inverted, then its lens distortion), falls inside the box
of a blob that went to another track (the box widened by ``box_margin``), and it is at least
``min_apart_m`` from that blob's ground point (nearer, the blob is rather his own or his
duplicate's). A confirmed track seen over at least ``min_age_s`` (a young one may be a ghost)
and measured within the last ``hold_s`` is then *held*: the frame is presence for it, as a
hidden-feet blob is (updater.py), counting as a detection for the τ rule, but not as a
measurement: the track coasts (not reported nor scored until measured again), and
the blob's box is a measurement of where he may be: his particles whose ground point falls
outside it in that camera are weighted by ``outside_likelihood`` (he is behind the near person,
not beside him) and the filter is resampled; along the line of sight only the motion model
(eq. 19) places him. After ``hold_s`` unmeasured the τ rule applies as to any unseen track, so
a person who left is deleted. A camera without geometry holds nobody.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from darkpath.edge.calibration import CameraIntrinsics, distort_points, undistort_points
from darkpath.fusion.bank import ParticleBank
from darkpath.fusion.params import OcclusionParams

_ROUND_TRIP_PX = 1.0  # a projection the lens model cannot undo (folded back) is not in view


@dataclass(frozen=True)
class CameraView:
    """Ground -> raw image pixels for one camera: ``ground_to_image`` (3×3, the inverse of the
    image-to-ground homography, undistorted pixels), the lens model, the image size."""

    ground_to_image: np.ndarray
    intrinsics: CameraIntrinsics | None
    image_size: tuple[int, int]

    @classmethod
    def from_homography(cls, image_to_ground: np.ndarray, intrinsics: CameraIntrinsics | None,
                        image_size: tuple[int, int]) -> CameraView:
        return cls(np.linalg.inv(np.asarray(image_to_ground, np.float64)), intrinsics,
                   (int(image_size[0]), int(image_size[1])))

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 2) raw pixels of ground points ``xy`` (n, 2), and (n,) bool: in front of the
        camera, inside the image and undone by the lens model."""
        n = xy.shape[0]
        p = np.asarray(xy, np.float64) @ self.ground_to_image[:, :2].T + self.ground_to_image[:, 2]
        front = p[:, 2] > 1e-12
        px = np.full((n, 2), np.nan)
        if not front.any():
            return px, front
        und = p[front, :2] / p[front, 2:3]
        w, h = self.image_size
        near = (np.abs(und[:, 0] - 0.5 * w) < 2 * w) & (np.abs(und[:, 1] - 0.5 * h) < 2 * h)
        ok = np.zeros(n, bool)
        if not near.any():
            return px, ok
        und = und[near]
        raw = und if self.intrinsics is None else distort_points(und, self.intrinsics)
        good = ((raw[:, 0] >= 0) & (raw[:, 0] < w) & (raw[:, 1] >= 0) & (raw[:, 1] < h)
                & np.isfinite(raw).all(axis=1))
        if self.intrinsics is not None and good.any():
            back = undistort_points(raw[good], self.intrinsics)
            g = np.flatnonzero(good)
            good[g] = np.hypot(*(back - und[good]).T) < _ROUND_TRIP_PX
        idx = np.flatnonzero(front)[near]
        px[idx] = raw
        ok[idx] = good
        return px, ok


def box_of(px: np.ndarray, boxes: np.ndarray, margin: float) -> np.ndarray:
    """(n,) index of the first of ``boxes`` (B, 4) x0, y0, x1, y1, widened by ``margin`` of the
    width on each side, that holds pixel ``px`` (n, 2); -1: none."""
    if boxes.shape[0] == 0 or px.shape[0] == 0:
        return np.full(px.shape[0], -1, np.int64)
    x0, y0, x1, y1 = boxes.T
    dw = margin * (x1 - x0)
    u, v = px[:, 0:1], px[:, 1:2]
    inside = (u >= x0 - dw) & (u <= x1 + dw) & (v >= y0) & (v <= y1)
    return np.where(inside.any(axis=1), inside.argmax(axis=1), -1)


class OcclusionHold:
    """The tracks a camera frame's blobs may hide; see the module docstring."""

    def __init__(self, views: Mapping[str, CameraView], params: OcclusionParams) -> None:
        self.views = dict(views)
        self.params = params

    def hidden(self, camera: str, boxes: np.ndarray | None, blob_xy: np.ndarray,
               assign: np.ndarray, n_tracks: int, xy: np.ndarray) -> np.ndarray:
        """(k,) over the ``n_tracks`` filters of one association: the row of ``boxes`` (M, 4),
        the camera frame's blob boxes, behind which the filter may be hidden; -1: none.
        ``assign`` (M,) is each blob's filter index (-1: none), ``xy`` (k, 2) the filters'
        predicted ground points at the frame's capture time."""
        out = np.full(n_tracks, -1, np.int64)
        view = self.views.get(camera)
        taken = np.flatnonzero(assign >= 0)
        if view is None or boxes is None or self.params.hold_s <= 0 or taken.shape[0] == 0:
            return out
        unmet = np.ones(n_tracks, bool)
        unmet[assign[taken]] = False
        cand = np.flatnonzero(unmet)
        if cand.shape[0] == 0:
            return out
        px, ok = view.project(xy[cand])
        cand, px = cand[ok], px[ok]
        j = box_of(px, boxes[taken], self.params.box_margin)
        hit = j >= 0
        cand, j = cand[hit], taken[j[hit]]
        apart = np.hypot(*(xy[cand] - blob_xy[j]).T) >= self.params.min_apart_m
        out[cand[apart]] = j[apart]
        return out

    def constrain(self, bank: ParticleBank, slots: np.ndarray, camera: str, boxes: np.ndarray,
                  lag: np.ndarray) -> None:
        """Weight held filters ``slots`` by their particles' ground points, moved on by
        velocity × ``lag``, falling in their ``boxes`` (k, 4) in ``camera``: inside 1, outside
        ``outside_likelihood``; then resample them."""
        lo = float(np.log(self.params.outside_likelihood))
        if lo == 0.0 or slots.shape[0] == 0:
            return
        view = self.views[camera]
        st = bank.state
        ll = np.zeros((slots.shape[0], bank.n_particles))
        for j, f in enumerate(slots.tolist()):
            xy = st[f, :, :2].astype(np.float64)
            if bank.dim == 4:
                xy = xy + st[f, :, 2:4] * lag[j]
            px, ok = view.project(xy)
            inside = ok & (box_of(np.where(ok[:, None], px, -1.0), boxes[j:j + 1],
                                  self.params.box_margin) == 0)
            ll[j] = np.where(inside, 0.0, lo)
        bank.reweight(slots, ll)
