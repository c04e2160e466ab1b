"""The per-frame edge step: frame → ground-plane blobs (paper sections 2–3).

background model (band rule) → shadow removal (eq. 2) → morphology and connected components →
tight boxes and foot points → undistortion → homography (eq. 3) → ground point and ground area
→ friendly-marker score. ``EdgePipeline.process(frame)`` trains itself on the first
``train_frames`` frames (state "training"), then runs ("running"); a global retrain after a
light switch shows as "calibrating". While not running it returns no blobs.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import cv2
import numpy as np

from darkpath.edge.background import BackgroundModel, BackgroundParams, ProgressFn, State
from darkpath.edge.blobs import BlobExtractor, BlobParams, Blobs
from darkpath.edge.calibration import (
    CalibrationError,
    CameraIntrinsics,
    fit_homography,
    image_to_ground,
    undistort_points,
)
from darkpath.edge.foot import FootLocator, FootParams, FootResult
from darkpath.edge.marker import MarkerParams, marker_evidence, marker_scores
from darkpath.edge.occluders import Occluders
from darkpath.edge.shadows import ShadowFilter, ShadowParams
from darkpath.edge.stacked import person_pixel_height, split_stacked

_DU = np.array([1.0, 0.0])
_DV = np.array([0.0, 1.0])


class EdgeConfigError(ValueError):
    """A camera section that cannot configure the pipeline; the message names the field."""


@dataclass
class BlobArrays:
    """Blobs of one frame as columns (one row per blob); ground values NaN without H."""

    ground_xy: np.ndarray  # (B, 2) float64, metres
    bbox: np.ndarray  # (B, 4) int32, x0 y0 x1 y1 raw pixels (x1, y1 exclusive)
    foot_px: np.ndarray  # (B, 2) float64, raw (distorted) pixels
    area_px: np.ndarray  # (B,) int32
    area_m2: np.ndarray  # (B,) float64
    marker: np.ndarray  # (B,) float32 in [0, 1]
    foot_hidden: np.ndarray | None = None  # (B,) bool, edge/occluders.py; None: all False

    def __post_init__(self) -> None:
        if self.foot_hidden is None:
            self.foot_hidden = np.zeros(self.ground_xy.shape[0], dtype=bool)

    def __len__(self) -> int:
        return int(self.ground_xy.shape[0])

    @classmethod
    def empty(cls) -> BlobArrays:
        return cls(np.zeros((0, 2)), np.zeros((0, 4), np.int32), np.zeros((0, 2)),
                   np.zeros(0, np.int32), np.zeros(0), np.zeros(0, np.float32), np.zeros(0, bool))

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def select(self, keep: np.ndarray) -> BlobArrays:
        return BlobArrays(**{k: v[keep] for k, v in self.as_dict().items()})


@dataclass
class EdgeParams:
    """The pipeline's share of a camera section of the site YAML."""

    background: BackgroundParams = field(default_factory=BackgroundParams)
    shadow: ShadowParams = field(default_factory=ShadowParams)
    marker: MarkerParams = field(default_factory=MarkerParams)
    blobs: BlobParams = field(default_factory=BlobParams)
    foot: FootParams = field(default_factory=FootParams)
    min_area_m2: float = 0.02
    intrinsics: CameraIntrinsics | None = None
    homography: np.ndarray | None = None
    fps: float = 15.0
    occluders: Occluders | None = None  # the site's obstacles (hidden-foot test)

    def __post_init__(self) -> None:
        if self.homography is not None:
            H = np.asarray(self.homography, dtype=np.float64)
            if H.shape != (3, 3) or not np.all(np.isfinite(H)):
                raise EdgeConfigError(f"homography must be a finite 3x3 matrix, got {H.shape}")
            if abs(np.linalg.det(H)) < 1e-15:
                raise EdgeConfigError("homography is singular")
            self.homography = H

    @classmethod
    def from_mapping(cls, camera: Mapping[str, Any],
                     occupancy: tuple[np.ndarray, float, tuple[float, float]] | None = None
                     ) -> EdgeParams:
        """From a camera section (a plain dict, e.g. ``CameraConfig.model_dump()``).

        Keys the pipeline does not use at the top level (source, loop, ...) are ignored;
        unknown keys inside background/shadow/marker are an error. Without a homography,
        one is fitted from ``ground_points`` (pixels undistorted with the intrinsics first).
        ``occupancy`` (occupied (rows, cols) bool, resolution, origin): the site map, for the
        hidden-foot test at the foot section's ``occluder_height_m``.
        """
        bg = dict(camera.get("background") or {})
        blob_kw = {k: bg.pop(k) for k in ("min_area_px", "morph_kernel") if k in bg}
        min_area_m2 = float(bg.pop("min_area_m2", 0.02))
        try:
            background = BackgroundParams(**bg)
            shadow = ShadowParams(**(camera.get("shadow") or {}))
            marker = MarkerParams(**(camera.get("marker") or {}))
            blobs = BlobParams(**blob_kw)
            foot = FootParams(**(camera.get("foot") or {}))
        except TypeError as exc:
            raise EdgeConfigError(f"camera section: {exc}") from exc
        intr = camera.get("intrinsics")
        intrinsics = CameraIntrinsics.from_mapping(intr) if intr else None
        H = camera.get("homography")
        if H is None and camera.get("ground_points"):
            gp = camera["ground_points"]
            px = np.array([p["pixel"] for p in gp], np.float64)
            gr = np.array([p["ground"] for p in gp], np.float64)
            try:
                H = fit_homography(undistort_points(px, intrinsics), gr).H
            except CalibrationError as exc:
                raise EdgeConfigError(f"ground_points: {exc}") from exc
        fps = camera.get("fps") or 15.0
        occluders = None
        if occupancy is not None and foot.occluder_height_m > 0:
            occ, res, origin = occupancy
            occluders = Occluders(np.asarray(occ, bool), float(res),
                                  (float(origin[0]), float(origin[1])), foot.occluder_height_m)
        return cls(background=background, shadow=shadow, marker=marker, blobs=blobs, foot=foot,
                   min_area_m2=min_area_m2, intrinsics=intrinsics,
                   homography=None if H is None else np.asarray(H, np.float64),
                   fps=float(fps), occluders=occluders)


STACK_MIN_GAP_M = 1.0  # edge/stacked.py: an upper part this near the lower one is not a person


class EdgePipeline:
    """Frames in, ``BlobArrays`` out; ``timings`` holds the last frame's seconds per stage."""

    STAGES = ("convert", "segment", "shadow", "blobs", "ground", "marker", "total")

    def __init__(self, params: EdgeParams | None = None,
                 progress: ProgressFn | None = None) -> None:
        self.params = params or EdgeParams()
        self.model = BackgroundModel(self.params.background, fps=self.params.fps,
                                     progress=progress)
        self.shadows = ShadowFilter(self.params.shadow)
        self.extractor = BlobExtractor(self.params.blobs)
        self.locator = FootLocator(self.params.foot, self.params.homography,
                                   self.params.intrinsics, self.params.occluders)
        self._shadow_version = -1
        self._H_inv: np.ndarray | None = None
        self.timings: dict[str, float] = dict.fromkeys(self.STAGES, 0.0)
        self.frames = 0
        self.foreground: np.ndarray | None = None  # last mask after shadow removal

    @property
    def state(self) -> State:
        return self.model.state

    def process(self, frame: np.ndarray) -> BlobArrays:
        """One frame (BGR (H, W, 3) or gray (H, W) uint8) → the frame's blobs."""
        tm = self.timings
        t0 = time.perf_counter()
        if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8:
            raise ValueError("frame must be a uint8 numpy array")
        colour_in = frame.ndim == 3 and frame.shape[2] == 3
        if self.params.background.color:
            if not colour_in:
                raise ValueError(f"background.color is true but the frame has shape "
                                 f"{frame.shape}; colour mode needs BGR frames")
            img = frame
        elif colour_in:
            img = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        elif frame.ndim == 2:
            img = frame
        else:
            raise ValueError(f"frame must be gray (H, W) or BGR (H, W, 3), got {frame.shape}")
        t1 = time.perf_counter()
        tm["convert"] = t1 - t0
        self.frames += 1
        fg = self.model.apply(img)
        t2 = time.perf_counter()
        tm["segment"] = t2 - t1
        if fg is None:
            for k in ("shadow", "blobs", "ground", "marker"):
                tm[k] = 0.0
            tm["total"] = t2 - t0
            self.foreground = None
            return BlobArrays.empty()
        if self.params.shadow.enabled:
            if self._shadow_version != self.model.version:
                self.shadows.refresh(self.model.mean)
                self._shadow_version = self.model.version
            mask = self.shadows.remove(self.model.last_input, fg)
        else:
            mask = fg
        self.foreground = mask
        t3 = time.perf_counter()
        tm["shadow"] = t3 - t2
        blobs = self.extractor.extract(mask)
        t4 = time.perf_counter()
        tm["blobs"] = t4 - t3
        located = self.locator.locate_all(
            blobs.bbox, blobs.masks, fg if self.params.shadow.enabled else None, mask.shape[0])
        if self.params.foot.stack_ratio > 0 and self.locator.geometry is not None and len(blobs):
            blobs, located = self._split_stacked(blobs, located, fg, mask.shape[0])
        foot, ground, hidden = located.foot_px, located.ground, located.hidden
        area_m2 = self.ground_area(foot, blobs.area_px)
        keep = None
        if self.params.homography is not None and self.params.min_area_m2 > 0:
            keep = area_m2 >= self.params.min_area_m2
        t5 = time.perf_counter()
        tm["ground"] = t5 - t4
        bbox, area_px, masks = blobs.bbox, blobs.area_px, blobs.masks
        if keep is not None and not keep.all():
            bbox, area_px, foot = bbox[keep], area_px[keep], foot[keep]
            ground, area_m2, hidden = ground[keep], area_m2[keep], hidden[keep]
            masks = [m for m, k in zip(masks, keep, strict=True) if k]
        if colour_in and len(masks):
            fraction = marker_scores(frame, bbox, masks, self.params.marker)
            marker = marker_evidence(fraction, self.params.marker.min_score)
        else:
            marker = np.zeros(len(masks), np.float32)
        t6 = time.perf_counter()
        tm["marker"] = t6 - t5
        tm["total"] = t6 - t0
        return BlobArrays(ground_xy=ground, bbox=bbox, foot_px=foot, area_px=area_px,
                          area_m2=area_m2, marker=marker, foot_hidden=hidden)

    def _split_stacked(self, blobs: Blobs, located: FootResult, fg: np.ndarray, rows: int
                       ) -> tuple[Blobs, FootResult]:
        """Blobs of two people one behind the other, cut in two (edge/stacked.py), and their
        foot points located again."""
        p = self.params.foot
        assert self.locator.geometry is not None and self.params.homography is not None
        if self._H_inv is None:
            self._H_inv = np.linalg.inv(self.params.homography)
        e = person_pixel_height(self.locator.geometry, self.params.homography,
                                self.params.intrinsics, located.foot_px, located.ground,
                                p.person_height_m, self._H_inv)
        e[located.hidden] = np.nan  # a hidden foot's ground point is a guess: no height test
        bbox, masks, source = split_stacked(blobs.bbox, blobs.masks, e, p.stack_ratio)
        if bbox.shape[0] == len(blobs):
            return blobs, located
        area = np.array([cv2.countNonZero(m) for m in masks], np.int32)
        B = len(blobs)
        low = self.locator.locate_all(bbox[:B], masks[:B],
                                      fg if self.params.shadow.enabled else None, rows)
        # an upper part has the near person below it: no legs-lost-as-shadow search there
        up = self.locator.locate_all(bbox[B:], masks[B:], None, rows)
        # a second person is farther along the ray than the near one by at least a body depth;
        # an upper part that lands on the near person is his own head or a raised arm
        gap = np.hypot(*(up.ground - low.ground[source[B:]]).T)
        keep = np.concatenate([np.ones(B, bool), gap >= STACK_MIN_GAP_M])
        located = FootResult(*(np.concatenate([getattr(low, k), getattr(up, k)])[keep]
                               for k in ("foot_px", "ground", "hidden")))
        masks = [m for m, k in zip(masks, keep, strict=True) if k]
        return Blobs(bbox=bbox[keep], area_px=area[keep], masks=masks), located

    def ground_area(self, foot_px: np.ndarray, area_px: np.ndarray) -> np.ndarray:
        """Blob area in m² at the foot point (NaN without H).

        The ground area of a pixel is |det J| of raw pixel → undistorted → ground at the foot,
        by finite differences over one pixel (undistortion included).
        """
        B = foot_px.shape[0]
        H = self.params.homography
        if H is None or B == 0:
            return np.full(B, np.nan)
        pts = np.concatenate([foot_px, foot_px + _DU, foot_px + _DV])
        g = image_to_ground(H, undistort_points(pts, self.params.intrinsics))
        gu, gv = g[B:2 * B] - g[:B], g[2 * B:] - g[:B]
        return area_px * np.abs(gu[:, 0] * gv[:, 1] - gu[:, 1] * gv[:, 0])
