"""The per-frame edge step: frame → ground-plane blobs (paper sections 2–3).

background model (band rule, or MOG2 / KNN) → the camera's ignore polygons → shadow removal
(eq. 2) → morphology and connected components → ghosts absorbed (edge/ghosts.py) → blobs whose
foot is above the horizon dropped → foot points → undistortion → homography (eq. 3) → ground
point → the person model (edge/person.py: split clothing joined, side-by-side people split,
blobs too small for a person dropped) and stacked people cut (edge/stacked.py) → ground area →
friendly-marker score. ``EdgePipeline.process(frame)`` trains itself on the first
``train_frames`` frames (state "training"), then runs ("running"); a global retrain after a
light switch shows as "calibrating". While not running it returns no blobs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import cv2
import numpy as np

from darkpath.edge.background import ProgressFn, State, background_model
from darkpath.edge.blobs import BlobExtractor, Blobs
from darkpath.edge.calibration import (
    CalibrationError,
    CameraIntrinsics,
    fit_homography,
    image_to_ground,
    undistort_points,
)
from darkpath.edge.foot import FootLocator, FootResult, box_bottom_centres
from darkpath.edge.ghosts import ghost_blobs, same_place
from darkpath.edge.ground_noise import blob_covariance
from darkpath.edge.marker import marker_evidence, marker_scores
from darkpath.edge.occluders import Occluders
from darkpath.edge.person import SPLIT_MIN_HEIGHT, join_split_parts, plausible, split_side_by_side
from darkpath.edge.shadows import ShadowFilter
from darkpath.edge.stacked import (
    MIN_HEAD,
    head_ground,
    person_pixel_height,
    person_pixel_width,
    split_stacked,
)
from darkpath.schemas.config import (
    BackgroundConfig,
    BlobConfig,
    CameraConfig,
    FootConfig,
    MarkerConfig,
    Polygon,
    ShadowConfig,
)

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
    ground_cov: np.ndarray | None = None  # (B, 2, 2) m², edge/ground_noise.py; None: not known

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
        return BlobArrays(**{k: None if v is None else v[keep] for k, v in self.as_dict().items()})


@dataclass
class EdgeParams:
    """What one camera's pipeline runs with: its site-file sections and its calibration."""

    background: BackgroundConfig = field(default_factory=BackgroundConfig)
    shadow: ShadowConfig = field(default_factory=ShadowConfig)
    marker: MarkerConfig = field(default_factory=MarkerConfig)
    blobs: BlobConfig = field(default_factory=BlobConfig)
    foot: FootConfig = field(default_factory=FootConfig)
    ignore: list[Polygon] = field(default_factory=list)  # image polygons to ignore, raw pixels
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
    def from_camera(cls, camera: CameraConfig,
                    occupancy: tuple[np.ndarray, float, tuple[float, float]] | None = None
                    ) -> EdgeParams:
        """From a validated camera section. Without a homography, one is fitted from
        ``ground_points`` (pixels undistorted with the intrinsics first); H is scaled so that
        the marked points' homogeneous w is positive (edge/foot.py's horizon test).
        ``occupancy`` (occupied (rows, cols) bool, resolution, origin): the site map, for the
        hidden-foot test at the foot section's ``occluder_height_m``.
        """
        intr = camera.intrinsics
        intrinsics = CameraIntrinsics.from_mapping(intr.model_dump()) if intr else None
        H = None if camera.homography is None else np.asarray(camera.homography, np.float64)
        if camera.ground_points:
            px = undistort_points(np.array([p.pixel for p in camera.ground_points], np.float64),
                                  intrinsics)
            if H is None:
                gr = np.array([p.ground for p in camera.ground_points], np.float64)
                try:
                    H = fit_homography(px, gr).H
                except CalibrationError as exc:
                    raise EdgeConfigError(f"ground_points: {exc}") from exc
            w = px @ H[2, :2] + H[2, 2]
            if np.median(w) < 0:
                H = -H
        occluders = None
        foot = camera.foot
        if occupancy is not None and foot.occluder_height_m > 0:
            occ, res, origin = occupancy
            occluders = Occluders(np.asarray(occ, bool), float(res),
                                  (float(origin[0]), float(origin[1])), foot.occluder_height_m)
        return cls(background=camera.background, shadow=camera.shadow, marker=camera.marker,
                   blobs=camera.blobs, foot=foot, ignore=list(camera.mask.ignore),
                   intrinsics=intrinsics, homography=H, fps=float(camera.fps or 15.0),
                   occluders=occluders)


FLAG_HIDDEN = 1  # the foot is hidden (behind an obstacle or below the frame)
FLAG_JOINED = 2  # parts of one person split vertically, joined (edge/person.py)
FLAG_SPLIT = 4  # cut from a blob of people side by side (edge/person.py)
FLAG_STACKED = 8  # the upper part of two people one behind the other (edge/stacked.py)
FLAG_NAMES = {FLAG_HIDDEN: "hidden", FLAG_JOINED: "joined", FLAG_SPLIT: "split",
              FLAG_STACKED: "stacked"}


def _select(blobs: Blobs, keep: np.ndarray) -> Blobs:
    return Blobs(bbox=blobs.bbox[keep], area_px=blobs.area_px[keep],
                 masks=[m for m, k in zip(blobs.masks, keep, strict=True) if k])


def _rebuild(bbox: np.ndarray, masks: list[np.ndarray]) -> Blobs:
    return Blobs(bbox=np.asarray(bbox, np.int32).reshape(-1, 4),
                 area_px=np.array([cv2.countNonZero(m) for m in masks], np.int32), masks=masks)


STACK_MIN_GAP_M = 1.0  # edge/stacked.py: an upper part this near the lower one is not a person


class EdgePipeline:
    """Frames in, ``BlobArrays`` out; ``timings`` holds the last frame's seconds per stage,
    ``counts`` the blobs dropped or changed since the start, by reason."""

    STAGES = ("convert", "segment", "shadow", "blobs", "ground", "marker", "total")
    COUNTS = ("above_horizon", "ghosts", "joined", "split_side_by_side", "not_a_person",
              "too_small_m2", "feet_in_view")

    def __init__(self, params: EdgeParams | None = None,
                 progress: ProgressFn | None = None) -> None:
        self.params = params or EdgeParams()
        self.model = background_model(self.params.background, fps=self.params.fps,
                                      progress=progress)
        self.shadows = ShadowFilter(self.params.shadow)
        self.extractor = BlobExtractor(self.params.blobs)
        self.locator = FootLocator(self.params.foot, self.params.homography,
                                   self.params.intrinsics, self.params.occluders)
        self._shadow_version = -1
        self._H_inv: np.ndarray | None = None
        if self.params.homography is not None:
            self._H_inv = np.linalg.inv(self.params.homography)
        geo = self.locator.geometry
        # the homogeneous w of a pixel that sees the ground has λ's sign (edge/foot.py)
        self._w_sign = 1.0 if geo is None else float(np.sign(geo.scale))
        self._keep_mask: np.ndarray | None = None
        self._ghost_boxes = np.zeros((0, 4), np.int32)  # ghost-like at the last upkeep
        self.timings: dict[str, float] = dict.fromkeys(self.STAGES, 0.0)
        self.counts: dict[str, int] = dict.fromkeys(self.COUNTS, 0)
        self.frames = 0
        self.foreground: np.ndarray | None = None  # last mask after shadow removal and ignores
        self.last_flags: np.ndarray = np.zeros(0, np.uint8)  # per blob of the last frame

    @property
    def state(self) -> State:
        return self.model.state

    @property
    def horizon_sign(self) -> float:
        """The sign of the homogeneous w (H x) of pixels that see the ground."""
        return self._w_sign

    def keep_mask(self, shape: tuple[int, int]) -> np.ndarray | None:
        """uint8 mask of the pixels not in an ignore polygon (None: no polygons)."""
        if not self.params.ignore:
            return None
        if self._keep_mask is None or self._keep_mask.shape != shape:
            keep = np.full(shape, 255, np.uint8)
            polys = [np.round(np.asarray(p, np.float64)).astype(np.int32) for p in self.params.ignore]
            cv2.fillPoly(keep, polys, 0)
            self._keep_mask = keep
        return self._keep_mask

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
        if self.frames == 0:
            self.locator.prepare(img.shape[:2])  # its tables, while the background trains
        self.frames += 1
        fg = self.model.apply(img)
        t2 = time.perf_counter()
        tm["segment"] = t2 - t1
        if fg is None:
            for k in ("shadow", "blobs", "ground", "marker"):
                tm[k] = 0.0
            tm["total"] = t2 - t0
            self.foreground = None
            self.last_flags = np.zeros(0, np.uint8)
            return BlobArrays.empty()
        keep_px = self.keep_mask(fg.shape)
        if keep_px is not None:
            fg = cv2.bitwise_and(fg, keep_px)
        if self.params.shadow.enabled:
            # a model that returns a foreground has its mean and the frame it compared
            assert self.model.mean is not None and self.model.last_input is not None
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
        bgp = self.params.background
        if len(blobs) and bgp.ghost_edge_ratio > 0 and self.model.upkeep_now:
            blobs = self._absorb_ghosts(blobs)
        t4 = time.perf_counter()
        tm["blobs"] = t4 - t3
        rows = mask.shape[0]
        raw_fg = fg if self.params.shadow.enabled else None
        flags = np.zeros(len(blobs), np.uint8)
        if self.params.homography is not None and len(blobs):
            blobs = self._below_horizon(blobs)
        located = self._locate(blobs.bbox, blobs.masks, raw_fg, rows)
        e = None
        if self.locator.geometry is not None and len(blobs):
            blobs, located, flags, e = self._person_model(blobs, located, raw_fg, rows)
        if self.params.foot.stack_ratio > 0 and self.locator.geometry is not None and len(blobs):
            n0 = len(blobs)
            blobs, located, _ = self._split_stacked(blobs, located, fg, rows, e)
            flags = np.concatenate([flags, np.full(len(blobs) - n0, FLAG_STACKED, np.uint8)])
        foot, ground, hidden = located.foot_px, located.ground, located.hidden
        area_m2, foot_und = self._ground_area(foot, blobs.area_px)
        keep = None
        if self.params.homography is not None and self.params.blobs.min_area_m2 > 0:
            keep = area_m2 >= self.params.blobs.min_area_m2
            self.counts["too_small_m2"] += int(np.count_nonzero(~keep))
        t5 = time.perf_counter()
        tm["ground"] = t5 - t4
        bbox, area_px, masks = blobs.bbox, blobs.area_px, blobs.masks
        if keep is not None and not keep.all():
            bbox, area_px, foot = bbox[keep], area_px[keep], foot[keep]
            ground, area_m2, hidden, flags = ground[keep], area_m2[keep], hidden[keep], flags[keep]
            foot_und = None if foot_und is None else foot_und[keep]
            masks = [m for m, k in zip(masks, keep, strict=True) if k]
        if colour_in and len(masks):
            fraction = marker_scores(frame, bbox, masks, self.params.marker)
            marker = marker_evidence(fraction, self.params.marker.min_score)
        else:
            marker = np.zeros(len(masks), np.float32)
        self.last_flags = flags | np.where(hidden, FLAG_HIDDEN, 0).astype(np.uint8)
        cov, H, geo = None, self.params.homography, self.locator.geometry
        if geo is not None and H is not None and self._H_inv is not None and self.params.foot.noise_ratio:
            cov = blob_covariance(self.params.foot, geo, H, self._H_inv, self.params.intrinsics,
                                  foot, ground, hidden, foot_und)
        t6 = time.perf_counter()
        tm["marker"] = t6 - t5
        tm["total"] = t6 - t0
        return BlobArrays(ground_xy=ground, bbox=bbox, foot_px=foot, area_px=area_px,
                          area_m2=area_m2, marker=marker, foot_hidden=hidden, ground_cov=cov)

    def _absorb_ghosts(self, blobs: Blobs) -> Blobs:
        """Ghost blobs (edge/ghosts.py) become background and are dropped."""
        model = self.model
        assert model.last_input is not None and model.mean is not None
        seen = ghost_blobs(model.last_input, model.background, blobs.bbox, blobs.masks,
                           self.params.background.ghost_edge_ratio)
        ghost = seen & same_place(blobs.bbox, self._ghost_boxes)
        self._ghost_boxes = blobs.bbox[seen & ~ghost]
        if not ghost.any():
            return blobs
        region = np.zeros(model.last_input.shape[:2], np.uint8)
        for i in np.flatnonzero(ghost):
            x0, y0, x1, y1 = (int(v) for v in blobs.bbox[i])
            region[y0:y1, x0:x1] |= blobs.masks[i]
        model.absorb(cv2.dilate(region, np.ones((5, 5), np.uint8)))
        self.counts["ghosts"] += int(ghost.sum())
        return _select(blobs, ~ghost)

    def _below_horizon(self, blobs: Blobs) -> Blobs:
        """Blobs whose foot pixel (box bottom centre) sees no ground, dropped and counted."""
        H = self.params.homography
        assert H is not None
        p = undistort_points(box_bottom_centres(blobs.bbox), self.params.intrinsics)
        w = p @ H[2, :2] + H[2, 2]
        ok = w * self._w_sign > 0
        if ok.all():
            return blobs
        self.counts["above_horizon"] += int(np.count_nonzero(~ok))
        return _select(blobs, ok)

    def _locate(self, bbox: np.ndarray, masks: list[np.ndarray], raw_fg: np.ndarray | None,
                rows: int | None) -> FootResult:
        """edge/foot.py's foot points; a blob flagged hidden behind an obstacle that is as tall
        as a ``seen_height_m`` person standing at its near edge shows the whole person: its
        feet are in view (the map's obstacles have no heights, and a low box far in front
        casts a long unseen stretch at ``occluder_height_m``), and it is located as seen."""
        r = self.locator.locate_all(bbox, masks, raw_fg, rows)
        p = self.params.foot
        geo, H = self.locator.geometry, self.params.homography
        if geo is None or H is None or p.seen_height_m <= 0 or not r.hidden.any():
            return r
        bb = np.asarray(bbox, np.int64).reshape(-1, 4)
        i = np.flatnonzero(r.hidden & ((bb[:, 3] < rows) if rows is not None else True))
        if i.size == 0:
            return r
        edge = image_to_ground(H, undistort_points(r.foot_px[i], self.params.intrinsics))
        e = person_pixel_height(geo, H, self.params.intrinsics, r.foot_px[i], edge,
                                p.seen_height_m, self._H_inv)
        with np.errstate(invalid="ignore"):
            seen = (bb[i, 3] - bb[i, 1]) >= e
        if not seen.any():
            return r
        i, edge = i[seen], edge[seen]
        away = edge - geo.nadir
        away /= np.maximum(np.hypot(away[:, 0], away[:, 1]), 1e-12)[:, None]
        r.ground[i] = edge + p.half_depth_m * away
        r.hidden[i] = False
        self.counts["feet_in_view"] += int(i.size)
        return r

    def _pixel_heights(self, located: FootResult) -> np.ndarray:
        """A person's pixel height at each located blob's foot (NaN where the foot is hidden)."""
        assert self.locator.geometry is not None and self.params.homography is not None
        e = person_pixel_height(self.locator.geometry, self.params.homography,
                                self.params.intrinsics, located.foot_px, located.ground,
                                self.params.foot.person_height_m, self._H_inv)
        e[located.hidden] = np.nan  # a hidden foot's ground point is a guess: no size test
        return e

    def _person_model(self, blobs: Blobs, located: FootResult, raw_fg: np.ndarray | None,
                      rows: int) -> tuple[Blobs, FootResult, np.ndarray, np.ndarray]:
        """edge/person.py: join split clothing, split people side by side, drop blobs that
        cannot be a person. Returns the blobs, their foot points, their flags and a person's
        pixel height at each."""
        p = self.params.foot
        e = self._pixel_heights(located)
        n0 = len(blobs)
        joined = np.zeros(n0, bool)
        if p.join_gap_m > 0:
            bbox, masks, joined = join_split_parts(blobs.bbox, blobs.masks, e,
                                                   p.join_gap_m * e / p.person_height_m)
            if len(masks) != n0:
                blobs = _rebuild(bbox, masks)
                located = self._locate(blobs.bbox, blobs.masks, raw_fg, rows)
                e = self._pixel_heights(located)
                self.counts["joined"] += n0 - len(masks)
        flags = np.where(joined, FLAG_JOINED, 0).astype(np.uint8)
        h = blobs.bbox[:, 3] - blobs.bbox[:, 1]
        # only a blob this tall can be split sideways (edge/person.py)
        tall_enough = bool((h >= SPLIT_MIN_HEIGHT * e).any())
        if p.split_width_ratio > 0 and tall_enough:
            n1 = len(blobs)
            assert self.locator.geometry is not None and self._H_inv is not None
            width = person_pixel_width(self.locator.geometry, self._H_inv,
                                       self.params.intrinsics, located.ground,
                                       p.person_width_m, p.person_height_m)
            width[located.hidden] = np.nan
            foot_img = self.locator.image_at(located.ground, 0.0)
            head = self.locator.image_at(located.ground, p.person_height_m) - foot_img
            with np.errstate(divide="ignore", invalid="ignore"):
                lean = head[:, 0] / head[:, 1]  # the image of a vertical: columns per row
            bbox, masks, src = split_side_by_side(blobs.bbox, blobs.masks, e, width,
                                                  p.split_width_ratio, lean)
            if len(masks) != n1:
                blobs = _rebuild(bbox, masks)
                split = np.bincount(src, minlength=n1)[src] > 1
                # only the parts are located again; the other blobs keep their foot points
                idx = np.flatnonzero(split)
                parts = self._locate(blobs.bbox[idx], [blobs.masks[i] for i in idx],
                                                raw_fg, rows)
                located = FootResult(*(getattr(located, k)[src] for k in ("foot_px", "ground",
                                                                          "hidden")))
                for k in ("foot_px", "ground", "hidden"):
                    getattr(located, k)[idx] = getattr(parts, k)
                e = e[src]
                e[idx] = self._pixel_heights(parts)
                flags = flags[src] | np.where(split, FLAG_SPLIT, 0).astype(np.uint8)
                self.counts["split_side_by_side"] += len(masks) - n1
        if p.min_height_m > 0:
            # cut by the frame's top or bottom border: its height is not the person's
            cut = (blobs.bbox[:, 3] >= rows) | (blobs.bbox[:, 1] <= 0)
            ok = plausible(blobs.bbox, e, p.min_height_m / p.person_height_m,
                           located.hidden | cut)
            if not ok.all():
                self.counts["not_a_person"] += int(np.count_nonzero(~ok))
                blobs = _select(blobs, ok)
                located = FootResult(located.foot_px[ok], located.ground[ok], located.hidden[ok])
                flags, e = flags[ok], e[ok]
        return blobs, located, flags, e

    def _split_stacked(self, blobs: Blobs, located: FootResult, fg: np.ndarray, rows: int,
                       e: np.ndarray | None = None) -> tuple[Blobs, FootResult, np.ndarray]:
        """Blobs of two people one behind the other, cut in two (edge/stacked.py), and their
        foot points located again; also each output blob's source index. ``e``: a person's
        pixel height at each blob, when known."""
        p = self.params.foot
        if e is None:
            e = self._pixel_heights(located)
        bbox, masks, source = split_stacked(blobs.bbox, blobs.masks, e, p.stack_ratio)
        if bbox.shape[0] == len(blobs):
            return blobs, located, np.arange(len(blobs))
        area = np.array([cv2.countNonZero(m) for m in masks], np.int32)
        B = len(blobs)
        low = self._locate(bbox[:B], masks[:B],
                                      fg if self.params.shadow.enabled else None, rows)
        # an upper part has the near person below it: no legs-lost-as-shadow search there
        up = self._locate(bbox[B:], masks[B:], None, rows)
        # an upper part that reaches down to the near person has its feet behind him: the far
        # person stands where a person_height_m tall one with his head at its top would
        behind = np.flatnonzero(bbox[B:, 3] >= bbox[source[B:], 1])
        if behind.size:
            assert self.locator.geometry is not None and self.params.homography is not None
            head = np.empty((behind.size, 2))
            for j, i in enumerate(behind.tolist()):
                top = masks[B + i][:max(2, round(MIN_HEAD * e[source[B + i]]))]
                cols = np.flatnonzero(top.any(axis=0))
                head[j] = bbox[B + i, 0] + cols.mean(), bbox[B + i, 1] - 0.5
            foot_px, ground = head_ground(self.locator.geometry, self.params.homography,
                                          self.params.intrinsics, head, p.person_height_m)
            up.foot_px[behind], up.ground[behind], up.hidden[behind] = foot_px, ground, True
        # a second person is farther along the ray than the near one by at least a body depth;
        # an upper part that lands on the near person is his own head or a raised arm
        gap = np.hypot(*(up.ground - low.ground[source[B:]]).T)
        keep = np.concatenate([np.ones(B, bool), gap >= STACK_MIN_GAP_M])
        located = FootResult(*(np.concatenate([getattr(low, k), getattr(up, k)])[keep]
                               for k in ("foot_px", "ground", "hidden")))
        masks = [m for m, k in zip(masks, keep, strict=True) if k]
        return Blobs(bbox=bbox[keep], area_px=area[keep], masks=masks), located, source[keep]

    def ground_area(self, foot_px: np.ndarray, area_px: np.ndarray) -> np.ndarray:
        """Blob area in m² at the foot point (NaN without H).

        The ground area of a pixel is |det J| of raw pixel → undistorted → ground at the foot,
        by finite differences over one pixel (undistortion included).
        """
        return self._ground_area(foot_px, area_px)[0]

    def _ground_area(self, foot_px: np.ndarray, area_px: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray | None]:
        """``ground_area`` and the foot pixels undistorted (None without H)."""
        B = foot_px.shape[0]
        H = self.params.homography
        if H is None or B == 0:
            return np.full(B, np.nan), None
        pts = np.concatenate([foot_px, foot_px + _DU, foot_px + _DV])
        und = undistort_points(pts, self.params.intrinsics)
        g = image_to_ground(H, und).tolist()
        area = []
        for a, (x, y), (xu, yu), (xv, yv) in zip(np.asarray(area_px).tolist(), g[:B],
                                                 g[B:2 * B], g[2 * B:], strict=True):
            gu, gv = (xu - x, yu - y), (xv - x, yv - y)
            area.append(a * abs(gu[0] * gv[1] - gu[1] * gv[0]))
        return np.array(area, np.float64), und[:B]
