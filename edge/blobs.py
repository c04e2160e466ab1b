"""Foreground mask → blobs with tight bounding boxes and foot points.

Connected components are the costly step of the edge pipeline, so morphology and labelling
run on the mask reduced by ``scale`` (2: a quarter of the pixels; each reduced pixel is on
when at least ``min_fill`` of its block is on, which also drops isolated noise pixels).
Each component's box is then made tight again at full resolution: inside the component's
(slightly grown) support, the box of the full-resolution foreground pixels. The foot point is
the bottom centre of that box (PAPER.md: the box must be tight for a good ground point).

Boxes are (x0, y0, x1, y1) with x1, y1 exclusive (x1 = last column + 1); in OpenCV's
continuous pixel coordinates (pixel centres at integers) the box spans [x0 − ½, x1 − ½] and
the foot point is its bottom centre ((x0 + x1 − 1)/2, y1 − ½).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from darkpath.schemas.config import BlobConfig


class BlobError(ValueError):
    """Bad blob-extraction input."""


def tight_part(sub: np.ndarray, x0: int, y0: int
               ) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
    """The tight box (image coordinates) and mask of the foreground of ``sub``, a part of a
    blob's mask whose corner is at (``x0``, ``y0``); None when ``sub`` is empty."""
    c0, r0, w, h = cv2.boundingRect(sub)
    if w == 0:
        return None
    return (x0 + c0, y0 + r0, x0 + c0 + w, y0 + r0 + h), np.ascontiguousarray(
        sub[r0:r0 + h, c0:c0 + w])


@dataclass
class Blobs:
    """Blobs of one frame: tight boxes, pixel areas, and each blob's mask cropped to its box."""

    bbox: np.ndarray  # (B, 4) int32, x0 y0 x1 y1 (x1, y1 exclusive)
    area_px: np.ndarray  # (B,) int32, full-resolution foreground pixels in the blob
    masks: list[np.ndarray] = field(default_factory=list)  # uint8 0/255, shape (y1-y0, x1-x0)

    def __len__(self) -> int:
        return int(self.bbox.shape[0])


def foot_points(bbox: np.ndarray) -> np.ndarray:
    """Bottom centre of each box (B, 2) float64, in continuous pixel coordinates."""
    b = np.asarray(bbox, dtype=np.float64).reshape(-1, 4)
    return np.stack([(b[:, 0] + b[:, 2] - 1.0) * 0.5, b[:, 3] - 0.5], axis=1)


class BlobExtractor:
    """Morphology, connected components and tight boxes, with buffers reused across frames."""

    def __init__(self, params: BlobConfig | None = None) -> None:
        self.params = params or BlobConfig()
        k = self.params.morph_kernel
        self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
        self.last_small: np.ndarray | None = None

    def reduce(self, mask: np.ndarray) -> np.ndarray:
        """The cleaned, reduced mask that is labelled (uint8 0/255)."""
        p = self.params
        s = p.scale
        if s > 1:
            h, w = mask.shape
            small = cv2.resize(mask, (w // s, h // s), interpolation=cv2.INTER_AREA)
            cv2.threshold(small, p.min_fill * 255.0 - 0.5, 255, cv2.THRESH_BINARY, dst=small)
        else:
            small = mask.copy()
        if p.open_iterations:
            small = cv2.morphologyEx(small, cv2.MORPH_OPEN, self._kernel,
                                     iterations=p.open_iterations)
        if p.close_iterations:
            small = cv2.morphologyEx(small, cv2.MORPH_CLOSE, self._kernel,
                                     iterations=p.close_iterations)
        return small

    def extract(self, mask: np.ndarray) -> Blobs:
        """Blobs of a uint8 foreground mask (nonzero = foreground)."""
        if mask.ndim != 2 or mask.dtype != np.uint8:
            raise BlobError(f"mask must be a 2-D uint8 array, got {mask.shape} {mask.dtype}")
        p = self.params
        s = p.scale
        small = self.reduce(mask)
        self.last_small = small
        ltype = cv2.CV_16U if small.size < 65535 * 2 else cv2.CV_32S
        # labelled inside the box of the foreground only, its corner on even coordinates: the
        # labelling scans 2 × 2 blocks, so labels and stats are those of the whole mask
        bx0, by0, bw0, bh0 = cv2.boundingRect(small)
        if bw0 == 0:
            return _empty_blobs()
        ox, oy = bx0 & ~1, by0 & ~1
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            small[oy:by0 + bh0, ox:bx0 + bw0], connectivity=p.connectivity, ltype=ltype)
        if n <= 1:
            return _empty_blobs()
        # a reduced pixel stands for up to s² pixels; keep candidates generously, then count
        keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] * s * s >= 0.5 * p.min_area_px) + 1
        H, W = mask.shape
        boxes, areas, masks = [], [], []
        for i in keep.tolist():
            lx, ly, w, h = stats[i, :4].tolist()
            x, y = lx + ox, ly + oy
            if s > 1:
                # grow the support by one reduced pixel (within the component's box) so blob
                # edges lost to min_fill return, then bring it to full resolution
                own = cv2.compare(labels[ly:ly + h, lx:lx + w], i,  # type: ignore[call-overload]
                                  cv2.CMP_EQ)  # (the stubs take no scalar operand)
                sub = cv2.dilate(own, self._kernel)
                sup = cv2.resize(sub, (w * s, h * s), interpolation=cv2.INTER_NEAREST_EXACT)
                cx0, cy0 = x * s, y * s
                cx1, cy1 = min(cx0 + w * s, W), min(cy0 + h * s, H)
                roi = cv2.bitwise_and(mask[cy0:cy1, cx0:cx1], sup[:cy1 - cy0, :cx1 - cx0])
            else:
                cx0, cy0 = x, y
                sub = labels[ly:ly + h, lx:lx + w] == i
                roi = np.where(sub, mask[y:y + h, x:x + w], 0).astype(np.uint8)
            bx, by, bw, bh = cv2.boundingRect(roi)
            if bw == 0 or bh == 0:
                continue
            blob = roi[by:by + bh, bx:bx + bw]
            if blob.max() > 1:
                blob = cv2.threshold(blob, 0, 255, cv2.THRESH_BINARY)[1]
            area = cv2.countNonZero(blob)
            if area < p.min_area_px:
                continue
            boxes.append((cx0 + bx, cy0 + by, cx0 + bx + bw, cy0 + by + bh))
            areas.append(area)
            masks.append(blob)
        if not boxes:
            return _empty_blobs()
        return Blobs(bbox=np.asarray(boxes, np.int32), area_px=np.asarray(areas, np.int32),
                     masks=masks)


def _empty_blobs() -> Blobs:
    return Blobs(bbox=np.zeros((0, 4), np.int32), area_px=np.zeros(0, np.int32), masks=[])
